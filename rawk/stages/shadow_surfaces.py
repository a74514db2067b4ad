"""Shadow-map drawing of the parts whose material has a :class:`rawk.gpu_surface.Surface`:
cut-outs (glTF alphaMode MASK), whose holes must let the light through, and double-sided
parts, whose back faces cast shadows too. Whatever the shadow path, these are drawn face by
face (``glsl/shadows/world.vert`` with PER_FACE, the six-pass way), so the cube-face
geometry shaders need no texture coordinates: the distance pass samples the base colour's
alpha at the mesh's texcoords and discards below the cut-off (MASK). A helper of the
shadow stage, not a stage.
"""
from __future__ import annotations

import moderngl
import numpy as np


def draw_surfaces(io, pool, items, base: int, centre, near: float, extent: float) -> None:
    """Draw ``items`` into the six layers from ``base`` on of ``pool`` (MIN blending on, as
    the shadow stage leaves it), for the light at ``centre``."""
    ctx = io.ctx
    programs = {}
    for mask in (False, True):
        prog = io.programs.get("shadows/world.vert", "shadows/distance.frag",
                               defines={"PER_FACE": 1, "MASK": int(mask)})
        io.uniforms(prog, u_center=tuple(map(float, centre)), u_near=near, u_extent=extent)
        programs[mask] = prog
    for f in range(6):
        pool.use_layer(base + f)
        for item in items:
            surface = item.surface
            mask = surface.alpha_cutoff is not None
            prog = programs[mask]
            if surface.double_sided:
                ctx.disable(moderngl.CULL_FACE)
            else:   # each face frame keeps a light-facing triangle counter-clockwise
                ctx.enable(moderngl.CULL_FACE)
                ctx.cull_face = "back"
                ctx.front_face = "cw" if np.linalg.det(item.model[:3, :3]) < 0 else "ccw"
            io.uniforms(prog, u_face=f, u_model=item.model)
            if mask:
                io.bind(prog, s_texture=item.texture)
                io.uniforms(prog, u_alpha=surface.alpha, u_alpha_cutoff=surface.alpha_cutoff,
                            u_uv_base=surface.uv_base)
            io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)
    ctx.disable(moderngl.CULL_FACE)
