"""GPU copies of a scene's meshes, textures and lights, kept while they are unchanged.

Vertex buffers are keyed by ``Geometry.uid``, textures by the array's identity and its
sampler (an image read two ways is two textures: wrap and filter are set on the texture, so
every pass that binds it reads it alike), and the light buffer is rebuilt only when a light
(or the light list) changed. Whatever the scene no longer references is released at the
next sync, so removing an object frees its memory.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from . import gpu_surface
from .context import RawGL
from .gpu_surface import Surface
from .scene import Scene, last_stamp
from .scene.material import Sampler

# Interleaved vertex layout: position, normal, texcoord, colour.
VERTEX_FORMAT = "3f 3f 2f 3f"
VERTEX_ATTRS = ("in_position", "in_normal", "in_texcoord_0", "in_color")
# Per light: centre, the three semi-axes (columns of R diag(r)), colour * intensity and the
# cone (cos inner, cos outer) of a spot, whose axis is its frame's z (NO_CONE otherwise).
LIGHT_FORMAT = "3f 3f 3f 3f 3f 2f"
LIGHT_ATTRS = ("in_center", "in_axis_x", "in_axis_y", "in_axis_z", "in_color", "in_cone")
LIGHT_FLOATS = 17
NO_CONE = (-2.0, -2.0)   # glsl/include/lighting.glsl's: no cone factor


@dataclass
class GpuMesh:
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    count: int
    nbytes: int
    closed: bool             # Geometry.closed: back faces may be culled from outside
    colored: bool            # has vertex colours (else the buffer holds ones)
    tangents: moderngl.Buffer | None = None   # "4f" in_tangent, made for normal-mapped parts


@dataclass
class DrawItem:
    """One part of a mesh instance, ready to draw."""
    mesh: GpuMesh
    model: np.ndarray        # 4x4 float64, object -> world
    albedo: tuple
    specular: tuple
    power: float
    texture: moderngl.Texture
    kind: str
    opacity: float
    instance: object          # the MeshInstance (its version tells the shadow cache it moved)
    sphere: np.ndarray        # world bounding sphere (cx, cy, cz, r)
    surface: Surface | None = None   # maps and model-file parameters (None: a plain material)

    @property
    def shadow_key(self) -> tuple:
        """What of the material changes the shadow maps it is drawn into."""
        return () if self.surface is None else self.surface.shadow_key + (self.texture.glo,)


def vertex_content(program: moderngl.Program, mesh: "GpuMesh") -> tuple:
    """The mesh's vertex buffer as a vertex-array content entry for ``program``."""
    names = [a for a in VERTEX_ATTRS if a in program]
    # Attributes a program does not use are skipped in the layout ("3x4" = 12 bytes).
    fmt = " ".join(f if a in names else f"{f[0]}x4" for f, a in zip(VERTEX_FORMAT.split(), VERTEX_ATTRS))
    return (mesh.vbo, fmt, *names)


def vertex_contents(program: moderngl.Program, mesh: "GpuMesh") -> list[tuple]:
    """Every vertex buffer of the mesh that ``program`` reads: the interleaved one, and the
    tangents when it reads ``in_tangent``."""
    contents = [vertex_content(program, mesh)]
    if "in_tangent" in program and mesh.tangents is not None:
        contents.append((mesh.tangents, "4f", "in_tangent"))
    return contents


@dataclass
class Batch:
    """Consecutive instances of one mesh with one texture, material kind, surface and
    handedness: one draw."""
    mesh: GpuMesh
    texture: moderngl.Texture
    kind: str
    mirrored: bool           # the model matrices flip handedness (and the winding)
    first: int
    count: int
    surface: Surface | None = None


