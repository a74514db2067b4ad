"""Tiled light pass (``light_bounds=tiled``): one full-screen pass loops, per pixel, over the
lights whose screen box touches the pixel's tile, instead of blending one box per light.

Where many lights cover the same pixels, per-light blending is the light pass's floor (each
light re-reads the G-buffer and read-modify-writes the light buffer); the tiled pass reads
the G-buffer once and sums in registers (fp32), writing the light buffer once (the approach
of tiled/clustered shading, e.g. The-Forge; GL 3.3 has no compute shaders, so the lists are
binned on the CPU). Each light's box is the one ``glsl/lighting/light.geom`` builds: the
exact screen box of its ellipsoid, held for a spot to the box of its cone's hull; a tile's list is a bit mask over the frame's
unshadowed lights. Shadowed lights keep their per-light boxes (they are drawn per batch of
cube maps after this pass).
"""
from __future__ import annotations

import math

import moderngl
import numpy as np

from ..errors import ContextError
from ..scene.values import FLOAT32_MAX

# Per light, 4 vec4 of a uniform block (std140): (centre, colour r), the unit-sphere map's
# columns with colour g, b and 0 in w. A uniform block, not a texture: per-pixel texel
# fetches of every light's data cost more than the lighting itself on llvmpipe. When a spot
# light is among them, a fifth vec4 holds each light's cone (CONE_VEC4S).
VEC4S = 4
CONE_VEC4S = 5


