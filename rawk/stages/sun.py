"""Cascaded shadow maps of directional lights (``sun_shadows``): per shadowed sun, the view
depths from the near plane to the scene's far side split into ``sun.cascades`` slices,
each shadowed by an orthographic map along the light.

* Splits: the practical scheme (Zhang et al., "Parallel-Split Shadow Maps", 2006), slice i
  of N ending at λ n (f/n)^(i/N) + (1 − λ)(n + (f − n) i/N), λ = ``sun.split``, n the near
  plane, f the farthest item's far side (at most the far plane).
* Stable under camera motion (Valient, "Stable Cascaded Shadow Maps", ShaderX6, 2008): each
  cascade is the bounding sphere of its slice, so its size does not turn with the camera;
  the radius is rounded up to a step of 2^(1/8), so a slice that changes a little keeps its
  texel size, and the box's centre is snapped to whole texels in the light's frame, so
  moving the camera moves the map by whole texels and shadow edges stay where they are.
* Depth: along the light over the scene's extent along it (every item's bounding sphere),
  the same for every cascade, stored in ``shadow.bits`` over that range and looked up with
  ESM (glsl/include/cascades.glsl) as the cube maps are, ``shadow.esm_k`` per unit of the
  cascade's width (a cube map's is per unit of its light's extent), so a cascade's shadows
  darken within ln(2)/k of its width behind the occluder; the nearest occluder is kept by
  MIN blending, both faces of every opaque part drawn.
* Cached: a cascade is drawn again only when its box, its light or an item in its box changed.

Its GPU time is its own (``sun_shadows``); the light pass and the forward shaders read the
``sun_shadows`` slot (:class:`~rawk.stages.slots.SunShadows`) where it was written.
"""
from __future__ import annotations

import math

import moderngl
import numpy as np

from ..errors import ContextError
from ..scene.lights import axis_frame
from .base import Stage
from .slots import MATERIAL_ID, MAX_CASCADES, SUN_SHADOWS, SunShadows

RADIUS_STEPS = 8        # cascade radii are powers of 2^(1/RADIUS_STEPS)


def light_frame(direction) -> np.ndarray:
    """Rows: the light's x and y axes and its direction of travel (world -> light frame)."""
    return axis_frame(direction).T


def split_depths(near: float, far: float, count: int, blend: float) -> np.ndarray:
    """The ``count + 1`` view depths bounding the slices, ``blend`` = λ (1: logarithmic)."""
    i = np.arange(count + 1) / count
    return blend * near * (far / near) ** i + (1.0 - blend) * (near + (far - near) * i)


def slice_sphere(view, a: float, b: float) -> tuple[np.ndarray, float]:
    """View-space centre and radius of a sphere around the view frustum between depths a
    and b: on the line through the two cross-sections' centres, where it fits them best."""
    sx, sy, ox, oy = view.unproject
    corners = []
    for depth in (a, b):
        scale = 1.0 if view.orthographic else depth
        corners.append([((nx * sx + ox) * scale, (ny * sy + oy) * scale, -depth)
                        for nx in (-1.0, 1.0) for ny in (-1.0, 1.0)])
    corners = np.array(corners)                               # (2, 4, 3)
    ca, cb = corners[0].mean(axis=0), corners[1].mean(axis=0)
    ra = np.linalg.norm(corners[0] - ca, axis=1).max()
    rb = np.linalg.norm(corners[1] - cb, axis=1).max()
    length = float(np.linalg.norm(cb - ca))
    s = min(max((length ** 2 + rb ** 2 - ra ** 2) / (2.0 * length), 0.0), length) if length > 0 else 0.0
    centre = ca + (cb - ca) * (s / length if length > 0 else 0.0)
    return centre, float(np.linalg.norm(corners.reshape(-1, 3) - centre, axis=1).max())


def rounded_radius(radius: float) -> float:
    """``radius`` rounded up to a power of 2^(1/RADIUS_STEPS)."""
    return 2.0 ** (math.ceil(math.log2(max(radius, 1e-30)) * RADIUS_STEPS) / RADIUS_STEPS)


