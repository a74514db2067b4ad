"""Ellipsoidal and point light shadows: cube shadow maps in a cached pool (Engel, FMX 2011).

Every shadowed light owns a slot of six layers in one 2D array texture (OpenGL 3.3 has no
cube-map arrays; a 2D array lets one light-pass draw sample every light's map). A map
stores the distance to the light over the light's extent, the nearest occluder kept by MIN
blending. It is rendered only when it must be: never rendered, the light changed, or a mesh
overlapping the light's volume changed (moved, added, removed). Re-renders of maps that
exist are limited to ``shadow.updates_per_frame``, nearest/largest on screen first; maps
never rendered are always rendered, so a single frame is always complete.

The pool holds as many cubes as ``shadow.cache_mb`` allows. When more shadowed lights are
visible than fit, they are lit in batches: each batch's maps are rendered into the pool and
its lights are drawn before the next batch reuses the slots. A light not in the current
batch that needs a slot evicts the least recently used map (ties: the farthest light).
"""
from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path
import moderngl
import numpy as np

from .. import cache
from ..cones import ALL_FACES, cone_faces, cone_touches
from ..errors import ContextError, SettingsError
from ..gpu_scene import LIGHT_ATTRS, LIGHT_FORMAT, pack_lights
from .base import FRONT_FACE, Stage
from .shadow_surfaces import draw_surfaces
from .slots import MATERIAL_ID, SHADOWS, Batch, ShadowMaps

PATHS = ("gs", "vs", "sixpass")
SHADOW_LIGHT_FORMAT = LIGHT_FORMAT + " 2f"      # gpu_scene's light row + (first layer, extent)
NEAR = 1e-4      # near plane of the cube faces, in units of the light's extent
# Each face frame (sc, tc, ma) is left-handed, which cancels the reflection of looking along
# +ma: a triangle facing the light keeps its counter-clockwise winding on every face.


def _cube_bytes(resolution: int, bits: int) -> int:
    return 6 * resolution * resolution * bits // 8


def _pool_bytes(resolution: int, bits: int, capacity: int) -> int:
    return capacity * _cube_bytes(resolution, bits)


@dataclass
class Slot:
    index: int
    light_id: int = -1
    light: object = None     # held, so a removed light's id cannot be reused by a new one
    signature: tuple = ()
    last_used: int = -1
    distance: float = 0.0


class ShadowPool:
    """The array texture of cube maps and the two framebuffers that render into it."""

    def __init__(self, ctx: moderngl.Context, gl, resolution: int, bits: int, capacity: int) -> None:
        self.ctx, self.gl = ctx, gl
        self.resolution, self.bits, self.capacity = resolution, bits, capacity
        try:
            self.texture = ctx.texture_array((resolution, resolution, 6 * capacity), 1,
                                             dtype="nu2" if bits == 16 else "f4")
        except moderngl.Error as e:
            raise ContextError(f"could not allocate {capacity} cube shadow maps of {resolution}^2 at "
                               f"{bits} bits ({_pool_bytes(resolution, bits, capacity) / 2**20:.0f} MiB): {e}; "
                               "lower shadow.cache_mb or shadow.resolution") from None
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.texture.repeat_x = self.texture.repeat_y = False
        # moderngl cannot attach array layers, and detect_framebuffer() of such a framebuffer
        # raises GL_INVALID_OPERATION; so make ordinary framebuffers over a 1x1 placeholder
        # and replace their attachment through raw GL (the placeholder is then unused).
        self._placeholder = ctx.renderbuffer((1, 1), 1, dtype="f1")
        # Layered: every layer attached, the geometry shader picks with gl_Layer.
        self.layered = ctx.framebuffer([self._placeholder])
        gl.framebuffer_texture(self.layered.glo, gl.COLOR_ATTACHMENT0, self.texture.glo)
        # Single layer, re-attached per face: clears and the six-pass path.
        self.layer = ctx.framebuffer([self._placeholder])
        for fbo in (self.layered, self.layer):
            fbo.viewport = (0, 0, resolution, resolution)
        self.slots = [Slot(i) for i in range(capacity)]

    @property
    def nbytes(self) -> int:
        return _pool_bytes(self.resolution, self.bits, self.capacity)

    def use_layer(self, layer: int) -> moderngl.Framebuffer:
        self.gl.framebuffer_texture_layer(self.layer.glo, self.gl.COLOR_ATTACHMENT0,
                                          self.texture.glo, layer)
        self.layer.use()
        return self.layer

    def release(self) -> None:
        for obj in (self.layered, self.layer, self._placeholder, self.texture):
            obj.release()


