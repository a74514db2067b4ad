"""What a render returns, without OpenGL: the :class:`Frame`, the names of its arrays, and
the tables that go with it. The GPU renderer (rawk.renderer) and the CPU reference
(rawk.reference) both build their frames from these."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ContextError

if TYPE_CHECKING:
    from .scene import Camera, Scene


@dataclass
class Frame:
    """One rendered frame. Arrays are H x W (x C), row 0 at the top; an output the render
    was not asked for (``outputs=``) is None. The G-buffer outputs (normal, albedo,
    instance, semantic) are of the opaque and skin surfaces: blended (transparent) objects
    do not change them."""
    color: np.ndarray | None   # uint8 RGB, display-ready
    hdr: np.ndarray | None     # float32 linear radiance before post effects
    depth: np.ndarray | None   # float32 linear view depth, inf where nothing was hit
    stats: dict[str, Any] = field(default_factory=dict)
    normal: np.ndarray | None = None     # float32 world-space unit normals, 0 where nothing was hit
    albedo: np.ndarray | None = None     # float32 linear base colour, 0 where nothing was hit
    instance: np.ndarray | None = None   # int32 MeshInstance.id, -1 where nothing was hit
    semantic: np.ndarray | None = None   # int32 label id (meta["labels"]), -1 where nothing was hit
    # The camera (K, poses, near/far, size, projection) and the instance/label tables.
    meta: dict[str, Any] = field(default_factory=dict)
    # Slots asked for by name in ``outputs=`` (``"light"``, ``"gbuffer.normal"``, ...): the
    # target's raw texels, H x W x components, row 0 at the top; ``"shadows"``: the cube
    # maps' layers, L x R x R x 1.
    slots: dict[str, np.ndarray] = field(default_factory=dict)

    def _repr_png_(self) -> bytes | None:
        """Jupyter shows a Frame as its colour image."""
        if self.color is None:
            return None
        import io

        from PIL import Image
        buf = io.BytesIO()
        Image.fromarray(self.color).save(buf, format="PNG")
        return buf.getvalue()


# The Frame's images, in field order: what ``outputs=`` may name.
ALL_OUTPUTS = ("color", "hdr", "depth", "normal", "albedo", "instance", "semantic")
OUTPUTS = ("color", "hdr", "depth")                  # the default: what a frame is for viewing
# Read from the G-buffer: pipeline=forward has none.
GBUFFER_OUTPUTS = ("normal", "albedo", "instance", "semantic")


LOOKUP_IDS = 1 << 20   # ids below this: semantic_from_instance gathers from a table (4 MiB at most)


def semantic_from_instance(instance: np.ndarray, table: dict[str, Any]) -> np.ndarray:
    """The semantic image of an instance image: each id's mesh label's id, -1 stays -1."""
    ids = np.array([m["id"] for m in table["instances"]], np.int64)
    labels = np.array([table["labels"][m["label"]] for m in table["instances"]], np.int32)
    top = int(ids.max()) if len(ids) else -1
    unknown = ContextError("semantic: the instance target holds an id no mesh has (a bug)")
    if instance.size and (instance.min() < -1 or instance.max() > top):
        raise unknown
    if top < LOOKUP_IDS:
        # A table indexed by id + 1 (-1: nothing hit, -2: no such mesh): one gather instead
        # of a sorted search per pixel (BENCHMARKS.md, "Dataset outputs").
        lut = np.full(top + 2, -2, np.int32)
        lut[0] = -1
        lut[ids + 1] = labels
        out = lut[instance + 1]
        if (out == -2).any():
            raise unknown
        return out
    order = np.argsort(ids)
    ids, labels = ids[order], labels[order]
    hit = instance >= 0
    out = np.full(instance.shape, -1, np.int32)
    at = np.minimum(np.searchsorted(ids, instance[hit]), len(ids) - 1)
    if not np.array_equal(ids[at], instance[hit]):
        raise unknown
    out[hit] = labels[at]
    return out


def frame_meta(scene: Scene, camera: Camera, width: int, height: int) -> dict[str, Any]:
    """What a dataset needs besides the images: the camera and the instance/label tables."""
    return {"camera": camera.metadata(width, height), **scene.instance_table()}