@dataclass
class Opaque:
    """The opaque and skin items in draw order (grouped into batches), with the arrays the
    per-frame work needs precomputed: it changes only when the items do."""
    items: list[DrawItem]
    batches: list[Batch]
    models: np.ndarray       # (N, 4, 4) float64
    materials: np.ndarray    # (N, 2, 4) float32: albedo rgb + mirrored (0/1), specular rgb + power
    spheres: np.ndarray      # (N, 4) world bounding spheres
    inverse3: np.ndarray     # (N, 3, 3) inverses of the models' 3x3 (normal matrices, with the view's rotation)

    @classmethod
    def build(cls, items: list[DrawItem], kind_order: dict[str, int]) -> "Opaque":
        items = [it for it in items if it.kind != "transparent"]
        n = len(items)
        models = np.array([it.model for it in items]).reshape(n, 4, 4)
        flip = np.linalg.det(models[:, :3, :3]) < 0
        # A stable sort keeps the scene's order inside a batch; kinds first so the stencil
        # reference changes once per kind. Meshes and textures rank by where the scene first
        # uses them, not by id() or GL name: the draw order, and with it which of two parts
        # at one depth wins, is then the same in every process.
        mesh_rank: dict[int, int] = {}
        texture_rank: dict[int, int] = {}
        for it in items:
            mesh_rank.setdefault(id(it.mesh), len(mesh_rank))
            texture_rank.setdefault(id(it.texture), len(texture_rank))
        order = sorted(range(n), key=lambda i: (kind_order[items[i].kind], mesh_rank[id(items[i].mesh)],
                                                texture_rank[id(items[i].texture)], flip[i],
                                                items[i].surface.order if items[i].surface else 0))
        items, models, flip = [items[i] for i in order], models[order], flip[order]
        batches: list[Batch] = []
        for i, it in enumerate(items):
            last = batches[-1] if batches else None
            if (last and last.mesh is it.mesh and last.texture is it.texture and last.kind == it.kind
                    and last.mirrored == flip[i] and last.surface is it.surface):
                last.count += 1
            else:
                batches.append(Batch(it.mesh, it.texture, it.kind, bool(flip[i]), i, 1, it.surface))
        materials = np.zeros((n, 2, 4), np.float32)
        for i, it in enumerate(items):
            materials[i, 0] = (*it.albedo, flip[i])
            materials[i, 1] = (*it.specular, it.power)
        return cls(items, batches, models, materials, np.array([it.sphere for it in items]).reshape(n, 4),
                   np.linalg.inv(models[:, :3, :3]))


def bounding_sphere(geometry, model: np.ndarray) -> np.ndarray:
    lo, hi = geometry.bounds
    centre = model[:3, :3] @ ((lo + hi) / 2) + model[:3, 3]
    scale = np.linalg.norm(model[:3, :3], axis=0).max()
    return np.append(centre, np.linalg.norm(hi - lo) / 2 * scale)


def _release_mesh(gm: GpuMesh) -> None:
    for buffer in (gm.vbo, gm.ibo, gm.tangents):
        if buffer is not None:
            buffer.release()


def light_cone(light) -> tuple[float, float]:
    """A spot light's (cos inner_angle, cos outer_angle); NO_CONE for other lights."""
    return getattr(light, "cone", NO_CONE)


def pack_lights(lights) -> np.ndarray:
    """(N, 17) float32 rows of LIGHT_FORMAT of local lights; lights that cannot contribute
    (and directional ones, lit by their own pass) are left out."""
    rows = []
    for light in lights:
        color = np.asarray(light.color, np.float64) * float(light.intensity)
        if not color.any() or light.directional:
            continue
        axes = np.asarray(light.rotation_matrix(), np.float64) * np.asarray(light.radii, np.float64)
        rows.append(np.concatenate([light.position, axes[:, 0], axes[:, 1], axes[:, 2], color,
                                    light_cone(light)]))
    if not rows:
        return np.zeros((0, LIGHT_FLOATS), np.float32)
    return np.asarray(rows, np.float32)


# Sampler filters as moderngl's (min, mag); minified, mip levels are always blended.
_MIN = {"linear": moderngl.LINEAR_MIPMAP_LINEAR, "nearest": moderngl.NEAREST_MIPMAP_LINEAR}
_MAG = {"linear": moderngl.LINEAR, "nearest": moderngl.NEAREST}
_DEFAULT = Sampler()