def _visible(spheres: np.ndarray, view: np.ndarray, proj: np.ndarray) -> np.ndarray:
    """Which (cx, cy, cz, r) spheres touch the view frustum (Gribb-Hartmann planes)."""
    m = proj @ view
    planes = np.array([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    planes /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    dist = spheres[:, :3] @ planes[:, :3].T + planes[:, 3]
    return (dist > -spheres[:, 3:4]).all(axis=1)


class ShadowStage(Stage):
    name = "shadows"

    def __init__(self) -> None:
        self.pool: ShadowPool | None = None
        self.frame = 0
        self._vbos: list[moderngl.Buffer | None] = []
        self._vaos: dict[tuple[int, int], moderngl.VertexArray] = {}
        self._auto: str | None = None

    def needed(self, scene, settings) -> bool:
        return bool(scene.shadow_casting_lights())

    def writes(self, settings):
        return {"shadows": SHADOWS}

    @property
    def nbytes(self) -> int:
        return (self.pool.nbytes if self.pool else 0) + sum(b.size for b in self._vbos if b)

    def release(self) -> None:
        if self.pool is not None:
            self.pool.release()
            self.pool = None
        for vao in self._vaos.values():
            vao.release()
        self._vaos.clear()
        for vbo in self._vbos:
            if vbo is not None:
                vbo.release()
        self._vbos = []

    # -- pool -----------------------------------------------------------------------------
    def _ensure_pool(self, io, wanted: int) -> ShadowPool:
        """A pool for ``wanted`` maps within the budget: grown by doubling (so a scene that
        gains lights reallocates rarely), never beyond ``shadow.cache_mb`` except that it
        always holds one map: a resolution in its range works with any budget."""
        s = io.settings.shadow
        cube = _cube_bytes(s.resolution, s.bits)
        limit = max(1, min(int(s.cache_mb * 2**20) // cube,
                           io.ctx.info["GL_MAX_ARRAY_TEXTURE_LAYERS"] // 6))
        p = self.pool
        fits = p is not None and (p.resolution, p.bits) == (s.resolution, s.bits) and \
            min(wanted, limit) <= p.capacity <= limit
        if not fits:
            self.release()
            capacity = min(limit, 1 << max(0, wanted - 1).bit_length())
            self.pool = ShadowPool(io.ctx, io.gl, s.resolution, s.bits, capacity)
        return self.pool

    # -- path -----------------------------------------------------------------------------
    def _programs(self, io, path: str):
        if path == "gs":
            return io.programs.get("shadows/world.vert", "shadows/distance.frag", "shadows/cube_gs.geom")
        if path == "vs":
            return io.programs.get("shadows/cube_vs.vert", "shadows/distance.frag", "shadows/cube_vs.geom")
        return io.programs.get("shadows/cube_face.vert", "shadows/distance.frag")

    def path(self, io) -> str:
        chosen = io.settings.shadow.path
        if chosen != "auto":
            return chosen
        if self._auto is None:
            self._auto = calibrated_path(io, self)
        return self._auto

    # -- rendering ------------------------------------------------------------------------
    def render_map(self, io, path: str, light, slot: Slot, items) -> int:
        """Clear the slot's six layers to 1 (no occluder) and draw the light's occluders
        into the faces it lights (a spot's cone: those it reaches); returns those faces."""
        pool, ctx = self.pool, io.ctx
        base = 6 * slot.index
        for f in range(6):
            pool.use_layer(base + f).clear(1.0, 1.0, 1.0, 1.0)
        extent = float(max(light.radii))
        faces = lit_faces(light, io.settings.shadow)
        prog = self._programs(io, path)
        io.uniforms(prog, u_center=tuple(map(float, light.position)), u_near=NEAR * extent,
                    u_extent=extent, u_base_layer=base, u_faces=faces)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.enable(moderngl.BLEND)
        ctx.blend_equation = moderngl.MIN
        if path == "sixpass":
            ctx.enable(moderngl.CULL_FACE)
            ctx.cull_face = "back"
        else:
            pool.layered.use()
        # Cut-outs and double-sided parts: face by face, by a program of their own.
        special = [it for it in items if it.surface is not None and it.surface.shadowed_apart]
        items = [it for it in items if it.surface is None or not it.surface.shadowed_apart]
        for f in range(6 if path == "sixpass" else 1):
            if path == "sixpass":
                if not faces >> f & 1:
                    continue
                pool.use_layer(base + f)
                io.uniforms(prog, u_face=f)
            for item in items:
                mirrored = bool(np.linalg.det(item.model[:3, :3]) < 0)
                if path == "sixpass":   # a mirrored model turns its triangles' winding round
                    ctx.front_face = "cw" if mirrored else "ccw"
                io.uniforms(prog, u_model=item.model, u_mirrored=mirrored)
                io.gpu.vao(prog, item.mesh).render(moderngl.TRIANGLES)
        if special:
            draw_surfaces(io, pool, special, base, light.position, NEAR * extent, extent)
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.BLEND | moderngl.CULL_FACE)
        ctx.front_face = FRONT_FACE          # the camera's again (base.FLIP_Y)
        return faces

    def execute(self, io) -> None:
        s = io.settings.shadow
        self.frame += 1
        lights = list(io.scene.shadow_casting_lights())
        spheres = np.array([[*l.position, max(l.radii)] for l in lights], np.float64)
        view = io.view
        vis = _visible(spheres, view.view, view.proj)
        lights = [l for l, v in zip(lights, vis) if v]
        spheres = spheres[vis]
        pool = self._ensure_pool(io, max(1, len(lights)))
        path = self.path(io)
        opaque = io.gpu.opaque(MATERIAL_ID)
        items, item_spheres = opaque.items, opaque.spheres
        # Which occluders each light's volume touches (bounding spheres).
        gap = np.linalg.norm(spheres[:, None, :3] - item_spheres[None, :, :3], axis=2)
        touches = gap <= spheres[:, None, 3] + item_spheres[None, :, 3]
        for i, light in enumerate(lights):   # a spot's occluders: those its cone may reach
            if hasattr(light, "cone") and len(item_spheres):
                touches[i] &= cone_touches(light.position, light.direction,
                                           np.radians(light.outer_angle), item_spheres)
        eye = np.asarray(view.camera.position, np.float64)
        distance = np.linalg.norm(spheres[:, :3] - eye, axis=1) if len(lights) else np.zeros(0)

        by_light = {sl.light_id: sl for sl in pool.slots if sl.light_id >= 0}
        order = sorted(range(len(lights)), key=lambda i: id(lights[i]) not in by_light)
        batches = [order[i:i + pool.capacity] for i in range(0, len(order), pool.capacity)]
        stats = {"rendered": 0, "evictions": 0, "faces": 0}
        budget = [s.updates_per_frame]
        single = len(batches) <= 1

        def occluders(i):
            return [items[j] for j in np.flatnonzero(touches[i])]

        def signature(i):
            return (lights[i].version,) + tuple((id(items[j].instance), items[j].instance.version,
                                                 items[j].mesh.count, items[j].shadow_key)
                                                for j in np.flatnonzero(touches[i]))

        def assign(batch) -> list[tuple[int, Slot]]:
            """Slots for this batch's lights and the maps that must be rendered now."""
            members = {id(lights[i]) for i in batch}
            todo, stale = [], []
            for i in batch:
                light, slot = lights[i], by_light.get(id(lights[i]))
                if slot is None:
                    free = [sl for sl in pool.slots if sl.light_id not in members]
                    slot = min(free, key=lambda sl: (sl.light_id >= 0, sl.last_used, -sl.distance))
                    if slot.light_id >= 0:
                        stats["evictions"] += 1
                        by_light.pop(slot.light_id, None)
                    slot.light_id, slot.light, slot.signature = id(light), light, ()
                    by_light[id(light)] = slot
                slot.last_used, slot.distance = self.frame, float(distance[i])
                sig = signature(i)
                if not slot.signature:
                    todo.append((i, slot, sig))
                elif slot.signature != sig:
                    stale.append((i, slot, sig))
            if single:   # re-renders of existing maps wait for the budget, most visible first
                stale.sort(key=lambda e: -spheres[e[0], 3] / max(distance[e[0]], 1e-6))
                todo += stale[:budget[0]]
                budget[0] -= min(budget[0], len(stale))
            else:        # slots are reused within the frame: every map must be current
                todo += stale
            return todo

        def render(todo) -> None:   # timed as this stage's work, whichever pass calls it
            with io.timed(self.name):
                render_now(todo)

        def render_now(todo) -> None:
            for i, slot, sig in todo:
                faces = self.render_map(io, path, lights[i], slot, occluders(i))
                slot.signature = sig
                stats["rendered"] += 1
                stats["faces"] += bin(faces).count("1")
            io.stats["shadow_maps_rendered"] = stats["rendered"]   # later batches count too
            io.stats["shadow_faces_rendered"] = stats["faces"]

        out = []
        for n, batch in enumerate(batches):
            todo = assign(batch)
            layers = np.array([[6 * by_light[id(lights[i])].index, max(lights[i].radii)] for i in batch],
                              np.float32)
            rows = np.hstack([pack_lights([lights[i] for i in batch]), layers]).astype(np.float32)
            self._upload(n, rows, io.ctx)
            if n == 0:   # the first batch's maps now; later ones when a pass draws that batch
                render_now(todo)
            out.append(Batch(len(rows), None if n == 0 else (lambda t=todo: render(t)),
                             (lambda prog, n=n: self._vao(prog, n, io.ctx))))
        # After the light pass the last batch's maps are the resident ones (forward passes).
        last = batches[-1] if batches else []
        io.put("shadows", ShadowMaps(pool.texture, pool.resolution, out,
                                     {id(lights[i]): 6 * by_light[id(lights[i])].index for i in last}))
        io.stats.update(shadow_maps_rendered=stats["rendered"], shadow_faces_rendered=stats["faces"],
                        shadow_cache_bytes=pool.nbytes,
                        shadow_cache_resident=sum(sl.light_id >= 0 for sl in pool.slots),
                        shadow_cache_evictions=stats["evictions"], shadow_path=path,
                        shadow_batches=len(out))

    def _upload(self, index: int, data: np.ndarray, ctx) -> None:
        while len(self._vbos) <= index:
            self._vbos.append(None)
        vbo = self._vbos[index]
        if vbo is None or vbo.size < data.nbytes:
            if vbo is not None:
                vbo.release()
            for key in [k for k in self._vaos if k[1] == index]:
                self._vaos.pop(key).release()
            vbo = ctx.buffer(reserve=max(data.nbytes, 64) * 2)
            self._vbos[index] = vbo
        vbo.write(data.tobytes())

    def _vao(self, prog, index: int, ctx) -> moderngl.VertexArray:
        key = (prog.glo, index)
        if key not in self._vaos:
            self._vaos[key] = ctx.vertex_array(prog, [(self._vbos[index], SHADOW_LIGHT_FORMAT, *LIGHT_ATTRS,
                                                       "in_shadow")])
        return self._vaos[key]


def lit_faces(light, shadow) -> int:
    """The cube faces a light's map needs: all six, or those a spot's cone reaches, widened
    by the turn of the lookup's normal offset (``shadow.bias`` texels at the receiver turn
    its direction by at most 2 bias / resolution radians)."""
    if not hasattr(light, "cone"):
        return ALL_FACES
    return cone_faces(light.direction, np.radians(light.outer_angle),
                      4.0 * max(shadow.bias, 1.0) / shadow.resolution + 1e-4)


# -- shadow.path = auto -------------------------------------------------------------------
def _cache_file() -> Path:
    return cache.folder() / "shadow_path.json"


def calibrated_path(io, stage: ShadowStage) -> str:
    """The fastest path on this GPU: measured once (at the resolution of the first use, then
    reused at every resolution) with ~36k triangles on all faces at the
    resolution, remembered per GL_RENDERER (and driver version) in the user's cache."""
    key = cache.gpu_key(io.ctx)
    known = cache.read(_cache_file().name)
    if known.get(key) in PATHS:
        return known[key]
    from ..gpu_scene import DrawItem, bounding_sphere   # the sphere is freed at the next sync
    from ..meshes import primitive
    from ..scene import PointLight
    # Six spheres around the light, one per face, ~36k triangles in all.
    sphere = primitive("sphere", radius=0.4, segments=96)
    items = []
    for axis in np.vstack([np.eye(3), -np.eye(3)]):
        model = np.eye(4)
        model[:3, 3] = 1.2 * axis
        items.append(DrawItem(io.gpu._mesh(sphere), model, (1, 1, 1), (0, 0, 0), 1.0, io.gpu.white,
                              "opaque", 1.0, None, bounding_sphere(sphere, model)))
    light = PointLight(position=(0.0, 0.0, 0.0), radius=2.0)
    timings = {}
    q0, q1 = io.gl.gen_query(), io.gl.gen_query()
    for p in PATHS:
        samples = []
        for _ in range(5):   # timestamps, since the stage's own elapsed-time query is running
            io.gl.timestamp(q0)
            stage.render_map(io, p, light, stage.pool.slots[0], items)
            io.gl.timestamp(q1)
            samples.append(io.gl.query_ns(q1) - io.gl.query_ns(q0))
        timings[p] = statistics.median(samples[1:])   # the first one compiles the programs
    io.gl.delete_query(q0)
    io.gl.delete_query(q1)
    best = min(timings, key=timings.get)
    known[key] = best
    cache.write(_cache_file().name, known)
    stage.pool.slots[0].signature = ()
    return best
