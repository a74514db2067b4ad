"""Light pass: all lights in one draw, each a point the geometry shader turns into its
ellipsoid's screen box, summed additively into the light buffer (Engel's light pre-pass);
or one tiled pass (``tiled``, lists binned on the CPU; ``compute``, lists built on the GPU
by a GL 4.3 compute shader, see compute.py)."""
from __future__ import annotations

import moderngl
import numpy as np

from ..errors import SettingsError
from .base import Stage, Target
from .compute import ComputeLights, calibrated_light_path, light_path
from .slots import gbuffer_defines, normal_samplers, sun_defines, sun_groups, sun_uniforms
from .tiled import CONE_VEC4S, VEC4S, TiledLights, block_lights, cone_block_lights, has_cones


class LightingStage(Stage):
    """Unshadowed lights in one draw (or one tiled pass); shadowed lights in one draw per
    shadow batch. With ``compute`` every light in one dispatch (one more per later shadow
    batch)."""
    name = "lighting"

    def __init__(self) -> None:
        self._tiled = TiledLights()
        self._compute = ComputeLights()
        self._auto: str | None = None           # light_bounds=auto: the path measured fastest

    @property
    def nbytes(self) -> int:
        return self._tiled.nbytes + self._compute.nbytes

    def release(self) -> None:
        self._tiled.release()
        self._compute.release()

    def reads(self, settings):
        # "zbuffer" is the depth attachment (tested, not written; see light.geom). The
        # compute pass reads only the G-buffer's, but falls back to the boxes without GL 4.3.
        return (*normal_samplers(settings).values(), "depth", "zbuffer")

    def optional_reads(self, settings):
        return ("shadows", "sun_shadows")

    def writes(self, settings):
        out = {"light": Target(settings.light_buffer)}
        if settings.specular == "rgb":
            out["light.specular"] = Target(settings.light_buffer)
        return out

    def needed(self, scene, settings) -> bool:
        return settings.pipeline == "prepass" and any(l.intensity > 0 and any(l.color) for l in scene.lights)

    def execute(self, io) -> None:
        if io.settings.light_bounds == "auto":
            if self._auto is None:
                self._auto = calibrated_light_path(io, self)   # None: this frame cannot tell
            path = self._auto or "gs"
        else:
            path = light_path(io.ctx, io.settings)
        if path == "compute" and self.count_pixels:
            path = "gs"                         # light_fragments() counts the boxes' fragments
        io.stats["light_path"] = path
        self.run_path(io, path, io.value("shadows"))
        if not self.count_pixels:               # light_fragments() counts the boxes only
            self._sun_pass(io)

    def _sun_pass(self, io) -> None:
        """Every directional light added onto the light buffer in one full-screen pass (one
        per sun_groups() group), the shadowed ones with their cascades."""
        suns = io.scene.directional_lights()
        if not suns:
            return
        s, view, ctx = io.settings, io.view, io.ctx
        maps = io.value("sun_shadows")
        fbo = io.framebuffer(["light", "light.specular"] if s.specular == "rgb" else ["light"])
        fbo.use()
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        for group in sun_groups(suns):
            shadowed = maps is not None and any(id(l) in maps.layers for l in group)
            prog = io.programs.get("fullscreen.vert", "lighting/sun.frag", defines={
                "SPECULAR_RGB": s.specular == "rgb", "SHADOWS": shadowed, **sun_defines(),
                **gbuffer_defines(s)})
            io.bind(prog, s_depth="depth", **normal_samplers(s))
            io.uniforms(prog, u_viewport=(view.width, view.height), **view.view_uniforms())
            sun_uniforms(io, prog, group, view.view[:3, :3], np.linalg.inv(view.view),
                         maps if shadowed else None, s)
            io.fullscreen(prog)
        ctx.disable(moderngl.BLEND)
        io.stats["sun_lights"] = len(suns)

    def run_path(self, io, path: str, shadows) -> None:
        """This frame's light buffer by ``path`` (gs, fullscreen, tiled or compute), with
        the ``shadows`` slot's ShadowMaps (None: the unshadowed lights only)."""
        s, ctx = io.settings, io.ctx
        if path == "compute":
            self._tiled.release()
            self._compute.run(io, shadows)
            return
        self._compute.release()
        rgb = s.specular == "rgb"
        fbo = io.framebuffer(["light", "light.specular"] if rgb else ["light"], "zbuffer")
        fbo.use()
        depth_mask = fbo.depth_mask
        fbo.depth_mask = False
        try:   # also when tiled's masks do not fit (light_bounds=auto goes on without it)
            if io.gpu.light_count and path == "tiled":
                self._tiled_pass(io)                # writes every pixel: no clear
            else:
                self._tiled.release()
                fbo.clear(0.0, 0.0, 0.0, 0.0)
                if io.gpu.light_count:
                    prog = self._program(io, shadows=False)
                    self._begin(io, prog, fbo)
                    io.gpu.light_vao(prog).render(moderngl.POINTS, vertices=io.gpu.light_count)
            if shadows is not None and shadows.batches:
                prog = self._program(io, shadows=True)
                for batch in shadows.batches:
                    if batch.prepare is not None:   # renders this batch's maps: state is theirs
                        batch.prepare()
                    self._begin(io, prog, fbo)
                    shadows.uniforms(io, prog, s)
                    batch.vao(prog).render(moderngl.POINTS, vertices=batch.count)
        finally:
            fbo.depth_mask = depth_mask
            ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST)

    def _tiled_pass(self, io) -> None:
        s, view, ctx = io.settings, io.view, io.ctx
        per_block = block_lights(ctx)
        vec4s = VEC4S
        if has_cones(io.gpu.light_data):           # a spot among them: a fifth vec4 a light
            per_block, vec4s = cone_block_lights(per_block), CONE_VEC4S
        tiles, words, pairs = self._tiled.upload(io, io.gpu.light_data, s.light_tile, per_block, vec4s)
        prog = io.programs.get("fullscreen.vert", "lighting/tiled.frag",
                               defines={"SPECULAR_RGB": s.specular == "rgb", "BLOCK_LIGHTS": per_block,
                                        "LIGHT_VEC4S": vec4s,
                                        "COUNT_PIXELS": self.count_pixels, **gbuffer_defines(s)})
        ctx.disable(moderngl.BLEND | moderngl.DEPTH_TEST)
        io.bind(prog, s_depth="depth", **normal_samplers(s))
        io.bind(prog, s_masks=self._tiled.masks)
        io.uniforms(prog, u_tiles=tiles, u_tile=s.light_tile, u_range_word=words,
                    u_viewport=(view.width, view.height), **view.view_uniforms())
        if "Lights" in prog:
            prog["Lights"].binding = 0
        block_words = per_block // 32
        for first in range(0, words, block_words):   # one pass per block of lights
            self._tiled.lights.bind_to_uniform_block(0, offset=first * 32 * vec4s * 16,
                                                     size=per_block * vec4s * 16)
            io.uniforms(prog, u_first_word=first, u_words=min(block_words, words - first))
            io.fullscreen(prog)
            if first == 0:                      # later blocks add onto the first
                ctx.enable(moderngl.BLEND)
                ctx.blend_equation = moderngl.FUNC_ADD
                ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.disable(moderngl.BLEND)
        io.stats["light_tile_pairs"] = pairs

    # Set by light_fragments(): each box's fragments add 1 to light.r instead of shading.
    count_pixels = False

    def _program(self, io, shadows: bool) -> moderngl.Program:
        s = io.settings
        return io.programs.get("lighting/light.vert", "lighting/light.frag", "lighting/light.geom",
                               defines={"SPECULAR_RGB": s.specular == "rgb", "SHADOWS": shadows,
                                        "BOUNDS_FULLSCREEN": s.light_bounds == "fullscreen",
                                        "COUNT_PIXELS": self.count_pixels, **gbuffer_defines(s)})

    def _begin(self, io, prog, fbo) -> None:
        view, ctx = io.view, io.ctx
        fbo.use()
        io.uniforms(prog, u_view=view.view, u_proj=view.proj, u_near=view.camera.near,
                    u_pixel=(2.0 / view.width, 2.0 / view.height),
                    u_viewport=(view.width, view.height), **view.view_uniforms())
        io.bind(prog, s_depth="depth", **normal_samplers(io.settings))
        if io.settings.light_bounds != "fullscreen":   # tiled: the shadowed lights' boxes
            ctx.enable(moderngl.DEPTH_TEST)
            ctx.depth_func = ">="
        else:
            ctx.disable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.blend_func = moderngl.ONE, moderngl.ONE


def light_fragments(renderer, scene) -> np.ndarray:
    """Per pixel (row 0 at the top), how many light boxes sent it to the light shader in one
    frame of ``scene``: after the depth test, before any discard — the light pass's shading
    work. A measurement: the frame is drawn with the counting variant of the light shader,
    into the light buffer, which must be ``rgba32f`` for the counts to be exact."""
    if renderer.settings.light_buffer != "rgba32f":
        raise SettingsError("light_fragments: counts need light_buffer=rgba32f")
    stage = renderer.stage("lighting")
    stage.count_pixels = True
    try:
        renderer.draw(scene, keep=("light",))
    finally:
        stage.count_pixels = False
    tex = renderer.texture("light")
    light = np.frombuffer(tex.read(), np.float32).reshape(tex.height, tex.width, 4)
    return light[:, :, 0].copy()        # rows top-down (base.FLIP_Y)