def block_lights(ctx) -> int:
    """Lights one pass's uniform block holds: a multiple of 32 (whole mask words), at most
    1,024; GL 3.3 guarantees 16 KiB (256 lights)."""
    return max(32, min(1024, ctx.info["GL_MAX_UNIFORM_BLOCK_SIZE"] // (16 * VEC4S)) // 32 * 32)


def cone_block_lights(per_block: int) -> int:
    """Lights of CONE_VEC4S vec4 that fit the block of ``per_block`` lights of VEC4S."""
    return max(32, per_block * VEC4S // CONE_VEC4S // 32 * 32)


def spots(data: np.ndarray) -> np.ndarray:
    """Which of ``data``'s lights (pack_lights rows) are spots: a cos outer above NO_CONE's."""
    return data[:, 16] > -1.0


def has_cones(data: np.ndarray) -> bool:
    """Whether any of ``data``'s lights is a spot."""
    return bool(spots(data).any())


def light_boxes(data: np.ndarray, view_matrix: np.ndarray, proj: np.ndarray, near: float,
                size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per light of ``data`` (gpu_scene.pack_lights rows, world space): its pixel box
    ``(x0, y0, x1, y1)`` (inclusive, in gl_FragCoord pixels of ``proj``), whether it is on screen, and
    its view-space centre and unit-sphere map. The box is the ellipsoid's exact screen box
    (its dual quadric's tangent planes), one pixel wider against rounding; the whole viewport
    when the eye is inside the ellipsoid or it crosses the near plane (as light.geom). A
    spot's is held to its cone's box too (cone_boxes)."""
    w, h = size
    n = len(data)
    v3 = view_matrix[:3, :3]
    centre = data[:, 0:3].astype(np.float64) @ v3.T + view_matrix[:3, 3]
    axes = np.einsum("ij,njk->nik", v3, data[:, 3:12].astype(np.float64).reshape(n, 3, 3).transpose(0, 2, 1))
    to_unit = np.linalg.inv(axes)
    rz = np.linalg.norm(axes[:, 2, :], axis=1)             # half extent along view z: |row z|
    visible = centre[:, 2] - rz <= -near                   # not wholly behind the near plane
    eye = np.einsum("nij,nj->ni", to_unit, -centre)
    full = (np.einsum("ni,ni->n", eye, eye) <= 1.0) | (centre[:, 2] + rz > -near)
    hmat = np.zeros((n, 4, 4))
    hmat[:, :3, :3], hmat[:, :3, 3], hmat[:, 3, 3] = axes, centre, 1.0
    dual = hmat @ np.diag([1.0, 1.0, 1.0, -1.0]) @ hmat.transpose(0, 2, 1)
    d = proj @ dual @ proj.T
    d33 = d[:, 3, 3]
    d03 = d[:, [0, 1], 3]
    disc = d03 * d03 - d[:, [0, 1], [0, 1]] * d33[:, None]
    full |= (disc < 0).any(axis=1)
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r0, r1 = (d03 - root) / d33[:, None], (d03 + root) / d33[:, None]
    pixel = np.array([2.0 / w, 2.0 / h])
    lo = np.maximum(np.minimum(r0, r1) - pixel, -1.0)
    hi = np.minimum(np.maximum(r0, r1) + pixel, 1.0)
    lo[full], hi[full] = -1.0, 1.0
    visible &= full | (lo < hi).all(axis=1)
    spot = spots(data)
    if spot.any():
        clo, chi, hit = cone_boxes(centre[spot], axes[spot], data[spot, 16].astype(np.float64), proj, near)
        lo[spot] = np.maximum(lo[spot], np.maximum(clo - pixel, -1.0))
        hi[spot] = np.minimum(hi[spot], np.minimum(chi + pixel, 1.0))
        visible[spot] &= hit & (lo[spot] < hi[spot]).all(axis=1)
    scale = np.array([w, h]) / 2.0
    boxes = np.empty((n, 4), np.int64)
    boxes[:, :2] = np.clip(np.floor((lo + 1.0) * scale), 0, [w - 1, h - 1])
    boxes[:, 2:] = np.clip(np.ceil((hi + 1.0) * scale) - 1, 0, [w - 1, h - 1])
    return boxes, visible, (centre, to_unit)


def cone_boxes(centre: np.ndarray, axes: np.ndarray, cos_outer: np.ndarray, proj: np.ndarray,
               near: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """light.geom's cone_box for m spots (view-space centres, semi-axis columns, the axis
    along column 2): the NDC box of the hull of the apex, an octagon round the circle where
    the cone meets the sphere and that octagon at the sphere's reach, clipped to the near
    plane; and whether any of the hull is in front of it."""
    sin_outer = np.sqrt(np.maximum(1.0 - cos_outer * cos_outer, 0.0))
    spread = sin_outer / math.cos(math.pi / 8.0) * 1.0001          # circumscribed octagon
    phi = np.arange(8) * (math.pi / 4.0)
    side = spread[:, None, None] * (np.cos(phi)[None, :, None] * axes[:, None, :, 0]
                                    + np.sin(phi)[None, :, None] * axes[:, None, :, 1])
    low = centre[:, None] + cos_outer[:, None, None] * axes[:, None, :, 2] + side    # (m, 8, 3)
    high = centre[:, None] + axes[:, None, :, 2] + side
    apex = np.repeat(centre[:, None], 8, axis=1)
    ring = np.roll(np.arange(8), -1)
    corners = np.concatenate([centre[:, None], low, high], axis=1)
    # The hull's edges: apex to the low ring, round each ring, and low to high.
    a = np.concatenate([apex, low, low, high], axis=1)
    b = np.concatenate([low, low[:, ring], high, high[:, ring]], axis=1)
    sa, sb = a[..., 2] + near, b[..., 2] + near           # < 0: in front of the near plane
    cross = (sa < 0.0) != (sb < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, sa / (sa - sb), 0.0)
    points = np.concatenate([corners, a + t[..., None] * (b - a)], axis=1)
    keep = np.concatenate([corners[..., 2] + near <= 0.0, cross], axis=1)
    clip = np.concatenate([points, np.ones(points.shape[:2] + (1,))], axis=2) @ proj.T
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc = clip[..., :2] / clip[..., 3:4]
    lo = np.where(keep[..., None], ndc, np.inf).min(axis=1)
    hi = np.where(keep[..., None], ndc, -np.inf).max(axis=1)
    return lo, hi, keep.any(axis=1)


def tile_masks(boxes: np.ndarray, visible: np.ndarray, size: tuple[int, int], tile: int) -> np.ndarray:
    """(words + 1, tiles_y, tiles_x) uint32: bit i % 32 of word i // 32 is set in every tile
    that light i's box touches; the last "word" is the tile's first nonzero word in its low
    16 bits and one past its last in the high 16, so a pixel skips a sparse tile's zeros."""
    tx, ty = -(-size[0] // tile), -(-size[1] // tile)
    words = max(1, -(-len(boxes) // 32))
    masks = np.zeros((words + 1, ty, tx), np.uint32)
    t = boxes // tile
    for i in np.flatnonzero(visible):
        x0, y0, x1, y1 = t[i]
        masks[i >> 5, y0:y1 + 1, x0:x1 + 1] |= np.uint32(1 << (i & 31))
    used = masks[:words] != 0
    first = np.where(used.any(axis=0), used.argmax(axis=0), 0)
    last = np.where(used.any(axis=0), words - used[::-1].argmax(axis=0), 0)
    masks[words] = first.astype(np.uint32) | (last.astype(np.uint32) << 16)
    return masks


class TiledLights:
    """The per-frame light block and tile-mask texture of the tiled pass."""

    def __init__(self) -> None:
        self.lights: moderngl.Buffer | None = None    # VEC4S vec4 a light, in chunks of block_lights
        self.masks: moderngl.Texture | None = None    # R32UI: tile_masks() word w of tile (x, y) at (x, y + w * tiles_y)

    @property
    def nbytes(self) -> int:
        return ((self.lights.size if self.lights is not None else 0)
                + (self.masks.width * self.masks.height * 4 if self.masks is not None else 0))

    def release(self) -> None:
        for obj in (self.lights, self.masks):
            if obj is not None:
                obj.release()
        self.lights = self.masks = None

    def upload(self, io, data: np.ndarray, tile: int, per_block: int,
               vec4s: int = VEC4S) -> tuple[tuple[int, int], int, int]:
        """Bin ``data``'s lights into tiles and upload the block (``vec4s`` a light: the
        cones in the fifth when CONE_VEC4S) and the masks; returns the tile grid, the mask
        words per tile and the (light, tile) pairs."""
        view, ctx = io.view, io.ctx
        size = (view.width, view.height)
        boxes, visible, (centre, to_unit) = light_boxes(data, view.view, view.proj, view.camera.near, size)
        masks = tile_masks(boxes, visible, size, tile)
        words, ty, tx = masks.shape[0] - 1, masks.shape[1], masks.shape[2]
        n = len(data)
        packed = np.zeros((-(-n // per_block) * per_block, vec4s, 4), np.float32)
        # A view-space centre past fp32's range is clipped, not cast to inf with a warning.
        packed[:n, 0, :3] = np.clip(centre, -FLOAT32_MAX, FLOAT32_MAX)
        packed[:n, 1:4, :3] = to_unit.transpose(0, 2, 1)   # columns, as mat3() takes them
        packed[:n, 0:3, 3] = data[:, 12:15]                # colour * intensity
        if vec4s == CONE_VEC4S:
            packed[:n, 4, :2] = data[:, 15:17]             # cone (cos inner, cos outer)
        if self.lights is None or self.lights.size < packed.nbytes:
            if self.lights is not None:
                self.lights.release()
            self.lights = ctx.buffer(reserve=packed.nbytes)
        self.lights.write(packed)
        limit = ctx.info["GL_MAX_TEXTURE_SIZE"]
        rows = ty * (words + 1)
        if max(tx, rows) > limit:
            raise ContextError(f"light_bounds=tiled: {n} lights over {tx}x{ty} tiles need a "
                               f"{tx}x{rows} mask texture, past this GPU's limit of {limit}: "
                               "fewer lights or a larger light_tile")
        if self.masks is None or self.masks.size != (tx, rows):
            if self.masks is not None:
                self.masks.release()
            self.masks = ctx.texture((tx, rows), 1, dtype="u4")
            self.masks.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.masks.write(masks)
        t = boxes // tile
        pairs = int(((t[:, 2] - t[:, 0] + 1) * (t[:, 3] - t[:, 1] + 1))[visible].sum())
        return (tx, ty), words, pairs
