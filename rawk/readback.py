"""Turning a frame's targets into numpy: which target each output reads, reading it (at
once or queued into pixel buffers) and assembling the Frame."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import moderngl
import numpy as np

from .errors import SettingsError
from .frame import ALL_OUTPUTS, Frame, semantic_from_instance
from .pipeline import Pipeline, View
from .settings import Settings
from .stages.slots import gbuffer_defines


NUMPY = {"f1": np.uint8, "f2": np.float16, "f4": np.float32, "i4": np.int32}


# Each output: the target it is read from and the channels kept of it.
OUTPUT_SOURCES = {"color": ("color", 3), "hdr": ("hdr", 3), "depth": ("depth", 1),
            "normal": ("gbuffer.normal", 3), "albedo": ("gbuffer.albedo", 3),
            "instance": ("gbuffer.instance", 1), "semantic": ("gbuffer.instance", 1)}
assert tuple(OUTPUT_SOURCES) == ALL_OUTPUTS


def split_outputs(outputs) -> tuple[list[str], list[str]]:
    """``outputs`` split into Frame array names (in ALL_OUTPUTS order) and slot names
    (``frame.slots``; checked once the frame has run: which slots exist depends on it)."""
    if isinstance(outputs, str):
        outputs = (outputs,)
    for name in outputs:
        if not isinstance(name, str) or not name:
            raise SettingsError(f"outputs: expected names of Frame arrays ({', '.join(ALL_OUTPUTS)}) "
                                f"or of slots, got {name!r}")
    extra = sorted(set(outputs) - set(ALL_OUTPUTS))
    return [name for name in ALL_OUTPUTS if name in outputs], extra


def output_reads(wanted: list[str]) -> dict[str, int]:
    """The targets the outputs read, each once, with the channels kept."""
    return {OUTPUT_SOURCES[name][0]: OUTPUT_SOURCES[name][1] for name in wanted}


@dataclass(frozen=True)
class Layout:
    """How one target reads back: the channels kept, in the target's own element type (GL
    drops the other channels while it copies: numpy's strided copy of them costs ~5x)."""
    height: int
    width: int
    channels: int
    gl_dtype: str        # moderngl's: "f1" (normalised bytes), "f2", "f4"

    @classmethod
    def of(cls, tex: moderngl.Texture, channels: int) -> "Layout":
        return cls(tex.height, tex.width, channels, tex.dtype)

    @property
    def dtype(self) -> type:
        return NUMPY[self.gl_dtype]

    @property
    def nbytes(self) -> int:
        return self.height * self.width * self.channels * np.dtype(self.dtype).itemsize

    def empty(self) -> np.ndarray:
        return np.empty((self.height, self.width, self.channels), self.dtype)

    def read(self, fbo: moderngl.Framebuffer, into) -> None:
        """Queue (into a pixel buffer) or do (into an array) the read of ``fbo``'s first
        attachment. Rows come top-down: the camera's projection flips y (base.FLIP_Y)."""
        fbo.read_into(into, (0, 0, self.width, self.height), components=self.channels,
                      dtype=self.gl_dtype, alignment=1)

    def image(self, raw: np.ndarray) -> np.ndarray:
        """``raw`` as the frame holds it: float32 where the target is fp16."""
        return raw.astype(np.float32) if raw.dtype == np.float16 else raw


# Targets read back through glsl/include/gbuffer.glsl's decoding where the layout stores
# codes (gbuffer=compact); the full layout's fp16 values are read as they are.
DECODED = ("gbuffer.normal", "gbuffer.albedo")


def source(pipeline: Pipeline, name: str, settings: Settings | None = None) -> moderngl.Texture:
    """The texture an output reads from: depth through the pass that marks misses inf, the
    compact G-buffer's normal and albedo through the pass that decodes them (``settings``:
    the frame's; None reads the full layout's targets)."""
    if name == "depth":
        return pipeline.readback_depth()
    if name in DECODED and settings is not None and settings.get("gbuffer") != "full":
        return pipeline.readback_gbuffer(name, gbuffer_defines(settings))
    return pipeline.textures[name]


def read(pipeline: Pipeline, tex: moderngl.Texture, channels: int) -> np.ndarray:
    """A target as an H x W x channels array, row 0 at the top."""
    layout = Layout.of(tex, channels)
    out = layout.empty()
    layout.read(pipeline.framebuffer((tex,), None), out)
    return layout.image(out)


@dataclass(frozen=True)
class FrameContext:
    """What turns a frame's targets into its outputs, fixed when it is drawn."""
    wanted: tuple[str, ...]
    view: View
    meta: dict[str, Any]


def world_normals(view_normals: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """H x W x 3 view-space normals in world space (the view's rotation is orthonormal:
    n_w = R^T n_v, here as rows times R), renormalised after fp16 storage, in float32
    (2e-7 from float64); zeros (nothing hit) stay zero. One (N, 3) x (3, 3) product and an
    einsum: this is a dataset's per-frame CPU cost (BENCHMARKS.md, "Dataset outputs")."""
    n = view_normals.reshape(-1, 3).astype(np.float32) @ rotation.astype(np.float32)
    length2 = np.einsum("ij,ij->i", n, n)
    inverse = np.zeros_like(length2)
    np.divide(1.0, np.sqrt(length2), out=inverse, where=length2 > 0)
    n *= inverse[:, None]
    return n.reshape(view_normals.shape)


def make_frame(arrays: dict[str, np.ndarray], stats: dict[str, Any], context: FrameContext) -> Frame:
    """The Frame of the targets read back (by slot)."""
    out: dict[str, np.ndarray] = {}
    for name in context.wanted:
        raw = arrays[OUTPUT_SOURCES[name][0]]
        if name in ("depth", "instance", "semantic"):
            raw = raw[:, :, 0]
        if name == "hdr":
            raw = raw.astype(np.float32, copy=False)
        elif name == "normal":
            raw = world_normals(raw, context.view.view[:3, :3])
        elif name == "albedo":
            raw = raw.astype(np.float32)
        elif name == "semantic":
            raw = semantic_from_instance(raw, context.meta)
        out[name] = raw
    return Frame(out.get("color"), out.get("hdr"), out.get("depth"), stats,
                 out.get("normal"), out.get("albedo"), out.get("instance"), out.get("semantic"),
                 context.meta)