def cascade_boxes(view, frame: np.ndarray, spheres: np.ndarray, cascades: int, blend: float,
                  resolution: int, bias: float):
    """(ends, boxes, (z0, z1)): each cascade's far view depth; its snapped box (centre x, y in
    the light frame, half side); the depth range along the light (``spheres``: every item's
    world bounding sphere)."""
    near, far = float(view.camera.near), float(view.camera.far)
    if len(spheres):
        depth = -(spheres[:, :3] @ view.view[2, :3] + view.view[2, 3]) + spheres[:, 3]
        far = min(far, float(depth.max()))
        along = spheres[:, :3] @ frame[2]
        z0, z1 = float((along - spheres[:, 3]).min()), float((along + spheres[:, 3]).max())
    else:
        z0, z1 = 0.0, 1.0
    far = max(far, near * 1.001)
    pad = 1e-3 * max(z1 - z0, 1e-6) + 1e-6 * max(abs(z0), abs(z1))
    z0, z1 = z0 - pad, z1 + pad
    splits = split_depths(near, far, cascades, blend)
    to_world = np.linalg.inv(view.view)
    boxes = []
    for i in range(cascades):
        centre, radius = slice_sphere(view, splits[i], splits[i + 1])
        # Room for the half texel the snap moves the centre, the normal offset and the filter.
        half = rounded_radius(radius * (1.0 + (4.0 + 4.0 * bias) / resolution))
        texel = 2.0 * half / resolution
        world = to_world[:3, :3] @ centre + to_world[:3, 3]
        x, y = (np.floor(frame[:2] @ world / texel + 0.5) * texel).tolist()
        boxes.append((x, y, half))
    return tuple(float(e) for e in splits[1:]), boxes, (z0, z1)


def cascade_matrix(frame: np.ndarray, box, z_range) -> np.ndarray:
    """World -> the cascade's clip space: x, y over its box, z over the depth range, in [-1, 1]."""
    x, y, half = box
    z0, z1 = z_range
    m = np.eye(4)
    m[0, :3], m[0, 3] = frame[0] / half, -x / half
    m[1, :3], m[1, 3] = frame[1] / half, -y / half
    m[2, :3], m[2, 3] = 2.0 * frame[2] / (z1 - z0), -2.0 * z0 / (z1 - z0) - 1.0
    return m


