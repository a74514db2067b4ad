"""Blended objects (``kind: "transparent"``): left out of the G-buffer, drawn after the
resolve, depth-tested against the opaque depth without writing it, lit forward by the exact
model, and composited ``opacity * lit + (1 - opacity) * behind``.

Only lights whose volume touches an object are sent with it: each object gets a contiguous
range of a per-frame light texture (5 RGBA32F texels a light, PER_ROW lights a row), culled
on the CPU by bounding spheres. ``pipeline=forward`` (ForwardStage, below) lights every
opaque part the same way. Shadowed lights use their cube map when it is resident after the light pass (with
more visible shadowed lights than the pool holds, only the last batch's are; the stats say
how many were left unshadowed).
"""
from __future__ import annotations

import moderngl
import numpy as np

from ..errors import ContextError
from ..gpu_scene import light_cone
from .base import OVER, Stage, Target
from .slots import (HDR, MATERIAL_ID, MAX_SHADOWED_SUNS, MAX_SUNS, ambient_defines, ambient_uniforms,
                    sun_defines, sun_groups, sun_uniforms)

TEXELS = 5   # per light: centre + extent, three rows of the unit-sphere map (the first two
             # with a spot's cone, cos inner and cos outer, in w), colour + layer
PER_ROW = 204  # lights a texture row holds: 1020 texels, under GL 3.3's minimum size of 1024


def _is_blended(scene) -> bool:
    return "transparent" in scene.material_kinds()


