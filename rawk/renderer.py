"""The public renderer: a context, the pipeline, and frames read back to numpy."""
from __future__ import annotations

import time
from collections import deque
from typing import Any

import moderngl
import numpy as np

from .context import RawGL, create_headless
from .errors import ContextError, PipelineError, SettingsError
from .frame import ALL_OUTPUTS, GBUFFER_OUTPUTS, OUTPUTS, Frame, frame_meta, semantic_from_instance  # noqa: F401 (re-exported)
from .pipeline import Pipeline, View
from .scene import Camera, Scene, last_stamp
from .settings import Settings
from .stages import default_stages
from .stages.base import FLIP_Y, Stage
from .readback import (OUTPUT_SOURCES, FrameContext, Layout, make_frame, output_reads, read, source,
                       split_outputs)


class _Kept:
    """One value kept while what it was built from is unchanged: ``owner`` compared by
    identity, ``key()`` by equality. The key is stored as it reads once the value exists
    (building a Camera stamps a version, which must not count as a change)."""

    def __init__(self) -> None:
        self._entry: tuple | None = None

    def get(self, owner: object, key, build):
        entry = self._entry
        if entry is None or entry[0] is not owner or entry[1] != key():
            value = build()
            entry = self._entry = (owner, key(), value)
        return entry[2]


def _check_stages(stages) -> list[Stage]:
    """A stage list: Stage instances with distinct names."""
    stages = list(stages)
    seen: set[str] = set()
    for st in stages:
        if not isinstance(st, Stage):
            raise PipelineError(f"stages: expected rawk.stages.Stage instances, got {type(st).__name__}")
        name = getattr(st, "name", None)
        if not isinstance(name, str) or not name:
            raise PipelineError(f"stages: {type(st).__name__} has no name (set the class's name)")
        if name in seen:
            raise PipelineError(f"stages: two stages are named {name!r}; names must be distinct")
        seen.add(name)
    return stages


