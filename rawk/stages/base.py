"""The stage contract: what a render stage declares, and what it sees while it runs.

A stage names the slots it reads and the slots it writes: textures (:class:`Target`, a
format and a size rule) and values that are not textures (:class:`Value`, such as the
shadow maps and their batches), with no GL in the declaration. The pipeline orders the
stages from those declarations, allocates the targets, binds slots by name, times each
stage's GPU work under its name and skips a stage whose ``needed`` is false. While it
executes, a stage sees a :class:`FrameIO`: the context, the program cache, the scene, the
settings, the :class:`View` and the slots. A stage needs nothing but this module and
:mod:`rawk.stages.slots` (the layouts several stages share): no stage imports another.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Mapping, Sequence

import moderngl
import numpy as np

from ..context import compute_available
from ..shaders import SCREEN_GROUP

if TYPE_CHECKING:
    from ..scene import Camera, Scene
    from ..settings import Settings

# Bytes per texel, and moderngl (components, dtype) per format.
FORMATS: dict[str, tuple[int, str, int]] = {
    "rgba8": (4, "f1", 4),
    "rg16": (2, "nu2", 4),          # UNORM16
    "rgba16f": (4, "f2", 8),
    "rgba32f": (4, "f4", 16),
    "r32f": (1, "f4", 4),
    "r32i": (1, "i4", 4),
    "depth24": (1, "depth", 4),
    "depth24s8": (1, "depth", 4),   # depth + an 8-bit stencil (material ids, RawK)
}


@dataclass(frozen=True)
class Target:
    """A texture a stage writes: its format and its size as a fraction of the viewport."""
    format: str
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise ValueError(f"Target format {self.format!r}: expected one of {', '.join(FORMATS)}")

    @property
    def is_depth(self) -> bool:
        return self.format.startswith("depth")


@dataclass(frozen=True)
class Value:
    """A slot that is not a texture (the shadow maps and their batches): the writer hands it
    over with ``io.put``, readers take it with ``io.value``. ``kind`` says what it holds."""
    kind: str


# A stage that draws over an existing slot (blending onto it) declares it with OVER: the
# pipeline allocates nothing for it, the slot keeps its texture, and the stage runs after
# the slot's writer and before the slot's readers, as a stage that reads and rewrites it.
OVER = None

BACK = "#back"   # suffix of the second texture of a slot that a stage updates in place

# The camera's projection flips y, so GL's first row (gl_FragCoord.y = 0) is the image's top
# row and every target reads back top-down with no flip. Its winding flips with it: the
# frame's front faces are clockwise (stages that draw with another projection, the shadow
# maps, set their own and put this back).
FLIP_Y = np.diag([1.0, -1.0, 1.0, 1.0])
FRONT_FACE = "cw"


class Stage:
    """Base of every stage. Subclasses set ``name`` and override the hooks."""
    name: ClassVar[str]

    def reads(self, settings: "Settings") -> tuple[str, ...]:
        """Slots this stage cannot run without: a running stage must write each one."""
        return ()

    def optional_reads(self, settings: "Settings") -> tuple[str, ...]:
        """Slots this stage uses when some stage wrote them this frame (``io.has``)."""
        return ()

    def writes(self, settings: "Settings") -> Mapping[str, Target | Value | None]:
        return {}

    def optional_writes(self, settings: "Settings") -> Mapping[str, Target]:
        """Targets this stage writes only when the caller reads them (Pipeline.run's
        ``keep``): nothing is allocated or drawn for them otherwise. ``io.writing(slot)``
        says, while executing, whether one is wanted this frame."""
        return {}

    def needed(self, scene: "Scene", settings: "Settings") -> bool:
        return True

    def absorbs(self, following: "Stage", settings: "Settings") -> bool:
        """Whether this stage does ``following``'s work in its own pass when ``following``
        is the next stage to run (one full-screen pass less). The pipeline then runs the
        two as one, named ``"this+following"``, with ``io.absorbed`` set to ``following``."""
        return False

    def execute(self, io: "FrameIO") -> None:
        raise NotImplementedError

    # Stages that own GPU resources besides their targets (the shadow-map pool) report
    # them here; the pipeline calls release() when the stage is not needed or at close.
    @property
    def nbytes(self) -> int:
        return 0

    def release(self) -> None:
        pass

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


@dataclass
class View:
    """The camera of this frame, as the stages use it (``proj`` with FLIP_Y applied)."""
    camera: "Camera"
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


def members(program: moderngl.Program) -> dict:
    """A program's uniforms by name, kept on the program (moderngl's ``extra`` slot):
    ``name in program`` walks every member each time."""
    if program.extra is None:
        program.extra = {name: program[name] for name in program}
    return program.extra


_UNITS = "#units"   # the key, among a program's members, of its sampler -> unit table


class FrameIO:
    """What a stage sees while executing: context, programs, scene, view and the slots."""

    def __init__(self, pipeline, scene: "Scene", settings: "Settings", view: View) -> None:
        self.ctx = pipeline.ctx
        self.programs = pipeline.programs
        self.gpu = pipeline.gpu_scene
        self.scene, self.settings, self.view = scene, settings, view
        self.gl = pipeline.gl
        self.stats: dict = {}          # stage-specific figures, merged into frame.stats
        self._pipeline = pipeline
        self.absorbed: Stage | None = None   # the next stage, when the running one does its work
        # Slots something still reads after the running stage: a later stage or the caller
        # (Pipeline.run's ``keep``). A stage may leave unwritten an output not in it.
        self.live: frozenset[str] = frozenset()
        # The slots the caller named in Pipeline.run's ``keep`` (empty for keep=None, which
        # keeps everything without asking for anything in particular).
        self.requested: frozenset[str] = frozenset()
        # screen_path=auto: the running step's name, the way it is being timed in (None:
        # its remembered choice), and whether it drew a pass with no choice known yet.
        self.step = ""
        self.screen_trial: str | None = None
        self.screen_unmeasured = False

    # -- slots ------------------------------------------------------------------------------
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

    def value(self, slot: str, default: Any = None) -> Any:
        """A :class:`Value` slot written this frame (``default`` when none was)."""
        return self._pipeline.values.get(slot, default) if slot in self._pipeline.written else default

    def put(self, slot: str, value: Any) -> None:
        """Write a :class:`Value` slot the running stage declares."""
        if slot not in self._pipeline.running:
            raise KeyError(f"slot {slot!r} is not among the running stage's writes")
        self._pipeline.values[slot] = value

    # -- drawing ----------------------------------------------------------------------------
    def clear_stencil(self, value: int = 0) -> None:
        """Clear the stencil of the bound framebuffer (moderngl's clear leaves it)."""
        self.gl.clear_stencil(value)

    def texture_drawn(self, slot: str) -> moderngl.Texture:
        """The texture a pass of the running stage draws ``slot`` into: its second texture
        when the stage also reads it (see :meth:`framebuffer`)."""
        p = self._pipeline
        return p.textures[slot + BACK] if slot in p.in_place else p.textures[slot]

    def framebuffer(self, colors: Sequence[str], depth: str | None = None) -> moderngl.Framebuffer:
        """A framebuffer over these slots. A slot the stage both reads and writes is drawn
        into its second texture, so ``texture(slot)`` still gives the previous contents."""
        pick = self.texture_drawn
        return self._pipeline.framebuffer(tuple(pick(c) for c in colors), pick(depth) if depth else None)

    def fullscreen(self, program: moderngl.Program) -> None:
        self._pipeline.fullscreen_vao(program).render(moderngl.TRIANGLES, vertices=3)

    @staticmethod
    def uniforms(program: moderngl.Program, **values) -> None:
        """Set uniforms by name, skipping any the compiler removed. Matrices are numpy
        arrays in maths order (row = output), sent column-major as GLSL expects."""
        table = members(program)
        for name, value in values.items():
            member = table.get(name)
            if member is None:
                continue
            if isinstance(value, np.ndarray):
                member.write(np.ascontiguousarray(value.T, np.float32).tobytes())
            else:
                member.value = value

    def bind(self, program: moderngl.Program, **samplers: "str | moderngl.Texture | moderngl.TextureArray") -> None:
        """Bind textures to a program's samplers: a slot by name (``s_depth="depth"``) or a
        texture a stage owns. Each sampler of a program keeps the unit it was first given
        (units are assigned here only), so binds made at different times never collide."""
        table = members(program)
        units = table.setdefault(_UNITS, {})
        for uniform, source in samplers.items():
            unit = units.setdefault(uniform, len(units))
            (self.texture(source) if isinstance(source, str) else source).use(unit)
            member = table.get(uniform)
            if member is not None:
                member.value = unit

    # -- full-screen passes -----------------------------------------------------------------
    @property
    def compute_screen(self) -> bool:
        """Whether the running stage's full-screen passes run as compute shaders
        (``screen_path``; with ``auto`` the way measured faster for this stage, fragment
        until it is measured)."""
        path = self.settings.screen_path
        if not compute_available(self.ctx):
            return False
        if path == "auto":
            path = self.screen_trial or self._pipeline.screen_paths.known().get(self.step)
            if path is None:
                self.screen_unmeasured = True
                return False
        return path == "compute"

    def screen_pass(self, fragment: str, outputs: Mapping[str, str], defines: Mapping[str, object] | None = None,
                    add: bool = False, stencil: str | None = None) -> "ScreenPass":
        """A full-screen pass of ``fragment`` writing ``outputs`` (its output variables ->
        slots, in location order), drawn by :meth:`ScreenPass.draw`. ``add`` adds it to what
        the slots hold (ONE/ONE blending); ``stencil`` names the depth-stencil slot whose
        stencil test (set by the stage) limits the draw, which a compute pass cannot use:
        a stage that needs it checks ``compute_screen`` and selects its pixels in the shader."""
        return ScreenPass(self, fragment, dict(outputs), defines, add, stencil)

    @contextmanager
    def timed(self, name: str):
        """Charge the GPU work inside to stage ``name`` rather than the running stage (the
        shadow maps of a later batch, rendered in the middle of the light pass)."""
        with self._pipeline.timers.time_as(name):
            yield


class ScreenPass:
    """A full-screen pass of one fragment file (``FrameIO.screen_pass``): a triangle over the
    viewport into a framebuffer of its output slots, or with ``screen_path=compute`` the same
    code as a compute shader storing to the slots' images (rawk.shaders.assemble_screen).
    ``program`` takes the pass's samplers and uniforms (``io.bind``, ``io.uniforms``)."""

    def __init__(self, io: FrameIO, fragment: str, outputs: dict[str, str],
                 defines: Mapping[str, object] | None, add: bool, stencil: str | None) -> None:
        self._io, self.outputs, self.add, self.stencil = io, outputs, add, stencil
        self.compute = io.compute_screen
        ways = io.stats.setdefault("screen_paths", {})    # by step: auto may mix them
        ways[io.step] = "compute" if self.compute else "fragment"
        io.stats["screen_path"] = ways[io.step] if len(set(ways.values())) == 1 else "mixed"
        if self.compute:
            p = io._pipeline
            images = tuple((var, p.slot_format(slot), add) for var, slot in outputs.items())
            self.program = io.programs.screen(fragment, defines, images)
        else:
            self.program = io.programs.get("fullscreen.vert", fragment, defines=defines)

    @property
    def size(self) -> tuple[int, int]:
        """The size of the pass's (first) output, in pixels."""
        return self._io.texture_drawn(next(iter(self.outputs.values()))).size

    def draw(self) -> None:
        io, ctx = self._io, self._io.ctx
        if not self.compute:
            io.framebuffer(list(self.outputs.values()), self.stencil).use()
            if self.add:
                ctx.blend_equation = moderngl.FUNC_ADD
                ctx.blend_func = moderngl.ONE, moderngl.ONE
                ctx.enable(moderngl.BLEND)
            io.fullscreen(self.program)
            if self.add:
                ctx.disable(moderngl.BLEND)
            return
        for unit, slot in enumerate(self.outputs.values()):
            io.texture_drawn(slot).bind_to_image(unit, read=self.add, write=True)
        w, h = self.size
        io.uniforms(self.program, u_screen_size=(w, h))
        self.program.run(-(-w // SCREEN_GROUP), -(-h // SCREEN_GROUP))
        # What the images hold is read next by samplers, framebuffers or readback.
        ctx.memory_barrier()


__all__ = ["Stage", "Target", "Value", "OVER", "FORMATS", "FLIP_Y", "FRONT_FACE", "View", "FrameIO", "ScreenPass", "members"]
