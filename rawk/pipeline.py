"""Assembles the stages a scene needs in the order their slots require, owns their
targets and times each one on the GPU."""
from __future__ import annotations

from typing import Any, Collection, Mapping, Sequence

import moderngl
import numpy as np

from .context import RawGL
from .errors import ContextError, PipelineError
from .graph import order
from .gpu_scene import GpuScene
from .scene import Scene
from .screen_auto import ScreenPaths
from .settings import Settings
from .shaders import ProgramCache
from .stages.base import BACK, FORMATS, FRONT_FACE, OVER, FrameIO, Stage, Target, Value, View, members
from .timers import GpuTimers


class Pipeline:
    def __init__(self, ctx: moderngl.Context, stages: Sequence[Stage], gl: RawGL,
                 strict_gl: bool = False) -> None:
        self.ctx, self.gl = ctx, gl
        self.strict_gl = strict_gl   # glGetError after every stage (a sync point: debugging)
        self.stages = list(stages)
        self.programs = ProgramCache(ctx)
        self.gpu_scene = GpuScene(ctx, gl)
        self.timers = GpuTimers(gl)
        self.screen_paths = ScreenPaths(ctx)         # screen_path=auto's choices
        self.textures: dict[str, moderngl.Texture] = {}
        self._specs: dict[str, tuple[Target, tuple[int, int]]] = {}
        self._fbos: dict[tuple, moderngl.Framebuffer] = {}
        self._fs_vaos: dict[int, moderngl.VertexArray] = {}
        self._depth_out: moderngl.Texture | None = None   # readback_depth's target
        self._decoded: dict[str, moderngl.Texture] = {}   # readback_gbuffer's, by slot
        self.written: set[str] = set()
        self.values: dict[str, Any] = {}             # this frame's Value slots
        self.in_place: set[str] = set()
        self.running: frozenset[str] = frozenset()   # slots the executing stage writes
        self._stencil: set[int] = set()              # glo of depth-stencil textures
        self.stats: dict = {}
        self.size = (0, 0)
        # What to bind when ours go away (a standalone context starts with none bound).
        bound = ctx.fbo
        self._outer = bound if isinstance(bound, moderngl.Framebuffer) else ctx.detect_framebuffer(0)
        self._prime_timers()
        max_size = ctx.info["GL_MAX_TEXTURE_SIZE"]
        vp = ctx.info.get("GL_MAX_VIEWPORT_DIMS", (max_size, max_size))
        self.max_size = (min(max_size, vp[0]), min(max_size, vp[1]))

    # -- the stages ------------------------------------------------------------------------
    def set_stages(self, stages: Sequence[Stage]) -> None:
        """Run ``stages`` from the next frame on; stages no longer in it free what they hold."""
        for st in self.stages:
            if all(st is not new for new in stages):
                st.release()
        self.stages = list(stages)

    def plan(self, scene: Scene, settings: Settings) -> list[str]:
        """The names of the steps a frame of ``scene`` runs, in order, without running them."""
        return [name for name, *_ in self._steps(scene, settings, None)]

    def slot(self, name: str):
        """The last frame's texture or value of slot ``name``."""
        if name in self.values:
            return self.values[name]
        if name in self.written and name in self.textures:
            return self.textures[name]
        raise PipelineError(f"slot {name!r} was not written by the last frame (or not kept); it "
                            f"wrote {', '.join(sorted(self.written)) or 'nothing'}")

    def read_slot(self, name: str):
        """The last frame's slot ``name`` as numpy: a target's texels (H x W x components,
        row 0 at the top), or a value's ``texture`` (array layers: L x H x W x components)."""
        tex = self.slot(name)
        tex = getattr(tex, "texture", tex)
        if not isinstance(tex, (moderngl.Texture, moderngl.TextureArray)):
            raise PipelineError(f"slot {name!r} holds {type(tex).__name__}, not a texture: read it "
                                "with Renderer.value")
        dtype = {"f1": np.uint8, "f2": np.float16, "f4": np.float32, "i4": np.int32,
                 "nu2": np.uint16}.get(tex.dtype, np.float32)
        depth = getattr(tex, "depth", False)
        comps = 1 if depth else tex.components
        raw = np.frombuffer(tex.read(), np.float32 if depth else dtype)
        if isinstance(tex, moderngl.TextureArray):
            return raw.reshape(tex.layers, tex.height, tex.width, comps).copy()
        return raw.reshape(tex.height, tex.width, comps).copy()

    def _prime_timers(self) -> None:
        """llvmpipe's first timed query that renders anything reports the time since some
        epoch (seen: 1.09e6 ms); spend it on a 1x1 clear so the first frame's times are real."""
        tex = self.ctx.texture((1, 1), 4)
        fbo = self.ctx.framebuffer([tex])
        with self.timers.time("prime"):
            fbo.use()
            fbo.clear()
        self.timers.end_frame()
        self.timers.collect_now()
        self.timers.last = {}
        self._outer.use()
        fbo.release()
        tex.release()

    # -- targets --------------------------------------------------------------------------
    def _allocate(self, wanted: Mapping[str, Target], size: tuple[int, int]) -> None:
        for slot in [s for s in self.textures if s not in wanted]:
            self._free(slot)
        for slot, target in wanted.items():
            w = max(1, int(size[0] * target.scale))
            h = max(1, int(size[1] * target.scale))
            if self._specs.get(slot) == (target, (w, h)):
                continue
            self._free(slot)
            comps, dtype, _ = FORMATS[target.format]
            try:
                if target.is_depth:
                    tex = self.ctx.depth_texture((w, h))
                    if target.format == "depth24s8":
                        self._add_stencil(tex)
                else:
                    tex = self.ctx.texture((w, h), comps, dtype=dtype)
            except moderngl.Error as e:
                raise ContextError(f"could not allocate the {w}x{h} {target.format} target "
                                   f"{slot!r} ({e})") from None
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            if target.is_depth:
                tex.compare_func = ""   # read raw depth, not a comparison
            self.textures[slot] = tex
            self._specs[slot] = (target, (w, h))

    def slot_format(self, slot: str) -> str:
        """The format of an allocated target slot (a key of stages.base.FORMATS)."""
        return self._specs[slot][0].format

    def _add_stencil(self, tex: moderngl.Texture) -> None:
        self.gl.make_depth_stencil(tex.glo, tex.width, tex.height)
        self._stencil.add(tex.glo)

    def _free(self, slot: str) -> None:
        tex = self.textures.pop(slot, None)
        self._specs.pop(slot, None)
        if tex is None:
            return
        self._stencil.discard(tex.glo)
        self._drop_framebuffers(tex)
        tex.release()

    def _drop_framebuffers(self, tex: moderngl.Texture) -> None:
        """Release the cached framebuffers over ``tex`` (before it goes: GL reuses names)."""
        for key in [k for k in self._fbos if tex.glo in k[0] or tex.glo == k[1]]:
            self._fbos.pop(key).release()

    def framebuffer(self, colors: tuple[moderngl.Texture, ...],
                    depth: moderngl.Texture | None) -> moderngl.Framebuffer:
        key = (tuple(t.glo for t in colors), depth.glo if depth else None)
        fbo = self._fbos.get(key)
        if fbo is None:
            try:
                fbo = self.ctx.framebuffer(list(colors), depth)
            except moderngl.Error as e:   # incomplete: a format this driver cannot render to
                formats = ", ".join(f"{t.components}x{t.dtype}" for t in colors)
                raise ContextError(f"framebuffer over ({formats}) is incomplete on "
                                   f"{self.ctx.info['GL_RENDERER']}: {e}") from None
            if depth is not None and depth.glo in self._stencil:
                bound = self.ctx.fbo or self._outer
                self.gl.framebuffer_texture(fbo.glo, self.gl.STENCIL_ATTACHMENT, depth.glo)
                bound.use()   # framebuffer_texture leaves framebuffer 0 bound
            self._fbos[key] = fbo
        return fbo

    def fullscreen_vao(self, program: moderngl.Program) -> moderngl.VertexArray:
        vao = self._fs_vaos.get(program.glo)
        if vao is None:
            vao = self.ctx.vertex_array(program, [])
            self._fs_vaos[program.glo] = vao
        return vao

    def readback_depth(self) -> moderngl.Texture:
        """This frame's ``depth`` with inf where nothing was hit (``Frame.depth``), made by
        one full-screen pass into a target of its own."""
        src, tex = self.textures["depth"], self._depth_out
        if tex is None or tex.size != src.size:
            self._release_depth_out()
            tex = self._depth_out = self.ctx.texture(src.size, 1, dtype="f4")
        bound = self.ctx.fbo
        prog = self.programs.get("fullscreen.vert", "readback/depth.frag")
        src.use(0)
        prog["s_depth"].value = 0
        self.framebuffer((tex,), None).use()   # the cached one the readback reads through too
        self.fullscreen_vao(prog).render(moderngl.TRIANGLES, vertices=3)
        bound.use()
        return tex

    def readback_gbuffer(self, slot: str, defines: Mapping[str, object]) -> moderngl.Texture:
        """This frame's ``gbuffer.normal`` (unit view normals) or ``gbuffer.albedo`` (linear
        albedo) decoded to RGBA32F by glsl/include/gbuffer.glsl (``defines``: its layout's),
        0 where nothing was hit: one full-screen pass into a target of its own, for layouts
        whose targets hold codes rather than the values (``gbuffer=compact``)."""
        src, tex = self.textures[slot], self._decoded.get(slot)
        if tex is None or tex.size != src.size:
            self._release_decoded(slot)
            tex = self._decoded[slot] = self.ctx.texture(src.size, 4, dtype="f4")
        bound = self.ctx.fbo
        prog = self.programs.get("fullscreen.vert", "readback/gbuffer.frag",
                                 defines={**defines, "NORMAL": slot == "gbuffer.normal"})
        table = members(prog)
        samplers = {"s_depth": "depth", "s_normal": "gbuffer.normal", "s_albedo": "gbuffer.albedo",
                    "s_specular": "gbuffer.specular"}
        for unit, (uniform, name) in enumerate(samplers.items()):
            self.textures[name].use(unit)
            if uniform in table:
                table[uniform].value = unit
        self.framebuffer((tex,), None).use()
        self.fullscreen_vao(prog).render(moderngl.TRIANGLES, vertices=3)
        bound.use()
        return tex

    def _release_decoded(self, slot: str) -> None:
        tex = self._decoded.pop(slot, None)
        if tex is not None:
            self._drop_framebuffers(tex)
            tex.release()

    def _release_depth_out(self) -> None:
        if self._depth_out is not None:
            self._drop_framebuffers(self._depth_out)
            self._depth_out.release()
            self._depth_out = None

    @property
    def target_bytes(self) -> int:
        return sum(FORMATS[t.format][2] * w * h for t, (w, h) in self._specs.values())

    # -- frame ----------------------------------------------------------------------------
    def check_gl(self, where: str) -> None:
        error = self.ctx.error
        if error != "GL_NO_ERROR":
            # GL keeps one flag per error kind until read: read them all, so the next frame
            # is judged on its own errors, not on this one's.
            self.clear_gl_errors()
            raise ContextError(f"{error} raised by the {where} stage (strict GL checking)")

    @property
    def nbytes(self) -> int:
        """GPU bytes held: targets, scene buffers and stage-owned resources."""
        held = self.target_bytes + self.gpu_scene.nbytes + sum(s.nbytes for s in self.stages)
        if self._depth_out is not None:
            held += 4 * self._depth_out.width * self._depth_out.height
        held += sum(16 * t.width * t.height for t in self._decoded.values())
        return held

    def run(self, scene: Scene, settings: Settings, view: View,
            keep: Collection[str] | None = None) -> list[str]:
        """Execute the stages the scene needs; returns their names in order. ``keep``: the
        slots the caller reads once the frame is done (None: all of them); the others need
        only feed the stages."""
        try:
            return self._run(scene, settings, view, keep)
        except ContextError:
            # The failure is reported: what GL still flags belongs to it (an out-of-memory
            # allocation, a stage's error), not to the next frame.
            self.clear_gl_errors()
            raise

    def clear_gl_errors(self) -> None:
        for _ in range(8):   # one flag per error kind at most
            if self.ctx.error == "GL_NO_ERROR":
                break

    def _steps(self, scene: Scene, settings: Settings, keep: Collection[str] | None,
               release: bool = False) -> list[tuple[str, Stage, Stage | None, dict, set]]:
        """The frame's steps in order: (name, stage, the following stage it absorbs or None,
        writes, reads). ``release``: stages not needed free what they hold."""
        active = [s for s in self.stages if s.needed(scene, settings)]
        if release:
            for stage in self.stages:
                if stage not in active:
                    stage.release()
        active = order(active, settings)
        plan: list[tuple[Stage, Stage | None]] = []
        for stage in active:
            if plan and plan[-1][1] is None and plan[-1][0].absorbs(stage, settings):
                plan[-1] = (plan[-1][0], stage)
            else:
                plan.append((stage, None))
        steps = []      # (name, stage, absorbed, writes, reads)
        for stage, absorbed in plan:
            writes, reads = dict(stage.writes(settings)), set(stage.reads(settings))
            writes.update((slot, target) for slot, target in stage.optional_writes(settings).items()
                          if keep is not None and slot in keep)
            name = stage.name
            reads |= set(stage.optional_reads(settings))
            if absorbed is not None:   # what it reads of the first stage's is passed inside the pass
                reads |= (set(absorbed.reads(settings)) | set(absorbed.optional_reads(settings))) - set(writes)
                writes.update(absorbed.writes(settings))
                name += "+" + absorbed.name
            steps.append((name, stage, absorbed, writes, reads))
        return steps

    def _run(self, scene: Scene, settings: Settings, view: View,
             keep: Collection[str] | None = None) -> list[str]:
        w, h = view.width, view.height
        if w > self.max_size[0] or h > self.max_size[1]:
            raise ContextError(f"viewport {w}x{h} exceeds this GPU's limit of "
                               f"{self.max_size[0]}x{self.max_size[1]} (GL_MAX_TEXTURE_SIZE / "
                               "GL_MAX_VIEWPORT_DIMS)")
        self.gpu_scene.sync(scene)
        steps = self._steps(scene, settings, keep, release=True)
        wanted: dict[str, Target] = {}
        for _, _, _, writes, reads in steps:
            for slot, target in writes.items():
                if target is OVER or isinstance(target, Value):
                    continue
                wanted[slot] = target
                if slot in reads:
                    wanted[slot + BACK] = target
        self._allocate(wanted, (w, h))
        self.size = (w, h)
        io = FrameIO(self, scene, settings, view)
        io.requested = frozenset(keep or ())
        outer = self.ctx.fbo
        if not isinstance(outer, moderngl.Framebuffer) or outer in self._fbos.values():   # the caller's, never ours
            outer = self._outer
        live_after, live = [], frozenset(wanted if keep is None else keep)
        for _, _, _, _, reads in reversed(steps):
            live_after.append(live)
            live = live | reads
        live_after.reverse()
        self.written = set()
        self.values = {}
        self.ctx.front_face = FRONT_FACE
        try:
            for (name, stage, absorbed, writes, reads), live in zip(steps, live_after):
                io.live = live
                self.in_place = {s for s in writes if s in reads and s in self.written}
                self.running = frozenset(writes)
                io.absorbed = absorbed
                io.step, io.screen_unmeasured = name, False
                # screen_path=auto may run this stage again: what it draws over, as it was.
                probe = self.screen_paths.probing(name, settings, w * h)
                over = [self.textures.get(s) for s, t in writes.items() if t is OVER] if probe else []
                saved = [(tex, tex.read()) for tex in over if tex is not None and not tex.depth]
                with self.timers.time(name):
                    stage.execute(io)
                    if probe:
                        self.screen_paths.settle(name, io, stage.execute,
                                                 lambda: [tex.write(data) for tex, data in saved])
                # The GPU starts on this stage while Python issues the next; unflushed, the
                # driver held a 640x480 frame's work until the readback (NVIDIA: 0.6 ms of
                # GPU time left to wait for after draw returned).
                self.gl.flush()
                if self.strict_gl:
                    self.check_gl(name)
                for slot in self.in_place:   # the new contents become the slot's
                    self.textures[slot], self.textures[slot + BACK] = self.textures[slot + BACK], self.textures[slot]
                self.in_place, self.running = set(), frozenset()
                self.written.update(writes)
        finally:
            # Also after a failed stage: the caller's framebuffer and the default GL state.
            self.timers.end_frame()
            self.in_place, self.running = set(), frozenset()
            self.gl.stencil(False)
            self.ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            self.ctx.depth_func = "<"
            self.ctx.front_face = "ccw"
            self.ctx.cull_face = "back"
            self.ctx.blend_equation = moderngl.FUNC_ADD
            outer.use()
        self.stats = io.stats
        return [name for name, *_ in steps]

    def release(self) -> None:
        # moderngl re-binds the current framebuffer after creating one: never leave it ours.
        if self.ctx.fbo in self._fbos.values():
            self._outer.use()
        for slot in list(self.textures):
            self._free(slot)
        for fbo in self._fbos.values():
            fbo.release()
        self._fbos.clear()
        for vao in self._fs_vaos.values():
            vao.release()
        self._fs_vaos.clear()
        self._release_depth_out()
        for slot in list(self._decoded):
            self._release_decoded(slot)
        for stage in self.stages:
            stage.release()
        self.gpu_scene.release()
        self.programs.release()
        self.timers.release()


__all__ = ["Pipeline", "FrameIO", "View", "GpuTimers"]