def _check_size(width: Any, height: Any) -> tuple[int, int]:
    """A frame size is a setting: positive integers (the GPU's limits are checked where a
    frame is drawn, as a ContextError naming the limit)."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise SettingsError(f"{name}: expected a positive integer, got {v!r}")
    return int(width), int(height)


class Renderer:
    """``with Renderer(width, height, settings=Settings(preset="balanced")) as r: r.render(scene)``

    The context is headless EGL on the EGL device of index ``gpu`` (EGL's order, not CUDA's:
    ``rawk.devices.egl_device_for(cuda_index).index`` is a CUDA device's) unless a moderngl context is given (the
    viewer passes its window's, with a ``RawGL`` on the window's GetProcAddress). Settings are the user's; a scene file's ``"settings"``
    apply over the preset and under the user's explicit keys.
    """

    def __init__(self, width: int = 1280, height: int = 720, settings: Settings | None = None,
                 gpu: int | None = None, ctx: moderngl.Context | None = None,
                 gl: RawGL | None = None, strict_gl: bool = False,
                 stages: "list[Stage] | None" = None) -> None:
        if settings is not None and not isinstance(settings, Settings):
            raise SettingsError(f"settings: expected rawk.Settings, got {type(settings).__name__}")
        self.settings = settings or Settings()
        _check_size(width, height)      # before a context exists that a bad size would leak
        stages = default_stages() if stages is None else _check_stages(stages)
        self._own_ctx = ctx is None
        self.ctx = ctx or create_headless(gpu)
        # Raw GL entry points come from EGL unless the caller's context has its own loader.
        try:
            self.pipeline = Pipeline(self.ctx, stages, gl or RawGL(), strict_gl=strict_gl)
        except BaseException:
            if self._own_ctx:        # __exit__ never runs for a half-made renderer
                self.ctx.release()
            raise
        # submit()/result(): frames whose readback is under way, and pixel buffers to reuse.
        self._in_flight: deque[tuple[dict[str, Any], list[tuple[str, moderngl.Buffer, Layout]], FrameContext]]
        self._in_flight = deque()
        self._spare: list[moderngl.Buffer] = []
        # Per-frame results kept while their inputs are unchanged (effective_settings, view).
        self._layered, self._framed, self._view = _Kept(), _Kept(), _Kept()
        self.resize(width, height)

    def resize(self, width: int, height: int) -> None:
        self.width, self.height = _check_size(width, height)

    def effective_settings(self, scene: Scene) -> Settings:
        # Layered once per (settings object, scene version): a frame builds no Settings.
        # Identity, not equality: Settings that compare equal can differ in what they set
        # explicitly, and that decides what the scene's settings may override.
        return self._layered.get(self.settings, lambda: (id(scene), scene.version),
                                 lambda: self.settings.layered(scene.settings or {}))

    def _framed_camera(self, scene: Scene) -> Camera:
        # Built again only after something changed: a new Camera stamps a version, and an
        # unchanged stamp is what lets the scene sync skip its work.
        aspect = self.width / self.height
        return self._framed.get(scene, lambda: (aspect, last_stamp()), lambda: scene.frame_camera(aspect=aspect))

    def view(self, scene: Scene, camera: Camera | None = None) -> View:
        camera = camera or scene.camera or self._framed_camera(scene)
        w, h = self.width, self.height
        return self._view.get(camera, lambda: (camera.version, w, h), lambda: View(
            camera, camera.view_matrix(), FLIP_Y @ camera.projection_matrix(w / h, (w, h)), w, h))

    def draw(self, scene: Scene, camera: Camera | None = None, keep=None,
             target: "moderngl.Framebuffer | moderngl.Texture | None" = None) -> dict[str, Any]:
        """Render into the pipeline's targets without reading back (the viewer's path).
        ``keep``: the slots to keep for :meth:`texture` / :meth:`value` after the frame
        (None: every slot). ``target``: a framebuffer or RGBA texture of the caller's that
        the frame's ``color`` is drawn into pixel for pixel, bottom row first as GL
        images are (give it the renderer's size: the window's screen, a texture another
        program samples). GPU times in the stats are a few frames old."""
        if keep is not None:
            keep = [keep] if isinstance(keep, str) else list(keep)
            if target is not None and "color" not in keep:
                keep.append("color")
        stats = self._draw(scene, camera, keep)
        if target is not None:
            self._present(target)
        stats.update(gpu_ms=dict(self.pipeline.timers.last), gpu_bytes=self.gpu_bytes)
        return stats

    # -- the stages: which run, composing them, and what they wrote ---------------------
    @property
    def stages(self) -> tuple[Stage, ...]:
        """The pipeline's stages as given (they run in the order their slots require)."""
        return tuple(self.pipeline.stages)

    def stage(self, name: str) -> Stage:
        """The stage called ``name`` (PipelineError if there is none)."""
        for st in self.pipeline.stages:
            if st.name == name:
                return st
        raise PipelineError(f"no stage named {name!r}; the stages are "
                            f"{', '.join(st.name for st in self.pipeline.stages)}")

    def add_stage(self, stage: Stage, after: str | None = None, before: str | None = None) -> None:
        """Add ``stage`` after the stage named ``after`` or before the one named ``before``
        (neither: at the end). The position decides only among stages that draw over one
        slot; otherwise the slots it reads and writes place it."""
        names = [st.name for st in self.pipeline.stages]
        if (after is None) == (before is None) and not (after is None and before is None):
            raise PipelineError("add_stage: give after= or before=, not both")
        at = len(names)
        if after is not None:
            at = names.index(self.stage(after).name) + 1
        elif before is not None:
            at = names.index(self.stage(before).name)
        stages = list(self.pipeline.stages)
        stages.insert(at, stage)
        self.pipeline.set_stages(_check_stages(stages))

    def replace_stage(self, name: str, stage: Stage) -> Stage:
        """Put ``stage`` where the stage called ``name`` was; returns the one replaced."""
        old = self.stage(name)
        stages = [stage if st is old else st for st in self.pipeline.stages]
        self.pipeline.set_stages(_check_stages(stages))
        return old

    def remove_stage(self, name: str) -> Stage:
        old = self.stage(name)
        self.pipeline.set_stages([st for st in self.pipeline.stages if st is not old])
        return old

    def plan(self, scene: Scene) -> list[str]:
        """The stages a frame of ``scene`` runs, in order, without drawing it (an absorbed
        stage as ``"resolve+display"``); PipelineError if they do not fit together."""
        return self.pipeline.plan(scene, self.effective_settings(scene))

    def texture(self, slot: str) -> moderngl.Texture:
        """The last frame's texture of ``slot`` (kept by :meth:`draw`'s ``keep``): valid
        until the next frame or :meth:`resize`. Rows are top-down (row 0 the image's top)."""
        return self.pipeline.slot(slot)

    def value(self, slot: str) -> Any:
        """The last frame's value of a non-texture slot (``"shadows"``: ShadowMaps)."""
        return self.pipeline.slot(slot)

    @property
    def gpu_ms(self) -> dict[str, float]:
        """GPU milliseconds per stage of the newest frame the GPU has finished."""
        return dict(self.pipeline.timers.last)

    def _present(self, target) -> None:
        if isinstance(target, moderngl.Texture):
            target = self.pipeline.framebuffer((target,), None)
        prog = self.pipeline.programs.get("fullscreen.vert", "overlay/present.frag")
        bound = self.ctx.fbo
        target.use()
        self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.pipeline.slot("color").use(0)
        prog["s_color"].value = 0
        self.pipeline.fullscreen_vao(prog).render(moderngl.TRIANGLES, vertices=3)
        if bound is not None and bound is not target:
            bound.use()

    def _draw(self, scene: Scene, camera: Camera | None, keep) -> dict[str, Any]:
        """``draw`` keeping only the slots in ``keep`` after the frame (None: all), its
        stats without ``gpu_ms`` and ``gpu_bytes``: each caller knows when they are final."""
        t0 = time.perf_counter()
        settings = self.effective_settings(scene)
        view = self.view(scene, camera)
        stages = self.pipeline.run(scene, settings, view, keep=keep)
        return {**self.pipeline.stats, "stages": stages, "cpu_ms": (time.perf_counter() - t0) * 1e3,
                "settings": settings.as_dict(),
                "renderer": self.ctx.info["GL_RENDERER"], "lights": self.pipeline.gpu_scene.light_count,
                "targets": sorted(self.pipeline.textures)}

    @property
    def gpu_bytes(self) -> int:
        return self.pipeline.nbytes

    def _context(self, scene: Scene, camera: Camera | None, wanted: list[str]) -> FrameContext:
        gbuffer = [name for name in wanted if name in GBUFFER_OUTPUTS]
        if gbuffer and self.effective_settings(scene).pipeline != "prepass":
            raise SettingsError(f"outputs: {', '.join(gbuffer)} are read from the G-buffer, which "
                                "pipeline=forward has none of; expected pipeline=prepass")
        if "instance" in wanted or "semantic" in wanted:
            scene.check_ids()
        view = self.view(scene, camera)
        return FrameContext(tuple(wanted), view, frame_meta(scene, view.camera, self.width, self.height))

    def render(self, scene: Scene, camera: Camera | None = None, outputs=OUTPUTS) -> Frame:
        """Render ``scene`` and read the ``outputs`` back to numpy (default colour, HDR
        radiance and depth; any of ALL_OUTPUTS, or slot names for ``frame.slots``). Only
        those are drawn and read (the others are None: a 1080p HDR image is 25 MB of
        reads, and the instance target exists only for the instance and semantic outputs)."""
        wanted, extra = split_outputs(outputs)
        context = self._context(scene, camera, wanted)
        stats = self._draw(scene, camera, list(output_reads(wanted)) + extra)
        return self._collect(scene, wanted, extra, stats, context)

    def _collect(self, scene: Scene, wanted: list[str], extra: list[str], stats: dict,
                 context: FrameContext) -> Frame:
        """The last frame's outputs and slots read back, with its stats completed."""
        settings = self.effective_settings(scene)
        reads = output_reads(wanted)
        for slot in reads:
            self.pipeline.slot(slot)    # a PipelineError if the last frame did not keep it
        unknown = [name for name in extra if name not in self.pipeline.written]
        if unknown:
            raise SettingsError(f"outputs: unknown {', '.join(map(repr, unknown))}; expected some of "
                                f"{', '.join(ALL_OUTPUTS)} or a slot this frame wrote "
                                f"({', '.join(sorted(self.pipeline.written))})")
        arrays = {slot: read(self.pipeline, source(self.pipeline, slot, settings), channels)
                  for slot, channels in reads.items()}
        slots = {name: self.pipeline.read_slot(name) for name in extra}
        # The readback waited for the GPU, so this frame's timer results are ready now.
        stats["gpu_ms"] = self.pipeline.timers.collect_now()
        stats["gpu_bytes"] = self.gpu_bytes     # with the readback's own target
        frame = make_frame(arrays, stats, context)
        frame.slots = slots
        return frame

    def submit(self, scene: Scene, camera: Camera | None = None, outputs=OUTPUTS) -> None:
        """Draw a frame and queue its readback into pixel-buffer objects, without waiting
        for the GPU; :meth:`result` returns the oldest submitted frame. Submitting frame i+1
        before taking frame i lets the GPU render i+1 while i is copied and mapped. Frames
        equal :meth:`render`'s; their ``gpu_ms`` are those of the newest frame the GPU has
        finished (as :meth:`draw`'s), since waiting for this frame's would stall."""
        wanted, extra = split_outputs(outputs)
        if extra:
            raise SettingsError(f"outputs: submit() reads Frame arrays only ({', '.join(ALL_OUTPUTS)}); "
                                f"read slots such as {extra[0]!r} with render()")
        context = self._context(scene, camera, wanted)
        slots = output_reads(wanted)
        stats = self._draw(scene, camera, list(slots))
        reads = []
        settings = self.effective_settings(scene)
        for name, channels in slots.items():
            tex = source(self.pipeline, name, settings)
            layout = Layout.of(tex, channels)
            buf = next((b for b in self._spare if b.size == layout.nbytes), None)
            if buf is None:
                buf = self.ctx.buffer(reserve=layout.nbytes)
            else:
                self._spare.remove(buf)
            # into a GL_PIXEL_PACK_BUFFER: queued, not waited for
            layout.read(self.pipeline.framebuffer((tex,), None), buf)
            reads.append((name, buf, layout))
        stats["gpu_bytes"] = self.gpu_bytes
        self._in_flight.append((stats, reads, context))

    def result(self) -> Frame:
        """The oldest submitted frame, mapping its pixel buffers (waits only for its own copy)."""
        if not self._in_flight:
            raise ContextError("Renderer.result: no submitted frame is waiting")
        stats, reads, context = self._in_flight.popleft()
        arrays = {}
        for name, buf, layout in reads:
            out = layout.empty()
            buf.read_into(out)
            arrays[name] = layout.image(out)
        # Newest first, and only as many as two frames in flight use: a size change does
        # not leave the old size's buffers behind.
        self._spare[:0] = [buf for _, buf, _ in reads]
        for buf in self._spare[2 * len(OUTPUT_SOURCES):]:
            buf.release()
        del self._spare[2 * len(OUTPUT_SOURCES):]
        stats["gpu_ms"] = dict(self.pipeline.timers.last)
        return make_frame(arrays, stats, context)

    def close(self) -> None:
        """Free every GL object (and the context, if this renderer made it)."""
        for buf in self._spare + [b for _, reads, _ in self._in_flight for _, b, _ in reads]:
            buf.release()
        self._spare, self._in_flight = [], deque()
        if self.pipeline is not None:
            self.pipeline.release()
            self.pipeline = None
        if self._own_ctx and self.ctx is not None:
            self.ctx.release()
        self.ctx = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- for tools that take a frame apart (rawk bench, the benchmark scripts) --------------
    def draw_with(self, scene: Scene, settings: Any, camera: Camera | None = None,
                  keep=None) -> dict[str, Any]:
        """:meth:`draw` (into the renderer's targets; nothing presented) with every stage
        handed ``settings`` where it would see :meth:`effective_settings`: in ``needed``,
        in its slot declarations and in ``execute`` (``io.settings``). ``settings`` is used
        as given, not layered with the scene's, and may be any object that reads like
        Settings (``get(key)``, the groups, the shorthands): ``rawk bench`` passes one that
        records the keys the stages read. The renderer's own settings are left as they are.
        Returns draw's stats but ``settings`` (this frame's are the caller's)."""
        if keep is not None:
            keep = [keep] if isinstance(keep, str) else list(keep)
        t0 = time.perf_counter()
        stages = self.pipeline.run(scene, settings, self.view(scene, camera), keep=keep)
        return {**self.pipeline.stats, "stages": stages, "cpu_ms": (time.perf_counter() - t0) * 1e3,
                "renderer": self.ctx.info["GL_RENDERER"], "lights": self.pipeline.gpu_scene.light_count,
                "targets": sorted(self.pipeline.textures), "gpu_ms": dict(self.pipeline.timers.last),
                "gpu_bytes": self.gpu_bytes}

    def finish(self) -> dict[str, float]:
        """Wait until the GPU has done everything drawn so far, and return the newest frame's
        GPU milliseconds per stage: that frame's own (:meth:`draw`'s stats and
        :attr:`gpu_ms`, which never wait, are a few frames old)."""
        self.ctx.finish()
        return self.pipeline.timers.collect_now()

    def read(self, scene: Scene, camera: Camera | None = None, outputs=OUTPUTS) -> Frame:
        """The ``outputs`` of the frame :meth:`draw` last drew of ``scene`` from ``camera``,
        read back as :meth:`render` reads them: ``render`` is ``draw`` then ``read`` in one
        call, and this splits it (to time the parts). The draw must keep the slots the
        outputs read: ``keep=None`` keeps every slot, but only a ``keep`` naming
        ``"gbuffer.instance"`` draws what ``instance`` and ``semantic`` read. Waits for the
        GPU: the Frame's stats are this frame's ``gpu_ms`` and ``gpu_bytes``."""
        wanted, extra = split_outputs(outputs)
        return self._collect(scene, wanted, extra, {}, self._context(scene, camera, wanted))
