"""Assembles the stages a scene needs, owns their targets and times each one on the GPU."""
from __future__ import annotations

from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Collection, Mapping, Sequence

import moderngl
import numpy as np

from .context import RawGL
from .errors import ContextError
from .gpu_scene import GpuScene
from .scene import Camera, Scene
from .settings import Settings
from .shaders import ProgramCache
from .stages.base import FORMATS, FRONT_FACE, OVER, Stage, Target


BACK = "#back"   # suffix of the second texture of a slot that a stage updates in place



class GpuTimers:
    """GL time queries per stage, read only once the GPU reports them available, so reading
    never stalls; ``collect_now`` waits, for callers that have synchronised anyway (a frame
    read back to the CPU). ``last`` holds the newest complete frame's ``{stage: ms}``."""

    def __init__(self, gl: RawGL) -> None:
        self.gl = gl
        self._free: list[int] = []
        self._pending: deque[list[tuple[str, int]]] = deque()
        self._current: list[tuple[str, int]] = []
        self.last: dict[str, float] = {}

    @contextmanager
    def time(self, name: str):
        q = self._free.pop() if self._free else self.gl.gen_query()
        self._current.append((name, q))
        self.gl.begin_timer(q)
        try:
            yield
        finally:
            self.gl.end_timer()

    def end_frame(self) -> None:
        self._pending.append(self._current)
        self._current = []
        # Results arrive in order: read every frame whose last query is done.
        while self._pending and (not self._pending[0] or self.gl.query_ready(self._pending[0][-1][1])):
            self._read(self._pending.popleft())

    def collect_now(self) -> dict[str, float]:
        while self._pending:
            self._read(self._pending.popleft())
        return dict(self.last)

    def _read(self, frame: list[tuple[str, int]]) -> None:
        if frame:
            self.last = {name: self.gl.query_ns(q) / 1e6 for name, q in frame}
        self._free.extend(q for _, q in frame)

    def release(self) -> None:
        for frame in list(self._pending) + [self._current]:
            self._free.extend(q for _, q in frame)
        for q in self._free:
            self.gl.delete_query(q)
        self._free.clear()
        self._pending.clear()
        self._current = []


@dataclass
class View:
    """The camera of this frame, as the stages use it (``proj`` with FLIP_Y applied)."""
    camera: Camera
    view: np.ndarray      # 4x4 float64 world -> view
    proj: np.ndarray      # 4x4 float64 view -> clip
    width: int
    height: int

    @property
    def orthographic(self) -> bool:
        return self.proj[3, 3] == 1.0

    @property
    def unproject(self) -> tuple[float, float, float, float]:
        """``u_unproject`` of glsl/include/view.glsl: (sx, sy, ox, oy) with a pixel's
        view-space xy = (ndc * s + o) * depth (perspective) or ndc * s + o (orthographic),
        for off-centre frusta too (y < 0: FLIP_Y)."""
        p = self.proj
        sx, sy = 1.0 / p[0, 0], 1.0 / p[1, 1]
        if self.orthographic:          # ndc = P00 x + P03
            return (sx, sy, -p[0, 3] * sx, -p[1, 3] * sy)
        return (sx, sy, p[0, 2] * sx, p[1, 2] * sy)   # ndc = (P00 x + P02 z) / -z, z = -depth

    def view_uniforms(self, world: bool = False) -> dict:
        """The uniforms of glsl/include/view.glsl and lighting.glsl's ``u_ortho_view`` (for
        shading in view space, or with ``world`` in world space relative to the eye)."""
        towards = (0.0, 0.0, 0.0)
        if self.orthographic:
            towards = tuple(map(float, self.view[2, :3])) if world else (0.0, 0.0, 1.0)
        return {"u_unproject": self.unproject, "u_orthographic": float(self.orthographic),
                "u_ortho_view": towards}

    @property
    def near_reach(self) -> float:
        """The farthest the near plane's rectangle reaches from the camera's position."""
        corners = np.array([[x, y, -1.0, 1.0] for x in (-1.0, 1.0) for y in (-1.0, 1.0)])
        points = corners @ np.linalg.inv(self.proj).T
        return float(np.linalg.norm(points[:, :3] / points[:, 3:], axis=1).max())


def _members(program: moderngl.Program) -> dict:
    """A program's uniforms by name, kept on the program (moderngl's ``extra`` slot):
    ``name in program`` walks every member each time."""
    if program.extra is None:
        program.extra = {name: program[name] for name in program}
    return program.extra