class SunShadowStage(Stage):
    """Cascaded shadow maps of the shadowed directional lights."""
    name = "sun_shadows"
    when = "a directional light has `shadows: true`"
    does = ("renders the cascades of each shadowed directional light (one orthographic map a "
            "cascade, `sun.*`) whose box, light or occluders changed")

    def __init__(self) -> None:
        self.texture: moderngl.TextureArray | None = None
        self._placeholder = None
        self._fbo = None
        self._signatures: dict[int, tuple] = {}       # layer -> what it was drawn from

    def needed(self, scene, settings) -> bool:
        return any(l.shadows for l in scene.directional_lights())

    def writes(self, settings):
        return {"sun_shadows": SUN_SHADOWS}

    @property
    def nbytes(self) -> int:
        if self.texture is None:
            return 0
        t = self.texture
        return t.width * t.height * t.layers * (2 if t.dtype == "nu2" else 4)

    def release(self) -> None:
        for obj in (self._fbo, self._placeholder, self.texture):
            if obj is not None:
                obj.release()
        self.texture = self._fbo = self._placeholder = None
        self._signatures = {}

    def _ensure(self, io, resolution: int, bits: int, layers: int) -> None:
        dtype = "nu2" if bits == 16 else "f4"
        t = self.texture
        if t is not None and (t.width, t.layers, t.dtype) == (resolution, layers, dtype):
            return
        self.release()
        try:
            self.texture = io.ctx.texture_array((resolution, resolution, layers), 1, dtype=dtype)
        except moderngl.Error as e:
            raise ContextError(f"could not allocate {layers} cascade maps of {resolution}^2 at {bits} "
                               f"bits: {e}; lower sun.resolution or sun.cascades") from None
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.texture.repeat_x = self.texture.repeat_y = False
        # As the cube pool: a framebuffer over a placeholder, its attachment replaced by a
        # layer of the array through raw GL (moderngl cannot attach array layers).
        self._placeholder = io.ctx.renderbuffer((1, 1), 1, dtype="f1")
        self._fbo = io.ctx.framebuffer([self._placeholder])
        self._fbo.viewport = (0, 0, resolution, resolution)

    def execute(self, io) -> None:
        s, view, ctx = io.settings.sun, io.view, io.ctx
        suns = [l for l in io.scene.directional_lights() if l.shadows]
        self._ensure(io, s.resolution, io.settings.shadow.bits, len(suns) * s.cascades)
        opaque = io.gpu.opaque(MATERIAL_ID)
        spheres = np.array([it.sphere for it in io.gpu.items], np.float64).reshape(-1, 4)
        prog = io.programs.get("shadows/sun.vert", "shadows/sun.frag")
        matrices, layers, ranges, drawn, ends, texels = {}, {}, {}, 0, (), ()
        for k, light in enumerate(suns):
            frame = light_frame(light.direction)
            ends, boxes, z_range = cascade_boxes(view, frame, spheres, s.cascades, s.split,
                                                 s.resolution, s.bias)
            texels = tuple(2.0 * b[2] / s.resolution for b in boxes)
            layers[id(light)] = k * s.cascades
            ranges[id(light)] = z_range[1] - z_range[0]
            matrices[id(light)] = np.array([cascade_matrix(frame, b, z_range) for b in boxes])
            local = opaque.spheres[:, :3] @ frame[:2].T if len(opaque.items) else np.zeros((0, 2))
            for c, box in enumerate(boxes):
                reach = box[2] + opaque.spheres[:, 3] if len(opaque.items) else np.zeros(0)
                inside = np.flatnonzero((np.abs(local - box[:2]) <= reach[:, None]).all(axis=1))
                items = [opaque.items[j] for j in inside]
                layer = k * s.cascades + c
                signature = (id(light), light.version, box, z_range, tuple(
                    (id(it.instance), it.instance.version, it.mesh.count) for it in items))
                if self._signatures.get(layer) == signature:
                    continue
                self._draw(io, prog, layer, matrices[id(light)][c], items)
                self._signatures[layer] = signature
                drawn += 1
        io.put("sun_shadows", SunShadows(self.texture, s.resolution, s.cascades, ends, texels,
                                         matrices, layers, ranges))
        io.stats.update(sun_cascades_rendered=drawn, sun_shadow_bytes=self.nbytes)

    def _draw(self, io, prog, layer: int, matrix: np.ndarray, items) -> None:
        """Clear one cascade's layer to 1 (no occluder) and draw ``items`` into it."""
        ctx = io.ctx
        io.gl.framebuffer_texture_layer(self._fbo.glo, io.gl.COLOR_ATTACHMENT0, self.texture.glo, layer)
        self._fbo.use()
        self._fbo.clear(1.0, 1.0, 1.0, 1.0)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.MIN
        io.uniforms(prog, u_cascade=matrix)
        masked = io.programs.get("shadows/sun.vert", "shadows/sun.frag", defines={"MASK": 1})
        io.uniforms(masked, u_cascade=matrix)
        for item in items:   # culling is off: back faces cast too (single- or double-sided)
            surface = item.surface
            if surface is not None and surface.alpha_cutoff is not None:   # a cut-out's holes
                io.bind(masked, s_texture=item.texture)
                io.uniforms(masked, u_model=item.model, u_alpha=surface.alpha,
                            u_alpha_cutoff=surface.alpha_cutoff, u_uv_base=surface.uv_base)
                io.gpu.vao(masked, item.mesh).render(moderngl.TRIANGLES)
            else:
                io.uniforms(prog, u_model=item.model)
                io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.BLEND)


__all__ = ["SunShadowStage", "cascade_boxes", "cascade_matrix", "light_frame", "split_depths",
           "MAX_CASCADES"]
