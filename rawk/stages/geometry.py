"""Geometry pass: every opaque and skin part into the light pre-pass G-buffer.

Each pixel's material id goes twice into the frame: into the stencil of the depth buffer
(RawK, Engel FMX 2011: later material passes touch only their own pixels by the stencil
test) and into the albedo target's alpha, for passes that test it in the shader instead.
"""
from __future__ import annotations

import moderngl
import numpy as np

from ..errors import ContextError
from .base import Stage, Target

# Material ids in the stencil and in gbuffer.albedo.a (exact in fp16). 0 is also what the
# stencil is cleared to, so pixels that hit nothing read as opaque.
MATERIAL_ID = {"opaque": 0, "skin": 1}

GL_ALWAYS, GL_KEEP, GL_REPLACE = 0x0207, 0x1E00, 0x1E01


# Per instance, INSTANCE_TEXELS RGBA32F texels of the instance texture (gbuffer.vert reads
# them by gl_InstanceID): model-view columns 0-3, normal-matrix columns 0-2 (w unused),
# albedo + mirrored flag, specular + power. A texture, not vertex attributes, because GL 3.3
# has no base instance: one upload serves every batch, each draw passes its first row.
INSTANCE_TEXELS = 9
INSTANCES_PER_ROW = 113      # 1017 texels: under GL 3.3's minimum texture size of 1024


class GeometryStage(Stage):
    name = "geometry"
    OUTPUTS = {
        "gbuffer.normal": Target("rgba16f"),     # xyz view normal, w specular power
        "gbuffer.albedo": Target("rgba16f"),     # rgb linear albedo, a material id
        "gbuffer.specular": Target("rgba16f"),
        "depth": Target("r32f"),                 # linear view depth, 0 = nothing hit
        "zbuffer": Target("depth24s8"),          # hardware depth test; stencil = material id
    }

    def __init__(self) -> None:
        self._instances: moderngl.Texture | None = None
        self._staging: np.ndarray | None = None   # the texture's contents, reused across frames
        self._staged = None                       # the Opaque whose materials it holds

    def needed(self, scene, settings) -> bool:
        return settings.pipeline == "prepass"

    def writes(self, settings):
        return self.OUTPUTS

    @property
    def nbytes(self) -> int:
        t = self._instances
        return t.width * t.height * 16 if t is not None else 0

    def release(self) -> None:
        if self._instances is not None:
            self._instances.release()
            self._instances = None
        self._staging = self._staged = None

    def _upload(self, io, opaque) -> None:
        """Every instance's matrices and material into the instance texture, in one write."""
        n = len(opaque.items)
        rows = -(-n // INSTANCES_PER_ROW)
        if self._staged is not opaque:          # new items: materials and flags, once
            self._staging = np.zeros((rows * INSTANCES_PER_ROW, INSTANCE_TEXELS, 4), np.float32)
            self._staging[:n, 7:9] = opaque.materials
            self._staged = opaque
        data = self._staging
        mv = io.view.view @ opaque.models
        data[:n, 0:4, :] = mv.transpose(0, 2, 1)                 # columns
        data[:n, 4:7, :3] = np.linalg.inv(mv[:, :3, :3])         # inverse's rows = columns of the normal matrix
        width = INSTANCES_PER_ROW * INSTANCE_TEXELS
        limit = io.ctx.info["GL_MAX_TEXTURE_SIZE"]
        if rows > limit:
            raise ContextError(f"{n} opaque mesh parts exceed this GPU's instance-texture limit of "
                               f"{limit * INSTANCES_PER_ROW}")
        if self._instances is None or self._instances.height < rows:
            grown = min(max(rows, 2 * (self._instances.height if self._instances else 0), 4), limit)
            if self._instances is not None:
                self._instances.release()
            self._instances = io.ctx.texture((width, grown), 4, dtype="f4")
            self._instances.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._instances.write(data, viewport=(0, 0, width, rows))

    def execute(self, io) -> None:
        ctx, view, gl = io.ctx, io.view, io.gl
        prog = io.programs.get("geometry/gbuffer.vert", "geometry/gbuffer.frag",
                               defines={"INSTANCES_PER_ROW": INSTANCES_PER_ROW,
                                        "INSTANCE_TEXELS": INSTANCE_TEXELS})
        fbo = io.framebuffer(["gbuffer.normal", "gbuffer.albedo", "gbuffer.specular", "depth"], "zbuffer")
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        io.clear_stencil(MATERIAL_ID["opaque"])
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        opaque = io.gpu.opaque(MATERIAL_ID)
        if opaque.items:
            self._upload(io, opaque)
            self._instances.use(1)
        io.uniforms(prog, u_proj=view.proj, s_albedo=0, s_instances=1)
        # A closed mesh's back faces are culled unless the eye may be inside one of the
        # batch's instances: within its bounding sphere grown by the near plane's reach.
        eye = np.asarray(view.camera.position, np.float64)
        reach = view.camera.near * float(np.sqrt(1.0 + view.ray[0] ** 2 + view.ray[1] ** 2))
        outside = np.linalg.norm(opaque.spheres[:, :3] - eye, axis=1) > opaque.spheres[:, 3] + reach
        material = None
        for batch in opaque.batches:
            if batch.mesh.closed and outside[batch.first:batch.first + batch.count].all():
                ctx.enable(moderngl.CULL_FACE)
                # A mirrored instance's outside faces reach the screen clockwise: GL's
                # "back" faces. Culling its "front" keeps gl_FrontFacing's meaning intact.
                ctx.cull_face = "front" if batch.mirrored else "back"
            else:
                ctx.disable(moderngl.CULL_FACE)
            if MATERIAL_ID[batch.kind] != material:
                material = MATERIAL_ID[batch.kind]
                # Where the depth test passes, the stencil takes the material id.
                gl.stencil(True, func=GL_ALWAYS, ref=material, op=(GL_KEEP, GL_KEEP, GL_REPLACE))
                io.uniforms(prog, u_material=float(material))
            io.uniforms(prog, u_first=batch.first)
            batch.texture.use(0)
            io.gpu.vao(prog, batch.mesh).render(moderngl.TRIANGLES, instances=batch.count)
        gl.stencil(False)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.cull_face = "back"