class FrameIO:
    """What a stage sees while executing: context, programs, scene, view and the slots."""

    def __init__(self, pipeline: "Pipeline", scene: Scene, settings: Settings, view: View) -> None:
        self.ctx = pipeline.ctx
        self.programs = pipeline.programs
        self.gpu = pipeline.gpu_scene
        self.scene, self.settings, self.view = scene, settings, view
        self.gl = pipeline.gl
        self.stats: dict = {}          # stage-specific figures, merged into frame.stats
        self._shared: dict = {}
        self._pipeline = pipeline
        self.absorbed: Stage | None = None   # the next stage, when the running one does its work
        # Slots something still reads after the running stage: a later stage or the caller
        # (Pipeline.run's ``keep``). A stage may leave unwritten an output not in it.
        self.live: frozenset[str] = frozenset()
        # The slots the caller named in Pipeline.run's ``keep`` (empty for keep=None, which
        # keeps everything without asking for anything in particular).
        self.requested: frozenset[str] = frozenset()

    def share(self, name: str, value) -> None:
        """Hand a non-texture result (the shadow batches) to later stages of this frame."""
        self._shared[name] = value

    def shared(self, name: str, default=None):
        return self._shared.get(name, default)

    def writing(self, slot: str) -> bool:
        """Whether the running stage writes ``slot`` this frame (its optional writes)."""
        return slot in self._pipeline.running

    def has(self, slot: str) -> bool:
        return slot in self._pipeline.written

    def texture(self, slot: str) -> moderngl.Texture:
        """A slot written this frame, or one the running stage writes (a multi-pass stage
        reads what its earlier passes drew)."""
        p = self._pipeline
        if slot not in p.written and slot not in p.running:
            raise KeyError(f"slot {slot!r} was not written this frame")
        return p.textures[slot]

    def clear_stencil(self, value: int = 0) -> None:
        """Clear the stencil of the bound framebuffer (moderngl's clear leaves it)."""
        self.gl.clear_stencil(value)

    def framebuffer(self, colors: Sequence[str], depth: str | None = None) -> moderngl.Framebuffer:
        """A framebuffer over these slots. A slot the stage both reads and writes is drawn
        into its second texture, so ``texture(slot)`` still gives the previous contents."""
        p = self._pipeline
        pick = lambda s: p.textures[s + BACK] if s in p.in_place else p.textures[s]
        return p.framebuffer(tuple(pick(c) for c in colors), pick(depth) if depth else None)

    def fullscreen(self, program: moderngl.Program) -> None:
        self._pipeline.fullscreen_vao(program).render(moderngl.TRIANGLES, vertices=3)

    @staticmethod
    def uniforms(program: moderngl.Program, **values) -> None:
        """Set uniforms by name, skipping any the compiler removed. Matrices are numpy
        arrays in maths order (row = output), sent column-major as GLSL expects."""
        members = _members(program)
        for name, value in values.items():
            member = members.get(name)
            if member is None:
                continue
            if isinstance(value, np.ndarray):
                member.write(np.ascontiguousarray(value.T, np.float32).tobytes())
            else:
                member.value = value

    def bind(self, program: moderngl.Program, **samplers: str) -> None:
        """Bind slots to a program's samplers: ``bind(prog, s_depth="depth")``. Units are
        assigned here, in one place, in the order given."""
        for unit, (uniform, slot) in enumerate(samplers.items()):
            self.texture(slot).use(unit)
            member = _members(program).get(uniform)
            if member is not None:
                member.value = unit


class Pipeline:
    def __init__(self, ctx: moderngl.Context, stages: Sequence[Stage], gl: RawGL,
                 strict_gl: bool = False) -> None:
        self.ctx, self.gl = ctx, gl
        self.strict_gl = strict_gl   # glGetError after every stage (a sync point: debugging)
        self.stages = list(stages)
        self.programs = ProgramCache(ctx)
        self.gpu_scene = GpuScene(ctx)
        self.timers = GpuTimers(gl)
        self.textures: dict[str, moderngl.Texture] = {}
        self._specs: dict[str, tuple[Target, tuple[int, int]]] = {}
        self._fbos: dict[tuple, moderngl.Framebuffer] = {}
        self._fs_vaos: dict[int, moderngl.VertexArray] = {}
        self._depth_out: moderngl.Texture | None = None   # readback_depth's target
        self._decoded: dict[str, moderngl.Texture] = {}   # readback_gbuffer's, by slot
        self.written: set[str] = set()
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
        members = _members(prog)
        samplers = {"s_depth": "depth", "s_normal": "gbuffer.normal", "s_albedo": "gbuffer.albedo",
                    "s_specular": "gbuffer.specular"}
        for unit, (uniform, name) in enumerate(samplers.items()):
            self.textures[name].use(unit)
            if uniform in members:
                members[uniform].value = unit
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

    def _run(self, scene: Scene, settings: Settings, view: View,
             keep: Collection[str] | None = None) -> list[str]:
        w, h = view.width, view.height
        if w > self.max_size[0] or h > self.max_size[1]:
            raise ContextError(f"viewport {w}x{h} exceeds this GPU's limit of "
                               f"{self.max_size[0]}x{self.max_size[1]} (GL_MAX_TEXTURE_SIZE / "
                               "GL_MAX_VIEWPORT_DIMS)")
        self.gpu_scene.sync(scene)
        active = [s for s in self.stages if s.needed(scene, settings)]
        for stage in self.stages:
            if stage not in active:
                stage.release()
        # (stage, the following stage it absorbs or None)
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
            if absorbed is not None:   # what it reads of the first stage's is passed inside the pass
                reads |= set(absorbed.reads(settings)) - set(writes)
                writes.update(absorbed.writes(settings))
                name += "+" + absorbed.name
            steps.append((name, stage, absorbed, writes, reads))
        wanted: dict[str, Target] = {}
        for _, _, _, writes, reads in steps:
            for slot, target in writes.items():
                if target is OVER:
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
        self.ctx.front_face = FRONT_FACE
        try:
            for (name, stage, absorbed, writes, reads), live in zip(steps, live_after):
                io.live = live
                self.in_place = {s for s in writes if s in reads and s in self.written}
                self.running = frozenset(writes)
                io.absorbed = absorbed
                with self.timers.time(name):
                    stage.execute(io)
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
