"""What a render stage is: a declaration of slots, a ``needed`` test and an ``execute``.

A stage names the slots it reads and the targets it writes (format and size rule), with no
GL in the declaration; the pipeline allocates the targets, wires slots by name, times the
stage and skips it when ``needed`` is false. A stage builds its programs once per set of
defines (through the shared cache) and allocates nothing while executing.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Mapping

import numpy as np

if TYPE_CHECKING:
    from ..pipeline import FrameIO
    from ..scene import Scene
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

    @property
    def is_depth(self) -> bool:
        return self.format.startswith("depth")


# The camera's projection flips y, so GL's first row (gl_FragCoord.y = 0) is the image's top
# row and every target reads back top-down with no flip. Its winding flips with it: the
# frame's front faces are clockwise (stages that draw with another projection, the shadow
# maps, set their own and put this back).
FLIP_Y = np.diag([1.0, -1.0, 1.0, 1.0])
FRONT_FACE = "cw"


# A stage that draws over an existing slot (blending onto it) declares it with OVER: the
# pipeline allocates nothing for it and the slot keeps its texture.
OVER = None


class Stage:
    """Base of every stage. Subclasses set ``name`` and override the hooks."""
    name: ClassVar[str]

    def reads(self, settings: "Settings") -> tuple[str, ...]:
        """Slots this stage samples; a slot no stage wrote this frame is simply absent."""
        return ()

    def writes(self, settings: "Settings") -> Mapping[str, Target]:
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
