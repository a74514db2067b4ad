"""Geometry pass: every opaque and skin part into the light pre-pass G-buffer.

Each pixel's material id goes twice into the frame: into the stencil of the depth buffer
(RawK, Engel FMX 2011: later material passes touch only their own pixels by the stencil
test) and into the albedo target's alpha, for passes that test it in the shader instead.

The colour targets' formats are the setting ``gbuffer``'s (:data:`rawk.stages.slots.LAYOUTS`); what each
channel holds and how it is encoded is ``glsl/include/gbuffer.glsl``'s, which every program
that reads them includes with :func:`gbuffer_defines`.

Parts whose materials carry maps or model-file parameters (a :class:`rawk.gpu_surface.Surface`:
metallic-roughness, normal, specular, emissive and occlusion maps, cut-outs, uv transforms)
are drawn by variants of the same program that sample them, per batch. When some opaque
part emits or occludes ambient light, the pass also writes ``gbuffer.emission`` (RGBA16F:
rgb emitted radiance, a the ambient occlusion factor; (0, 0, 0, 1) elsewhere), which the
resolve pass adds; frames without such parts neither allocate nor draw it.
"""
from __future__ import annotations

import moderngl
import numpy as np

from ..gpu_scene import vertex_contents
from ..gpu_surface import PLAIN, scene_emits
from ..model import glsl_float
from ..scene.material import DIELECTRIC_F0, ROUGH_POWER_MAX
from .base import Stage, Target
from .slots import LAYOUTS, MATERIAL_ID, gbuffer_defines

GL_ALWAYS, GL_KEEP, GL_REPLACE = 0x0207, 0x1E00, 0x1E01

# Per instance, INSTANCE_VEC4S vec4 vertex attributes (divisor 1) of one buffer, in this
# order: model-view columns 0-3, normal-matrix columns 0-2 (w unused but the first's, which
# holds the MeshInstance id's int32 bits: read as an integer attribute, it stays exact),
# albedo + mirrored flag, specular + power. GL 3.3 has no base instance, so each batch's vertex array binds
# them at its first instance's offset (nine texel fetches per vertex from a texture instead
# made the pass ~12 % slower on llvmpipe at 32x32).
INSTANCE_ATTRS = ("i_model_view0", "i_model_view1", "i_model_view2", "i_model_view3",
                  "i_normal0", "i_normal1", "i_normal2", "i_albedo", "i_specular")
INSTANCE_VEC4S = len(INSTANCE_ATTRS)
INSTANCE_BYTES = INSTANCE_VEC4S * 16
INSTANCE_ID_VEC4 = INSTANCE_ATTRS.index("i_normal0")   # its w is the id: offset 16 * this + 12
MIN_INSTANCES = 64
# The instance output's value where nothing was hit.
NO_INSTANCE = -1
EMISSION = {"gbuffer.emission": Target("rgba16f")}   # rgb emitted radiance, a ambient occlusion
# The metallic-roughness mapping's constants (rawk/scene/material.py) as defines of
# glsl/geometry/gbuffer.frag.
MAPPING = {"DIELECTRIC_F0": glsl_float(DIELECTRIC_F0), "ROUGH_POWER_MAX": glsl_float(ROUGH_POWER_MAX)}