class GpuScene:
    def __init__(self, ctx: moderngl.Context, gl: RawGL) -> None:
        self.ctx, self._gl = ctx, gl
        self.meshes: dict[int, GpuMesh] = {}
        # (id(image), sRGB, Sampler) -> (image, texture): colour is decoded from sRGB, maps are not
        self.textures: dict[tuple[int, bool, Sampler], tuple[object, moderngl.Texture]] = {}
        self._surfaces: dict[tuple, Surface] = {}
        self._vaos: dict[tuple[int, int], moderngl.VertexArray] = {}
        self.white = ctx.texture((1, 1), 4, b"\xff\xff\xff\xff")
        self.light_vbo: moderngl.Buffer | None = None
        self.light_count = 0
        self.light_data = np.zeros((0, LIGHT_FLOATS), np.float32)
        self._light_key: tuple | None = None
        self._light_vaos: dict[int, moderngl.VertexArray] = {}
        self.items: list[DrawItem] = []
        self._instances: dict[int, tuple] = {}   # id -> (instance, versions, items, uids, textures)
        self._sync_key: tuple | None = None
        self._opaque: Opaque | None = None

    def opaque(self, kind_order: dict[str, int]) -> Opaque:
        """This frame's opaque and skin items as batches (rebuilt when the items change)."""
        if self._opaque is None:
            self._opaque = Opaque.build(self.items, kind_order)
        return self._opaque

    # -- meshes ---------------------------------------------------------------------------
    def _mesh(self, geometry) -> GpuMesh:
        gm = self.meshes.get(geometry.uid)
        if gm is None:
            n = len(geometry.positions)
            uv = geometry.texcoords if geometry.texcoords is not None else np.zeros((n, 2), np.float32)
            col = geometry.colors if geometry.colors is not None else np.ones((n, 3), np.float32)
            data = np.hstack([geometry.positions, geometry.normals, uv, col]).astype(np.float32)
            idx = np.ascontiguousarray(geometry.indices, dtype=np.uint32)
            vbo, ibo = self.ctx.buffer(data.tobytes()), self.ctx.buffer(idx.tobytes())
            gm = GpuMesh(vbo, ibo, idx.size, vbo.size + ibo.size, geometry.closed, geometry.colors is not None)
            self.meshes[geometry.uid] = gm
        return gm

    def _tangents(self, gm: GpuMesh, geometry) -> None:
        if gm.tangents is None:
            data = np.ascontiguousarray(geometry.tangent_frames(), np.float32)
            gm.tangents = self.ctx.buffer(data.tobytes())
            gm.nbytes += gm.tangents.size

    def _texture(self, image, srgb: bool = True, sampler: Sampler = _DEFAULT) -> moderngl.Texture:
        if image is None:
            return self.white
        entry = self.textures.get((id(image), srgb, sampler))
        if entry is None or entry[0] is not image:
            img = np.ascontiguousarray(np.asarray(image, np.uint8))
            if img.ndim == 2:
                img = np.repeat(img[:, :, None], 3, axis=2)
            if img.shape[2] == 3:
                img = np.concatenate([img, np.full(img.shape[:2] + (1,), 255, np.uint8)], axis=2)
            # GL rows start at the bottom; glTF/OBJ images start at the top with v = 0 at the
            # bottom (trimesh flips v for glTF), so upload as-is flipped.
            # GL_SRGB8_ALPHA8: decoded on fetch; GL_RGBA8 for maps of linear data
            tex = self.ctx.texture((img.shape[1], img.shape[0]), 4, img[::-1].tobytes(),
                                   internal_format=0x8C43 if srgb else 0x8058)
            tex.build_mipmaps()
            tex.filter = (_MIN[sampler.min], _MAG[sampler.mag])
            tex.repeat_x = tex.repeat_y = True
            if sampler.wrap_s != "repeat" or sampler.wrap_t != "repeat":
                self._gl.texture_wrap(tex.glo, sampler.wrap_s, sampler.wrap_t)
            entry = (image, tex)
            self.textures[(id(image), srgb, sampler)] = entry
        return entry[1]

    def vao(self, program: moderngl.Program, mesh: GpuMesh) -> moderngl.VertexArray:
        key = (program.glo, id(mesh))
        vao = self._vaos.get(key)
        if vao is None:
            vao = self.ctx.vertex_array(program, vertex_contents(program, mesh), mesh.ibo)
            self._vaos[key] = vao
        return vao

    # -- lights ---------------------------------------------------------------------------
    def _sync_lights(self, scene: Scene) -> None:
        lights = scene.lights
        key = (scene.structure_version, max((l.version for l in lights), default=0), len(lights))
        if key == self._light_key:
            return
        self._light_key = key
        # Shadowed lights are drawn by the shadow path, batch by batch with their cube maps.
        data = pack_lights([l for l in lights if not l.shadows])
        self.light_data = data     # the tiled light pass bins them on the CPU
        self.light_count = len(data)
        if not len(data):          # no light: nothing held
            self._release_light_vbo()
            return
        if self.light_vbo is not None and self.light_vbo.size >= max(data.nbytes, 4):
            if data.nbytes:
                self.light_vbo.write(data.tobytes())
            return
        old = self.light_vbo.size if self.light_vbo is not None else 0
        self._release_light_vbo()
        # Grow geometrically so a scene that keeps adding lights does not reallocate each time.
        size = max(4, data.nbytes, 2 * old)
        self.light_vbo = self.ctx.buffer(reserve=size)
        if data.nbytes:
            self.light_vbo.write(data.tobytes())

    def light_vao(self, program: moderngl.Program) -> moderngl.VertexArray:
        vao = self._light_vaos.get(program.glo)
        if vao is None:
            vao = self.ctx.vertex_array(program, [(self.light_vbo, LIGHT_FORMAT, *LIGHT_ATTRS)])
            self._light_vaos[program.glo] = vao
        return vao

    def _release_light_vbo(self) -> None:
        for vao in self._light_vaos.values():
            vao.release()
        self._light_vaos.clear()
        if self.light_vbo is not None:
            self.light_vbo.release()
            self.light_vbo = None

    # -- frame ----------------------------------------------------------------------------
    def _instance_items(self, inst) -> tuple[list[DrawItem], list[int], list[int]]:
        """An instance's draw items, uploading its meshes and textures as needed."""
        items, uids, textures = [], [], []

        for part, material in zip(inst.parts, inst.part_materials()):
            def texture(image, srgb: bool = True, name: str = "texture") -> moderngl.Texture:
                sampler = material.sampler(name)
                if image is not None:
                    textures.append((id(image), srgb, sampler))
                return self._texture(image, srgb, sampler)

            gm = self._mesh(part.geometry)
            uids.append(part.geometry.uid)
            tex = texture(material.texture)
            surface = gpu_surface.build(material, part.geometry, texture, self._surfaces)
            if surface is not None and surface.tangents:
                self._tangents(gm, part.geometry)
            model = inst.transform @ part.transform
            albedo, specular, power = material.constants()
            items.append(DrawItem(gm, model, tuple(albedo), tuple(specular), float(power), tex,
                                  material.kind, float(material.opacity), inst,
                                  bounding_sphere(part.geometry, model), surface))
        return items, uids, textures

    def sync(self, scene: Scene) -> None:
        """Upload what changed, release what is gone, and build this frame's draw list.
        An instance whose (and whose materials') version is unchanged reuses its items; when
        no object anywhere changed since the last sync, nothing is looked at."""
        sync_key = (id(scene), scene.structure_version, last_stamp())
        if sync_key == self._sync_key:
            return
        items, used_meshes, used_tex, cache = [], set(), set(), {}
        for inst in scene.meshes:
            key = (inst.version,) + tuple(m.version for m in inst.part_materials())
            entry = self._instances.get(id(inst))
            if entry is None or entry[0] is not inst or entry[1] != key:
                entry = (inst, key, *self._instance_items(inst))
            cache[id(inst)] = entry
            items += entry[2]
            used_meshes.update(entry[3])
            used_tex.update(entry[4])
        self._instances = cache
        for uid in [u for u in self.meshes if u not in used_meshes]:
            gm = self.meshes.pop(uid)
            for key in [k for k in self._vaos if k[1] == id(gm)]:
                self._vaos.pop(key).release()
            _release_mesh(gm)
        for key in [k for k in self.textures if k not in used_tex]:
            self.textures.pop(key)[1].release()
        used_surfaces = {id(it.surface) for it in items}
        self._surfaces = {k: s for k, s in self._surfaces.items() if id(s) in used_surfaces}
        self.items = items
        self._opaque = None
        self._sync_lights(scene)
        self._sync_key = sync_key

    @property
    def nbytes(self) -> int:
        tex = sum(t.width * t.height * 4 * 4 // 3 for _, t in self.textures.values())
        lights = self.light_vbo.size if self.light_vbo is not None else 0
        return sum(m.nbytes for m in self.meshes.values()) + tex + lights

    def release(self) -> None:
        self.sync_empty()
        self.white.release()

    def sync_empty(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        for gm in self.meshes.values():
            _release_mesh(gm)
        self.meshes.clear()
        self._surfaces = {}
        for _, tex in self.textures.values():
            tex.release()
        self.textures.clear()
        self._release_light_vbo()
        self._light_key = None
        self.items = []
        self._instances = {}
        self._opaque = None
        self._sync_key = None
