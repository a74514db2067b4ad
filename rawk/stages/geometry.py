"""Geometry pass: every opaque and skin part into the light pre-pass G-buffer."""
from __future__ import annotations

import moderngl
import numpy as np

from .base import Stage, Target


class GeometryStage(Stage):
    name = "geometry"
    OUTPUTS = {
        "gbuffer.normal": Target("rgba16f"),     # xyz view normal, w specular power
        "gbuffer.albedo": Target("rgba16f"),
        "gbuffer.specular": Target("rgba16f"),
        "depth": Target("r32f"),                 # linear view depth, 0 = nothing hit
        "zbuffer": Target("depth24"),            # hardware depth test only
    }

    def writes(self, settings):
        return self.OUTPUTS

    def execute(self, io) -> None:
        ctx, view = io.ctx, io.view
        prog = io.programs.get("geometry/gbuffer.vert", "geometry/gbuffer.frag")
        fbo = io.framebuffer(["gbuffer.normal", "gbuffer.albedo", "gbuffer.specular", "depth"], "zbuffer")
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        io.uniforms(prog, u_proj=view.proj, s_albedo=0)
        for item in io.gpu.items:
            if item.kind == "transparent":
                continue
            mv = view.view @ item.model
            normal_matrix = np.linalg.inv(mv[:3, :3]).T
            io.uniforms(prog, u_model_view=mv, u_normal_matrix=normal_matrix, u_albedo=item.albedo,
                        u_specular=item.specular, u_power=item.power,
                        u_mirrored=bool(np.linalg.det(mv[:3, :3]) < 0))
            item.texture.use(0)
            io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)
        ctx.disable(moderngl.DEPTH_TEST)