class TransparentStage(Stage):
    name = "transparent"

    def __init__(self) -> None:
        self._lights: moderngl.Texture | None = None
        self._no_shadow: moderngl.Texture | None = None

    def needed(self, scene, settings) -> bool:
        return _is_blended(scene)

    def reads(self, settings):
        return ("zbuffer",)

    def optional_reads(self, settings):
        return ("shadows", "sun_shadows")

    def writes(self, settings):
        # Drawn over "hdr" as it is (blending, not a copy); WBOIT's two sums are its own.
        out = {"hdr": OVER}
        if settings.transparency == "wboit":
            out.update({"wboit.accum": Target("rgba16f"), "wboit.weight": Target("rgba16f")})
        return out

    @property
    def nbytes(self) -> int:
        return sum(t.width * t.height * 16 for t in (self._lights,) if t is not None)

    def release(self) -> None:
        for t in (self._lights, self._no_shadow):
            if t is not None:
                t.release()
        self._lights = self._no_shadow = None

    def _light_rows(self, io, items) -> tuple[list[tuple[int, int]], int]:
        """Upload every item's light list; return each item's (first, count)."""
        view, scene = io.view, io.scene
        eye = np.asarray(view.camera.position, np.float64)
        shadows = io.value("shadows")
        layers = shadows.layers if shadows is not None else {}
        lights = [l for l in scene.lights if l.intensity > 0 and any(l.color) and not l.directional]
        # Each light's TEXELS * 4 floats once, then every (item, light) pair whose bounding
        # spheres meet, in item order and light order within an item (numpy, not a loop
        # over pairs: 65 parts x 1,024 lights cost ~0.9 s a frame in Python).
        centres = np.array([l.position for l in lights], np.float64).reshape(-1, 3)
        table = np.zeros((len(lights), TEXELS * 4), np.float64)
        reach = np.zeros(len(lights))
        shadowed_out = np.zeros(len(lights), bool)
        for i, l in enumerate(lights):
            # diag(1/r) R^T, sent by columns: the shader's mat3() takes columns.
            to_unit = np.asarray(l.rotation_matrix()) / np.asarray(l.radii, np.float64)   # its transpose
            reach[i] = max(l.radii)
            layer = layers.get(id(l), -1) if l.shadows else -1
            shadowed_out[i] = l.shadows and layer < 0
            cone = light_cone(l)
            table[i] = [*(centres[i] - eye), reach[i], *to_unit[0], cone[0],
                        *to_unit[1], cone[1], *to_unit[2], 0, *(np.asarray(l.color) * l.intensity), layer]
        near = np.zeros((len(items), len(lights)), bool)
        if lights and items:
            spheres = np.array([item.sphere for item in items], np.float64)
            step = max(1, 1_000_000 // len(lights))      # bounds the distance array's size
            for a in range(0, len(items), step):
                part = spheres[a:a + step]
                near[a:a + step] = (np.linalg.norm(centres[None] - part[:, None, :3], axis=2)
                                    <= reach[None] + part[:, 3:4])
        counts = near.sum(axis=1)
        firsts = np.concatenate([[0], np.cumsum(counts)[:-1]]) if len(items) else np.zeros(0, int)
        ranges = [(int(f), int(c)) for f, c in zip(firsts, counts)]
        pairs = np.nonzero(near)[1]          # row-major: item by item, lights in order
        rows = table[pairs]
        unshadowed = int(shadowed_out[pairs].sum())
        height = max(1, -(-len(rows) // PER_ROW))
        data = np.zeros((height * PER_ROW, TEXELS * 4), np.float32)
        data[:len(rows)] = rows
        limit = io.ctx.info["GL_MAX_TEXTURE_SIZE"]
        if height > limit:
            raise ContextError(f"{len(rows)} (object, light) pairs of forward-lit objects exceed this "
                               f"GPU's light-texture limit of {limit * PER_ROW}: fewer or smaller lights")
        if self._lights is None or self._lights.height < height:
            grown = max(height, 2 * (self._lights.height if self._lights else 0), 4)
            if self._lights is not None:
                self._lights.release()
            self._lights = io.ctx.texture((PER_ROW * TEXELS, min(grown, limit)), 4, dtype="f4")
            self._lights.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._lights.write(data.tobytes(), viewport=(0, 0, PER_ROW * TEXELS, height))
        io.stats[f"{self.name}_lights"] = len(rows)
        io.stats[f"{self.name}_unshadowed_lights"] = int(unshadowed)
        return ranges

    def _begin(self, io, prog, items) -> list[tuple[int, int]]:
        """Upload the items' light lists and bind what the forward shader samples."""
        ctx, view, s = io.ctx, io.view, io.settings
        ranges = self._light_rows(io, items)
        shadows = io.value("shadows")
        if shadows is None and self._no_shadow is None:   # s_shadow must name an array texture
            self._no_shadow = ctx.texture_array((1, 1, 1), 1, dtype="f4")
        io.bind(prog, s_lights=self._lights,
                s_shadow=shadows.texture if shadows is not None else self._no_shadow)
        eye = np.asarray(view.camera.position, np.float64)
        io.uniforms(prog, u_view_proj=view.proj @ view.view, u_eye=tuple(map(float, eye)),
                    u_view_rot=view.view[:3, :3], u_viewport=(float(view.width), float(view.height)),
                    **view.view_uniforms(world=True),
                    **ambient_uniforms(io.scene, np.eye(3)),   # shaded in world space
                    u_shadow_res=float(shadows.resolution if shadows else 1), u_esm_k=s.shadow.esm_k,
                    u_bias=s.shadow.bias)
        groups = sun_groups(io.scene.directional_lights())
        if len(groups) > 1:
            raise ContextError(f"forward shading ({self.name}) lights at most {MAX_SUNS} directional "
                               f"lights, {MAX_SHADOWED_SUNS} of them shadowed; this scene has "
                               f"{len(io.scene.directional_lights())}: fewer, or pipeline=prepass "
                               "without transparent materials")
        to_world = np.eye(4)
        to_world[:3, 3] = eye
        sun_uniforms(io, prog, groups[0] if groups else [], np.eye(3), to_world,
                     io.value("sun_shadows"), s)
        return ranges

    @staticmethod
    def _defines(io, **defines) -> dict:
        """The forward shader's defines for this frame."""
        return {**defines, "PER_ROW": PER_ROW, "LIGHT_TEXELS": TEXELS, **sun_defines(),
                **ambient_defines(io.scene),
                "SUN_SHADOWS": io.value("sun_shadows") is not None}

    @staticmethod
    def _draw(io, prog, items, ranges, opacity: float | None = None) -> None:
        linear = np.array([item.model[:3, :3] for item in items], np.float64).reshape(-1, 3, 3)
        normal_matrices = np.linalg.inv(linear).transpose(0, 2, 1)    # all at once, not per part
        mirrored = np.linalg.det(linear) < 0
        for item, (first, count), normal_matrix, flip in zip(items, ranges, normal_matrices, mirrored):
            io.uniforms(prog, u_model=item.model, u_normal_matrix=normal_matrix, u_albedo=item.albedo,
                        u_specular=item.specular, u_power=item.power,
                        u_opacity=item.opacity if opacity is None else opacity,
                        u_mirrored=bool(flip), u_first=first, u_count=count)
            io.bind(prog, s_albedo=item.texture)
            io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)

    def execute(self, io) -> None:
        ctx, view, s = io.ctx, io.view, io.settings
        wboit = s.transparency == "wboit"
        items = [it for it in io.gpu.items if it.kind == "transparent"]
        eye = np.asarray(view.camera.position, np.float64)
        if not wboit:   # back to front by distance to the camera, every frame
            if view.orthographic:    # parallel rays: by view depth
                items.sort(key=lambda it: float(view.view[2, :3] @ it.sphere[:3]))
            else:
                items.sort(key=lambda it: -np.linalg.norm(it.sphere[:3] - eye))
        prog = io.programs.get("forward/forward.vert", "forward/forward.frag",
                               defines=self._defines(io, WBOIT=wboit, OPAQUE=False))
        ranges = self._begin(io, prog, items)
        if wboit:
            for slot, value in (("wboit.accum", (0.0, 0.0, 0.0, 1.0)), ("wboit.weight", (0.0,) * 4)):
                io.framebuffer([slot]).clear(*value)    # the sums only: depth is the opaque one
            io.framebuffer(["wboit.accum", "wboit.weight"], "zbuffer").use()
            ctx.blend_func = moderngl.ONE, moderngl.ONE, moderngl.ZERO, moderngl.ONE_MINUS_SRC_ALPHA
        else:
            io.framebuffer(["hdr"], "zbuffer").use()
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.enable(moderngl.DEPTH_TEST | moderngl.BLEND)
        ctx.depth_func = "<"
        ctx.blend_equation = moderngl.FUNC_ADD
        depth_mask = ctx.fbo.depth_mask
        ctx.fbo.depth_mask = False
        self._draw(io, prog, items, ranges)
        ctx.fbo.depth_mask = depth_mask
        ctx.disable(moderngl.DEPTH_TEST)
        if wboit:
            comp = io.programs.get("fullscreen.vert", "forward/wboit_composite.frag")
            io.bind(comp, s_accum="wboit.accum", s_weight="wboit.weight")
            io.framebuffer(["hdr"]).use()
            ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
            io.fullscreen(comp)
        ctx.disable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE


class ForwardStage(TransparentStage):
    """``pipeline=forward``: the baseline the light pre-pass is measured against. Every
    opaque and skin part is shaded in one pass by the forward shader of blended objects,
    looping over the lights whose volume touches it; it writes what the geometry pass and
    resolve would (``hdr``, linear ``depth``, ``zbuffer``), so every later stage runs as usual."""
    name = "forward"

    def needed(self, scene, settings) -> bool:
        return settings.pipeline == "forward"

    def reads(self, settings):
        return ()

    def optional_reads(self, settings):
        return ("shadows", "sun_shadows")

    def writes(self, settings):
        return {"hdr": HDR, "depth": Target("r32f"), "zbuffer": Target("depth24s8")}

    def execute(self, io) -> None:
        ctx = io.ctx
        fbo = io.framebuffer(["hdr", "depth"], "zbuffer")
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)           # depth 0 = nothing hit
        io.framebuffer(["hdr"]).clear(*io.scene.background, 1.0)
        fbo.use()
        io.clear_stencil(MATERIAL_ID["opaque"])
        items = io.gpu.opaque(MATERIAL_ID).items
        if not items:
            return
        # With more shadowed lights than the pool holds, the light pass renders the later
        # batches' maps; here the last batch's are made resident, as ShadowMaps.layers says.
        shadows = io.value("shadows")
        for batch in shadows.batches if shadows is not None else []:
            if batch.prepare is not None:
                batch.prepare()
        prog = io.programs.get("forward/forward.vert", "forward/forward.frag",
                               defines=self._defines(io, WBOIT=False, OPAQUE=True))
        ranges = self._begin(io, prog, items)
        fbo.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        ctx.depth_func = "<"
        self._draw(io, prog, items, ranges, opacity=1.0)
        ctx.disable(moderngl.DEPTH_TEST)
