"""Geometry pass: every opaque and skin part into the light pre-pass G-buffer.

Each pixel's material id goes twice into the frame: into the stencil of the depth buffer
(RawK, Engel FMX 2011: later material passes touch only their own pixels by the stencil
test) and into the albedo target's alpha, for passes that test it in the shader instead.
"""
from __future__ import annotations

import moderngl
import numpy as np

from .base import Stage, Target

# Material ids in the stencil and in gbuffer.albedo.a (exact in fp16). 0 is also what the
# stencil is cleared to, so pixels that hit nothing read as opaque.
MATERIAL_ID = {"opaque": 0, "skin": 1}

GL_ALWAYS, GL_KEEP, GL_REPLACE = 0x0207, 0x1E00, 0x1E01


class GeometryStage(Stage):
    name = "geometry"
    OUTPUTS = {
        "gbuffer.normal": Target("rgba16f"),     # xyz view normal, w specular power
        "gbuffer.albedo": Target("rgba16f"),     # rgb linear albedo, a material id
        "gbuffer.specular": Target("rgba16f"),
        "depth": Target("r32f"),                 # linear view depth, 0 = nothing hit
        "zbuffer": Target("depth24s8"),          # hardware depth test; stencil = material id
    }

    def writes(self, settings):
        return self.OUTPUTS

    def execute(self, io) -> None:
        ctx, view, gl = io.ctx, io.view, io.gl
        prog = io.programs.get("geometry/gbuffer.vert", "geometry/gbuffer.frag")
        fbo = io.framebuffer(["gbuffer.normal", "gbuffer.albedo", "gbuffer.specular", "depth"], "zbuffer")
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        io.clear_stencil(MATERIAL_ID["opaque"])
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        io.uniforms(prog, u_proj=view.proj, s_albedo=0)
        material = None
        items = [it for it in io.gpu.items if it.kind != "transparent"]
        if items:   # every item's matrices at once: per-item numpy calls dominate the CPU time
            mv = view.view @ np.array([it.model for it in items])
            normal = np.linalg.inv(mv[:, :3, :3]).transpose(0, 2, 1)
            mirrored = np.linalg.det(mv[:, :3, :3]) < 0
        for i, item in enumerate(items):
            if MATERIAL_ID[item.kind] != material:
                material = MATERIAL_ID[item.kind]
                # Where the depth test passes, the stencil takes the material id.
                gl.stencil(True, func=GL_ALWAYS, ref=material, op=(GL_KEEP, GL_KEEP, GL_REPLACE))
            io.uniforms(prog, u_model_view=mv[i], u_normal_matrix=normal[i], u_albedo=item.albedo,
                        u_specular=item.specular, u_power=item.power, u_material=float(material),
                        u_mirrored=bool(mirrored[i]))
            item.texture.use(0)
            io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)
        gl.stencil(False)
        ctx.disable(moderngl.DEPTH_TEST)