class GeometryStage(Stage):
    name = "geometry"
    DEPTHS = {
        "depth": Target("r32f"),                 # linear view depth, 0 = nothing hit
        "zbuffer": Target("depth24s8"),          # hardware depth test; stencil = material id
    }

    def __init__(self) -> None:
        self._buffer: moderngl.Buffer | None = None
        self._staging: np.ndarray | None = None   # the buffer's contents, reused across frames
        self._staged = None                       # the Opaque whose materials it holds
        self._vaos: dict[tuple[int, int], moderngl.VertexArray] = {}   # (program, batch first)
        self._emission = False   # this frame's scene has parts that emit or occlude ambient

    def needed(self, scene, settings) -> bool:
        self._emission = settings.pipeline == "prepass" and scene_emits(scene)
        return settings.pipeline == "prepass"

    def writes(self, settings):
        return {**LAYOUTS[settings.get("gbuffer")], **self.DEPTHS, **(EMISSION if self._emission else {})}

    def optional_writes(self, settings):
        # The MeshInstance id of each pixel: exact integers, nothing blends or filters them.
        return {"gbuffer.instance": Target("r32i")}

    @property
    def nbytes(self) -> int:
        return self._buffer.size if self._buffer is not None else 0

    def _drop_vaos(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()

    def release(self) -> None:
        self._drop_vaos()
        if self._buffer is not None:
            self._buffer.release()
            self._buffer = None
        self._staging = self._staged = None

    def _upload(self, io, opaque) -> None:
        """Every instance's matrices and material into the instance buffer, in one write."""
        n = len(opaque.items)
        if self._staged is not opaque:          # new items: materials, flags and batches, once
            self._staging = np.zeros((n, INSTANCE_VEC4S, 4), np.float32)
            self._staging[:, 7:9] = opaque.materials
            ids = np.array([it.instance.id for it in opaque.items], np.int32)
            self._staging[:, INSTANCE_ID_VEC4, 3] = ids.view(np.float32)
            self._staged = opaque
            self._drop_vaos()
        data, view = self._staging, io.view.view
        # Both as one (n*rows, k) @ (k, k) product: numpy's stacked matmul over n small
        # matrices cost 3x as much. Columns of V M are the rows of M^T V^T.
        data[:, 0:4, :] = (opaque.models.transpose(0, 2, 1).reshape(-1, 4) @ view.T).reshape(n, 4, 4)
        # The normal matrix is inv(V M)^T; its columns are the rows of inv(M) V^T (the view
        # is a rotation: inv(V) = V^T), and inv(M) is computed once with the items.
        data[:, 4:7, :3] = (opaque.inverse3.reshape(-1, 3) @ view[:3, :3].T).reshape(n, 3, 3)
        # Room for at least MIN_INSTANCES, grown by doubling, given back when the parts
        # fall under a quarter of it.
        held = self._buffer.size if self._buffer is not None else 0
        need = max(data.nbytes, MIN_INSTANCES * INSTANCE_BYTES)
        if held < need or held > 4 * need:
            self._drop_vaos()
            if self._buffer is not None:
                self._buffer.release()
            self._buffer = io.ctx.buffer(reserve=need if held > need else max(need, 2 * held))
        self._buffer.write(data)

    def _vao(self, io, prog, batch) -> moderngl.VertexArray:
        """The batch's mesh with its instances' attributes bound from ``batch.first`` on."""
        key = (prog.glo, batch.first)
        vao = self._vaos.get(key)
        if vao is None:
            vao = io.ctx.vertex_array(prog, vertex_contents(prog, batch.mesh), batch.mesh.ibo)
            for k, name in enumerate(INSTANCE_ATTRS):
                if name in prog:
                    vao.bind(prog[name].location, "f", self._buffer, "4f", divisor=1,
                             offset=batch.first * INSTANCE_BYTES + 16 * k, stride=INSTANCE_BYTES)
            if "i_instance" in prog:
                vao.bind(prog["i_instance"].location, "i", self._buffer, "1i", divisor=1,
                         offset=batch.first * INSTANCE_BYTES + 16 * INSTANCE_ID_VEC4 + 12,
                         stride=INSTANCE_BYTES)
            self._vaos[key] = vao
        return vao

    def execute(self, io) -> None:
        ctx, view, gl = io.ctx, io.view, io.gl
        # Cleared: depth (0 = nothing hit), the material id in albedo.a and the z/stencil.
        # Every read of normal and specular is at a pixel drawn this frame (depth > 0 or a
        # skin id), so they are not: the clear cost as much as the draw (write_rate.py).
        # A caller reading the normals (the normal output) gets zeros where nothing was hit
        # (the compact layout's are decoded by a pass that writes them: Pipeline.readback_gbuffer).
        compact = io.settings.get("gbuffer") == "compact"
        clear_normal = "gbuffer.normal" in io.requested and not compact
        cleared = ["gbuffer.albedo", "depth"] + ["gbuffer.normal"] * clear_normal
        clear = io.framebuffer(cleared, "zbuffer")
        clear.use()
        clear.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        io.clear_stencil(MATERIAL_ID["opaque"])
        ids = io.writing("gbuffer.instance")
        if ids:
            io.framebuffer(["gbuffer.instance"]).use()
            gl.clear_color_int(NO_INSTANCE)
        emission = io.writing("gbuffer.emission")
        if emission:   # no emission, full ambient where nothing emissive is drawn
            io.framebuffer(["gbuffer.emission"]).clear(0.0, 0.0, 0.0, 1.0)
        colors = ["gbuffer.normal", "gbuffer.albedo", "gbuffer.specular", "depth"]
        fbo = io.framebuffer(colors + ["gbuffer.instance"] * ids + ["gbuffer.emission"] * emission,
                             "zbuffer")
        fbo.use()
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        try:
            self._draw(io, ids, emission)
        finally:
            gl.stencil(False)
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            ctx.cull_face = "back"

    def _draw(self, io, ids: bool, emission: bool) -> None:
        ctx, view, gl = io.ctx, io.view, io.gl
        opaque = io.gpu.opaque(MATERIAL_ID)
        if opaque.items:
            self._upload(io, opaque)
        # A closed mesh's back faces are culled unless the eye may be inside one of the
        # batch's instances: within its bounding sphere grown by the near plane's reach.
        eye = np.asarray(view.camera.position, np.float64)
        reach = view.near_reach
        outside = np.linalg.norm(opaque.spheres[:, :3] - eye, axis=1) > opaque.spheres[:, 3] + reach
        stencil = None
        programs: dict[tuple, moderngl.Program] = {}
        materials: dict[int, float | None] = {}   # program -> the u_material it holds
        for batch in opaque.batches:
            # Plain materials skip the texture and vertex-colour varyings (fewer per-vertex
            # outputs and no texture fetch: the common case of untextured meshes).
            textured = batch.texture is not io.gpu.white
            surface = batch.surface
            variant = (textured, batch.mesh.colored, surface.order if surface else 0)
            prog = programs.get(variant)
            if prog is None:                    # this frame's uniforms, once per program
                extra = {**PLAIN, "UV": textured, **(surface.defines if surface else {}),
                         "EMISSION": emission}
                prog = programs[variant] = io.programs.get(
                    "geometry/gbuffer.vert", "geometry/gbuffer.frag",
                    defines={"TEXTURED": variant[0], "VERTEX_COLOR": variant[1], "IDS": ids,
                             **gbuffer_defines(io.settings), **extra, **MAPPING})
                io.uniforms(prog, u_proj=view.proj, s_texture=0, u_viewport=(view.width, view.height),
                            **view.view_uniforms())
                materials[prog.glo] = None
            # A cut-out's holes show its back faces: never culled.
            holed = surface is not None and surface.alpha_cutoff is not None
            if batch.mesh.closed and not holed and outside[batch.first:batch.first + batch.count].all():
                ctx.enable(moderngl.CULL_FACE)
                # A mirrored instance's outside faces reach the screen clockwise: GL's
                # "back" faces. Culling its "front" keeps gl_FrontFacing's meaning intact.
                ctx.cull_face = "front" if batch.mirrored else "back"
            else:
                ctx.disable(moderngl.CULL_FACE)
            material = MATERIAL_ID[batch.kind]
            if material != stencil:
                stencil = material
                # Where the depth test passes, the stencil takes the material id.
                gl.stencil(True, func=GL_ALWAYS, ref=material, op=(GL_KEEP, GL_KEEP, GL_REPLACE))
            if materials[prog.glo] != material:
                materials[prog.glo] = material
                io.uniforms(prog, u_material=float(material))
            if surface is None:
                batch.texture.use(0)
            else:                               # s_texture first: unit 0, as set above
                io.bind(prog, s_texture=batch.texture, **surface.maps)
                io.uniforms(prog, **surface.uniforms)
            if emission and not (surface and surface.defines["EMISSION"]):
                io.uniforms(prog, u_emissive=(0.0, 0.0, 0.0))   # programs are shared
            self._vao(io, prog, batch).render(moderngl.TRIANGLES, instances=batch.count)
