"""The exact shading model (docs/scene-format.md) on the CPU: float64 numpy, ray-cast visibility.

This is the answer the GPU's approximations are measured against. It mirrors the GPU's
conventions (camera, pixel centres, near/far clipping, interpolated vertex normals, two-sided
surfaces, the edge cases of ``glsl/include/lighting.glsl``, the display tone maps), and
replaces what the GPU approximates with the exact term: RGB specular, and shadow
visibility by a ray cast from the surface to each shadowed light's centre.

Not (yet) modelled:

* Blended parts (``kind == "transparent"``) are composited exactly, per pixel and back to
  front, over the opaque surface (up to ``MAX_LAYERS`` layers a pixel), like the GPU's
  ``transparency=sorted`` would if it sorted per pixel; as on the GPU they receive shadows
  but cast none, and write no depth.
* Skin (``kind == "skin"``): its diffuse term is convolved with d'Eon's six-Gaussian
  profile over the skin pixels, weighted by world distance (:func:`_scatter_skin`), before
  ambient and specular are added; with ``sss.mode=off`` the GPU's difference from it is what
  scattering contributes.
* Textures are sampled bilinearly at full resolution; the GPU's trilinear mipmaps differ
  where a texture is minified.
* Post effects (bloom, anti-aliasing) do not exist here; ``frame.color`` is only exposure,
  tone map and sRGB of ``frame.hdr``.

Ray casts use Embree (through trimesh) when ``embreex`` is importable, to find the triangle
hit; every hit is then recomputed in float64. Without it a small numpy caster does the work.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import trimesh

from . import model
from .errors import ContextError
from .frame import Frame, frame_meta, semantic_from_instance
from .scene import Camera, Light, Material, Scene
from .settings import Settings

try:
    from trimesh.ray.ray_pyembree import RayMeshIntersector as _EmbreeIntersector
except ImportError:  # embreex is optional: the numpy caster below is exact, only slower
    _EmbreeIntersector = None

__all__ = ["render_reference"]

# Shadow rays start this far (× the scene's bounding-box diagonal) off the surface, along its
# shading normal, so they do not hit the triangle they start on.
SHADOW_OFFSET = 1e-4
# Barycentric slack of the ray-triangle test: a ray through a shared edge must hit one of
# the two triangles despite rounding (1e-9 of a triangle's size is far below any pixel).
_EDGE_SLACK = 1e-9
_LEAF = 4             # triangles per leaf box of the numpy caster (few: a big triangle
                      # makes its whole leaf a target for every ray)
_FANOUT = 8           # boxes per parent box
_TILE = 32            # lights are culled per tile of _TILE × _TILE pixels
_BATCH = 1 << 20      # elements per vectorised batch (ray × box, ray × triangle, light × pixel)
MAX_LAYERS = 16       # blended layers composited per pixel


# --------------------------------------------------------------------------- ray casting


def _intersect(v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, origins: np.ndarray,
               dirs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Möller–Trumbore for rows of (triangle, ray): (t, u, v, inside); the hit is
    ``origin + t·dir = v0 + u·e1 + v·e2``."""
    p = np.cross(dirs, e2)
    det = np.einsum("ij,ij->i", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = origins - v0
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = np.einsum("ij,ij->i", dirs, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        inside = ((det != 0) & (u >= -_EDGE_SLACK) & (v >= -_EDGE_SLACK)
                  & (u + v <= 1 + _EDGE_SLACK))
    return t, u, v, inside


class _Caster(Protocol):
    def first_hit(self, origins: np.ndarray, dirs: np.ndarray, t_min: np.ndarray | float,
                  t_max: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(triangle or −1, t, u, v) of each ray's first hit with t in [t_min, t_max)."""


def _empty_hits(n: int) -> tuple[np.ndarray, ...]:
    return np.full(n, -1), np.full(n, np.inf), np.zeros(n), np.zeros(n)


class _BoxCaster:
    """Exact float64 ray casts in numpy behind a bounding-box tree: triangles split at
    centroid medians into leaves of ``_LEAF``, every ``_FANOUT`` consecutive boxes (a
    spatially coherent run, by the split order) bounded by a parent, up to one root. Rays
    descend the tree together, a level at a time, keeping the (ray, box) pairs that overlap."""

    def __init__(self, v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, pad: float):
        self.v0, self.e1, self.e2 = v0, e1, e2
        children = _groups(_split(v0 + (e1 + e2) / 3.0, np.arange(len(v0))), _LEAF)
        corners = np.stack([v0, v0 + e1, v0 + e2], axis=1)[children].reshape(len(children), -1, 3)
        # The pad keeps boxes of axis-aligned triangles (zero thickness) from being missed.
        lo, hi = corners.min(axis=1) - pad, corners.max(axis=1) + pad
        # Levels from the root down: boxes, and what each contains (the next level's boxes,
        # or triangles at the bottom).
        self.levels = [(lo, hi, children)]
        while len(lo) > 1:
            children = _groups(np.array_split(np.arange(len(lo)), -(-len(lo) // _FANOUT)),
                               _FANOUT)
            lo, hi = lo[children].min(axis=1), hi[children].max(axis=1)
            self.levels.insert(0, (lo, hi, children))

    def first_hit(self, origins, dirs, t_min, t_max):
        n = len(origins)
        t_min, t_max = np.broadcast_to(t_min, (n,)), np.broadcast_to(t_max, (n,))
        # A zero direction component becomes a huge slope: its slab is then all or nothing,
        # as it should be, without 0 · inf.
        inv = 1.0 / np.where(dirs == 0.0, 1e-300, dirs)
        found = []
        step = max(1, _BATCH // (_FANOUT * 64))
        for start in range(0, n, step):
            rays = np.arange(start, min(n, start + step))
            boxes = np.zeros(len(rays), np.int64)
            for lo, hi, children in self.levels:
                with np.errstate(over="ignore", invalid="ignore"):
                    a = (lo[boxes] - origins[rays]) * inv[rays]
                    b = (hi[boxes] - origins[rays]) * inv[rays]
                near, far = np.minimum(a, b), np.maximum(a, b)
                # Elementwise over the three columns: much faster than a reduce over axis 1.
                enter = np.maximum(np.maximum(near[:, 0], near[:, 1]), near[:, 2])
                leave = np.minimum(np.minimum(far[:, 0], far[:, 1]), far[:, 2])
                keep = (enter <= leave) & (leave >= t_min[rays]) & (enter < t_max[rays])
                rays = np.repeat(rays[keep], children.shape[1])
                boxes = children[boxes[keep]].ravel()
            for s in range(0, len(rays), _BATCH):
                r, k = rays[s:s + _BATCH], boxes[s:s + _BATCH]
                t, u, v, inside = _intersect(self.v0[k], self.e1[k], self.e2[k], origins[r],
                                             dirs[r])
                ok = inside & (t >= t_min[r]) & (t < t_max[r])
                found.append(np.stack([r[ok], k[ok], t[ok], u[ok], v[ok]], axis=1))
        tri, t, u, v = _empty_hits(n)
        hits = np.concatenate(found) if found else np.zeros((0, 5))
        if len(hits):
            hits = hits[np.lexsort((hits[:, 2], hits[:, 0]))]     # by ray, then by distance
            rays, first = np.unique(hits[:, 0].astype(np.int64), return_index=True)
            tri[rays] = hits[first, 1].astype(np.int64)
            t[rays], u[rays], v[rays] = hits[first, 2], hits[first, 3], hits[first, 4]
        return tri, t, u, v


def _groups(ids: list[np.ndarray], width: int) -> np.ndarray:
    """Id lists as rows of one width: np.resize repeats a short row's ids, and a repeated
    box or triangle cannot change a first hit."""
    return np.stack([np.resize(group, width) for group in ids])


def _split(centroids: np.ndarray, ids: np.ndarray) -> list[np.ndarray]:
    """Triangle ids cut in halves along the longest axis of their centroids, to _LEAF each."""
    if len(ids) <= _LEAF:
        return [ids]
    c = centroids[ids]
    order = ids[np.argsort(c[:, np.ptp(c, axis=0).argmax()], kind="stable")]
    half = len(order) // 2
    return _split(centroids, order[:half]) + _split(centroids, order[half:])


class _TrimeshCaster:
    """First hits found by a trimesh intersector (Embree works in float32), then recomputed
    in float64 on the triangle it found."""

    def __init__(self, v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, intersector_type):
        self.v0, self.e1, self.e2 = v0, e1, e2
        vertices = np.stack([v0, v0 + e1, v0 + e2], axis=1).reshape(-1, 3)
        # process=False keeps the triangle order, which indexes everything else.
        mesh = trimesh.Trimesh(vertices, np.arange(len(vertices)).reshape(-1, 3), process=False)
        self.rays = intersector_type(mesh)

    def first_hit(self, origins, dirs, t_min, t_max):
        n = len(origins)
        t_min, t_max = np.broadcast_to(t_min, (n,)), np.broadcast_to(t_max, (n,))
        # trimesh's query has no t_min: start each ray there instead.
        tri = np.asarray(self.rays.intersects_first(origins + t_min[:, None] * dirs, dirs))
        hit = np.flatnonzero(tri >= 0)
        k = tri[hit]
        t, u, v, _ = _intersect(self.v0[k], self.e1[k], self.e2[k], origins[hit], dirs[hit])
        keep = t < t_max[hit]             # a first hit past the segment's end is no hit
        out = _empty_hits(n)
        for array, value in zip(out, (k, t, u, v)):
            array[hit[keep]] = value[keep]
        return out


def _caster(v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, scale: float) -> _Caster:
    if _EmbreeIntersector is not None:
        return _TrimeshCaster(v0, e1, e2, _EmbreeIntersector)
    return _BoxCaster(v0, e1, e2, pad=1e-9 * scale)


# --------------------------------------------------------------------------- scene data


@dataclass(frozen=True)
class _Triangles:
    """Every shaded triangle of the scene in world space, with per-corner attributes."""

    v0: np.ndarray          # (T, 3) first corner
    e1: np.ndarray          # (T, 3) second corner − first
    e2: np.ndarray          # (T, 3) third corner − first
    normals: np.ndarray     # (T, 3, 3) corner normals (normal matrix applied, not unit)
    texcoords: np.ndarray   # (T, 3, 2)
    colors: np.ndarray      # (T, 3, 3) linear vertex colours (1 where a mesh has none)
    facing: np.ndarray      # (T,) +1, or −1 where the world matrix mirrors (winding flips)
    material: np.ndarray    # (T,) index into materials
    materials: list[Material]
    instance: np.ndarray    # (T,) the MeshInstance id

    @classmethod
    def of(cls, scene: Scene, blended: bool = False) -> _Triangles | None:
        """The opaque (and skin) triangles, or with ``blended`` the transparent ones."""
        rows: list[tuple] = []
        materials: list[Material] = []
        for instance in scene.meshes:
            for part, material in zip(instance.parts, instance.part_materials()):
                if (material.kind == "transparent") != blended:
                    continue
                g = part.geometry
                m = instance.transform @ part.transform
                idx = g.indices.astype(np.int64)
                corners = (g.positions.astype(np.float64) @ m[:3, :3].T + m[:3, 3])[idx]
                normals = (g.normals.astype(np.float64) @ np.linalg.inv(m[:3, :3]))[idx]
                texcoords = (np.zeros((len(idx), 3, 2)) if g.texcoords is None
                             else g.texcoords.astype(np.float64)[idx])
                colors = (np.ones((len(idx), 3, 3)) if g.colors is None
                          else g.colors.astype(np.float64)[idx])
                facing = np.full(len(idx), -1.0 if np.linalg.det(m[:3, :3]) < 0 else 1.0)
                rows.append((corners, normals, texcoords, colors, facing,
                             np.full(len(idx), len(materials)), np.full(len(idx), instance.id)))
                materials.append(material)
        if not rows:
            return None
        corners, normals, texcoords, colors, facing, index, ids = (np.concatenate(c)
                                                                   for c in zip(*rows))
        return cls(corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0],
                   normals, texcoords, colors, facing, index, materials, ids.astype(np.int32))

    def scale(self) -> float:
        """The bounding-box diagonal of all triangles."""
        pts = np.concatenate([self.v0, self.v0 + self.e1, self.v0 + self.e2])
        return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


@dataclass(frozen=True)
class _Lights:
    centre: np.ndarray      # (L, 3)
    to_unit: np.ndarray     # (L, 3, 3) diag(1/r) Rᵀ: world offset → unit-sphere coordinates
    colour: np.ndarray      # (L, 3) colour × intensity
    reach: np.ndarray       # (L,) largest radius: the bounding sphere
    shadows: np.ndarray     # (L,) bool

    @classmethod
    def of(cls, lights: tuple[Light, ...]) -> _Lights:
        lights = [light for light in lights if light.intensity > 0 and any(light.color)]
        radii = np.array([light.radii for light in lights]).reshape(-1, 3)
        rotations = np.array([light.rotation_matrix() for light in lights]).reshape(-1, 3, 3)
        return cls(np.array([light.position for light in lights]).reshape(-1, 3),
                   rotations.transpose(0, 2, 1) / radii[:, :, None],
                   np.array([np.multiply(light.color, light.intensity)
                             for light in lights]).reshape(-1, 3),
                   radii.max(axis=1), np.array([light.shadows for light in lights], bool))


# --------------------------------------------------------------------------- shading


def _srgb_decode(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb_encode(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c < 0.0031308, 12.92 * c, 1.055 * c ** (1.0 / 2.4) - 0.055)


def _sample(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear, repeat-wrapped, linear RGB at uv (v = 0 at the image's bottom row); texels
    are decoded from sRGB before filtering, as GL does for an sRGB texture."""
    h, w = texture.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5          # image rows run top-first
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def texel(dy: int, dx: int) -> np.ndarray:
        return _srgb_decode(texture[(y0 + dy) % h, (x0 + dx) % w, :3] / 255.0)

    return ((texel(0, 0) * (1 - fx) + texel(0, 1) * fx) * (1 - fy)
            + (texel(1, 0) * (1 - fx) + texel(1, 1) * fx) * fy)


@dataclass(frozen=True)
class _Surface:
    """The shading inputs at each primary hit."""

    points: np.ndarray      # (P, 3)
    normals: np.ndarray     # (P, 3) unit, facing the viewer's side of the surface
    views: np.ndarray       # (P, 3) unit, towards the eye
    eye_distance: np.ndarray  # (P,)
    albedo: np.ndarray      # (P, 3)
    specular: np.ndarray    # (P, 3)
    power: np.ndarray       # (P,)

    @classmethod
    def at(cls, tris: _Triangles, k: np.ndarray, u: np.ndarray, v: np.ndarray,
           points: np.ndarray, eye: np.ndarray) -> _Surface:
        """``eye``: each point's ray origin (the view vector points back along the ray)."""
        w = np.stack([1.0 - u - v, u, v], axis=1)[:, :, None]     # corner weights

        views = eye - points
        eye_distance = np.linalg.norm(views, axis=1)
        views /= eye_distance[:, None]
        # The outward face normal, as the winding and the mirroring define it.
        face = np.cross(tris.e1[k], tris.e2[k]) * tris.facing[k, None]
        face /= np.linalg.norm(face, axis=1, keepdims=True)
        n = (tris.normals[k] * w).sum(axis=1)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        # Opposite corner normals can interpolate to zero: use the face normal there.
        with np.errstate(invalid="ignore", divide="ignore"):
            n = np.where(length > 1e-12, n / length, face)
        # Two-sided, like the G-buffer: seen from its back, a surface shows its back.
        n *= np.where(np.einsum("ij,ij->i", face, views) < 0, -1.0, 1.0)[:, None]

        albedo = (tris.colors[k] * w).sum(axis=1)
        specular = np.empty_like(albedo)
        power = np.empty(len(k))
        index = tris.material[k]
        for i, material in enumerate(tris.materials):
            sel = index == i
            if not sel.any():
                continue
            albedo[sel] *= material.albedo
            if material.texture is not None:
                albedo[sel] *= _sample(material.texture, (tris.texcoords[k[sel]] * w[sel]).sum(1))
            specular[sel] = material.specular_rgb
            power[sel] = material.specular_power
        return cls(points, n, views, eye_distance, albedo, specular, power)

    def subset(self, sel: np.ndarray) -> _Surface:
        return _Surface(*(getattr(self, f.name)[sel] for f in dataclasses.fields(self)))


def _light_sums(s: _Surface, lights: _Lights, caster: _Caster,
                offset: float) -> tuple[np.ndarray, np.ndarray]:
    """At each surface point: Σ Att·Vis·max(N·L,0)·C (diffuse light) and
    Σ Att·Vis·max(N·L,0)·max(N·H,0)^n·C (specular light)."""
    count = len(s.points)
    diffuse, specular = np.zeros((count, 3)), np.zeros((count, 3))
    # Lights whose bounding sphere misses the points' box cannot reach any of them.
    gap = (np.maximum(s.points.min(axis=0) - lights.centre, 0.0)
           + np.maximum(lights.centre - s.points.max(axis=0), 0.0))
    with np.errstate(over="ignore"):            # a huge radius squares to inf: kept
        near = np.flatnonzero((gap ** 2).sum(axis=1) < lights.reach ** 2)
    step = max(1, _BATCH // count)
    for start in range(0, len(near), step):
        ids = near[start:start + step]
        # Degenerate radii (NUMERICS A.8) overflow d² to inf or NaN: both fail `d² < 1`.
        with np.errstate(over="ignore", invalid="ignore"):
            offsets = s.points[None] - lights.centre[ids, None]
            u = offsets @ lights.to_unit[ids].transpose(0, 2, 1)    # rows: diag(1/r) Rᵀ (p − c)
            d2 = (u * u).sum(axis=2)
        li, p = np.nonzero(d2 < 1.0)            # only pixels inside each light's ellipsoid
        att = (1.0 - d2[li, p]) ** 2
        li = ids[li]

        to_light = lights.centre[li] - s.points[p]
        dist = np.linalg.norm(to_light, axis=1, keepdims=True)
        n = s.normals[p]
        # At (or a hair from) the centre the light has no direction: lit head-on, as on the GPU.
        with np.errstate(invalid="ignore", divide="ignore"):
            l = np.where(dist <= model.HEAD_ON * s.eye_distance[p, None], n, to_light / dist)
        n_dot_l = np.einsum("ij,ij->i", n, l)
        lit = n_dot_l > 0
        li, p, att, n_dot_l, l, n, dist = (a[lit] for a in (li, p, att, n_dot_l, l, n, dist))

        h = l + s.views[p]
        h_len = np.linalg.norm(h, axis=1)
        # l == −v leaves the half vector undefined: no highlight there, as on the GPU.
        with np.errstate(invalid="ignore", divide="ignore"):
            n_dot_h = np.where(h_len > 0, np.einsum("ij,ij->i", n, h) / h_len, 0.0)
        # numpy's 0**0 = 1 and 0**n = 0 (n > 0) are the GPU's conventions for the lobe.
        lobe = np.maximum(n_dot_h, 0.0) ** s.power[p]

        weight = att * n_dot_l
        cast = np.flatnonzero(lights.shadows[li] & (dist[:, 0] > 0))
        if len(cast):
            origins = s.points[p[cast]] + offset * n[cast]
            blocked = caster.first_hit(origins, lights.centre[li[cast]] - origins, 0.0, 1.0)[0]
            weight[cast[blocked >= 0]] = 0.0

        for c in range(3):
            contribution = weight * lights.colour[li, c]
            diffuse[:, c] += np.bincount(p, contribution, minlength=count)
            specular[:, c] += np.bincount(p, contribution * lobe, minlength=count)
    return diffuse, specular


def _shade(scene: Scene, s: _Surface, tiles: np.ndarray, caster: _Caster,
           offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Radiance of the exact model at each surface point, and its diffuse part (what skin
    scatters); lights are culled per screen tile."""
    lights = _Lights.of(scene.lights)
    light_diffuse, light_specular = np.zeros_like(s.points), np.zeros_like(s.points)
    if len(lights.centre):
        order = np.argsort(tiles, kind="stable")
        for sel in np.split(order, np.flatnonzero(np.diff(tiles[order])) + 1):
            light_diffuse[sel], light_specular[sel] = _light_sums(s.subset(sel), lights, caster,
                                                                  offset)
    diffuse = light_diffuse * s.albedo
    return np.asarray(scene.ambient) * s.albedo + diffuse + light_specular * s.specular, diffuse


# d'Eon & Luebke, GPU Gems 3 ch. 14: skin's diffusion profile as six Gaussians, variances in
# mm^2 and per-channel weights (NUMERICS A.7). `sss.width` is the world length that 3 sigma of
# the widest one (8.17 mm in real skin) maps to, as on the GPU.
DEON_VARIANCES = np.array([0.0064, 0.0484, 0.187, 0.567, 1.99, 7.41])
DEON_WEIGHTS = np.array([[0.233, 0.455, 0.649], [0.100, 0.336, 0.344], [0.118, 0.198, 0.0],
                         [0.113, 0.007, 0.007], [0.358, 0.004, 0.0], [0.078, 0.0, 0.0]])
_MAX_SCATTER_PX = 64   # window half-width cap of the reference's scattering sums


def _scatter_skin(hdr: np.ndarray, diffuse: np.ndarray, points: np.ndarray, hit: np.ndarray,
                  skin: np.ndarray, depth: np.ndarray, camera: Camera, width: int, height: int,
                  sss_width: float) -> None:
    """Replace the diffuse term of skin pixels by its convolution with d'Eon's profile over
    the skin seen in screen space: for each skin pixel, the other skin pixels within 3 sigma
    of the widest Gaussian, weighted by each Gaussian at their world distance (so depth
    discontinuities cut the kernel) and normalised per Gaussian (non-skin carries no
    weight), then summed with d'Eon's per-channel weights (each channel's sum to 1)."""
    variances = DEON_VARIANCES * (sss_width / (3 * np.sqrt(DEON_VARIANCES[-1]))) ** 2
    reach = 3 * np.sqrt(variances[-1])
    size = width * height
    img_d = np.zeros((size, 3))
    img_p = np.full((size, 3), np.nan)
    mask = np.zeros(size, bool)
    img_d[hit[skin]], img_p[hit[skin]], mask[hit[skin]] = diffuse[skin], points[skin], True
    img_d, img_p, mask = (a.reshape(height, width, -1) for a in (img_d, img_p, mask))
    # Pixels per world unit across the view at depth 1 (perspective) or at any depth.
    focal = camera.projection_matrix(width / height, (width, height))[1, 1] * height / 2
    nearest = 1.0 if camera.projection == "orthographic" else \
        depth.reshape(height, width)[mask[..., 0]].min()
    half = int(min(_MAX_SCATTER_PX, np.ceil(reach / nearest * focal)))
    # Each Gaussian is normalised on its own (it carries its weight's share of the light):
    # sampled at pixel spacing, a sub-pixel Gaussian then rightly leaves its pixel as it is.
    num = np.zeros((len(variances), height, width, 3))
    den = np.zeros((len(variances), height, width, 1))
    pad = lambda a, v: np.pad(a, ((half, half), (half, half), (0, 0)), constant_values=v)
    pd, pp, pm = pad(img_d, 0.0), pad(img_p, np.nan), pad(mask, False)
    for dy in range(-half, half + 1):
        for dx in range(-half, half + 1):
            q = (slice(half + dy, half + dy + height), slice(half + dx, half + dx + width))
            with np.errstate(invalid="ignore"):
                r2 = ((pp[q] - img_p) ** 2).sum(axis=2, keepdims=True)
            ok = pm[q] & mask & (r2 <= reach * reach)
            if not ok.any():
                continue
            g = np.where(ok[None], np.exp(-np.nan_to_num(r2)[None] / (2 * variances[:, None, None, None])), 0.0)
            num += g * pd[q][None]
            den += g
    per_gaussian = np.where(den > 0, num / np.where(den > 0, den, 1.0), img_d[None])
    blurred = np.einsum("ic,ihwc->hwc", DEON_WEIGHTS, per_gaussian).reshape(size, 3)
    idx = hit[skin]
    hdr[idx] += blurred[idx] - diffuse[skin]


class _NoCaster:
    """Shadow rays of a scene with no opaque triangle: nothing blocks them."""

    def first_hit(self, origins, dirs, t_min, t_max):
        return _empty_hits(len(origins))


def _composite_blended(scene: Scene, glass: _Triangles, shadows: _Caster, origins: np.ndarray,
                       dirs: np.ndarray, t_opaque: np.ndarray, near: float, tiles: np.ndarray,
                       hdr: np.ndarray, offset: float) -> None:
    """Peel the blended layers in front of the opaque surface, nearest first, then composite
    them back to front: colour = opacity·lit + (1 − opacity)·behind."""
    gcaster = _caster(glass.v0, glass.e1, glass.e2, glass.scale())
    t_min = np.full(len(dirs), near)
    active = np.arange(len(dirs))
    layers = []
    for _ in range(MAX_LAYERS):
        k, t, u, v = gcaster.first_hit(origins[active], dirs[active],
                                       t_min[active], t_opaque[active])
        found = k >= 0
        if not found.any():
            break
        idx, k, t = active[found], k[found], t[found]
        surface = _Surface.at(glass, k, u[found], v[found], origins[idx] + t[:, None] * dirs[idx],
                              origins[idx])
        opacity = np.array([m.opacity for m in glass.materials])[glass.material[k]]
        layers.append((idx, _shade(scene, surface, tiles[idx], shadows, offset)[0], opacity))
        t_min[idx] = np.nextafter(t, np.inf) * (1 + 1e-12)     # past this layer
        active = idx
    for idx, lit, opacity in reversed(layers):                  # farthest layer first
        hdr[idx] = opacity[:, None] * lit + (1 - opacity[:, None]) * hdr[idx]


# --------------------------------------------------------------------------- frame


def _primary_rays(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(H·W, 3) world origins and directions of the rays through the pixel centres, each
    direction of unit length along the view axis and each origin on the plane through the
    camera's position across it, so a hit's ray parameter is its linear view depth. The
    origins are the eye (perspective) or spread over that plane (orthographic)."""
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    ndc = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -1.0, 1.0), axis=-1).reshape(-1, 4)
    view = ndc @ np.linalg.inv(camera.projection_matrix(width / height, (width, height))).T
    view = view[:, :3] / view[:, 3:]            # points on the near plane
    to_world = np.linalg.inv(camera.view_matrix())
    if camera.projection == "orthographic":
        origins = view * np.array([1.0, 1.0, 0.0])
        dirs = np.broadcast_to(np.array([0.0, 0.0, -1.0]), view.shape)
    else:
        origins = np.zeros_like(view)
        dirs = view / -view[:, 2:]              # the camera looks down −z
    return origins @ to_world[:3, :3].T + to_world[:3, 3], dirs @ to_world[:3, :3].T


def _display(hdr: np.ndarray, settings: Settings) -> np.ndarray:
    """Exposure, tone map and sRGB as ``glsl/include/display.glsl`` does, to uint8."""
    x = np.maximum(hdr * settings.exposure, 0.0)
    if settings.tonemap == "reinhard":
        x = x / (1.0 + x)
    elif settings.tonemap == "aces":      # Narkowicz 2016 fit, the shader's constants
        x = np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    return np.round(_srgb_encode(x) * 255.0).astype(np.uint8)


def render_reference(scene: Scene, width: int, height: int, camera: Camera | None = None,
                     settings: Settings | None = None) -> Frame:
    """Render ``scene`` with the exact shading model on the CPU (float64).

    The camera defaults to ``scene.camera`` or ``scene.frame_camera()``; ``settings``
    (default ``Settings()``, with the scene's settings layered under its explicit keys)
    supply only ``exposure`` and ``tonemap`` for ``frame.color``: nothing here is
    approximated. Blended parts are composited per pixel; skin scatters with d'Eon's profile
    (see the module docstring). ``frame.hdr`` is the radiance, ``frame.depth`` the linear view depth
    (inf where no surface lies within [near, far]); ``normal``, ``albedo``, ``instance`` and
    ``semantic`` are those of the nearest opaque or skin surface, as on the GPU, and ``meta``
    the frame's camera and tables.
    """
    start = time.perf_counter()
    for name, value in (("width", width), ("height", height)):   # as Renderer checks them
        if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
            raise ContextError(f"{name}: expected a positive integer, got {value!r}")
    camera = camera or scene.camera or scene.frame_camera()
    settings = (settings or Settings()).layered(scene.settings or {})
    origins, dirs = _primary_rays(camera, width, height)
    hdr = np.tile(np.asarray(scene.background, np.float64), (width * height, 1))
    depth = np.full(width * height, np.inf)
    normal, albedo = np.zeros((width * height, 3)), np.zeros((width * height, 3))
    instance = np.full(width * height, -1, np.int32)

    tris, glass = _Triangles.of(scene), _Triangles.of(scene, blended=True)
    caster = None
    row, col = np.divmod(np.arange(width * height), width)
    tiles = row // _TILE * (width // _TILE + 1) + col // _TILE
    scale = max(t.scale() for t in (tris, glass) if t is not None) if (tris or glass) else 1.0
    if tris is not None:
        caster = _caster(tris.v0, tris.e1, tris.e2, scale)
        k, t, u, v = caster.first_hit(origins, dirs, camera.near, camera.far)
        hit = np.flatnonzero(k >= 0)
        surface = _Surface.at(tris, k[hit], u[hit], v[hit], origins[hit] + t[hit, None] * dirs[hit],
                              origins[hit])
        hdr[hit], diffuse = _shade(scene, surface, tiles[hit], caster, SHADOW_OFFSET * scale)
        depth[hit] = t[hit]
        normal[hit], albedo[hit], instance[hit] = surface.normals, surface.albedo, tris.instance[k[hit]]
        skin = np.array([m.kind == "skin" for m in tris.materials])[tris.material[k[hit]]]
        if skin.any():
            _scatter_skin(hdr, diffuse, surface.points, hit, skin, depth, camera, width, height,
                          settings.sss.width)
    if glass is not None:
        _composite_blended(scene, glass, caster or _NoCaster(), origins, dirs, np.minimum(depth, camera.far),
                           camera.near, tiles, hdr, SHADOW_OFFSET * scale)

    assert np.isfinite(hdr).all(), "rawk.reference produced a non-finite radiance (a bug)"
    hdr = hdr.reshape(height, width, 3)
    stats = {"stages": ["reference"], "cpu_ms": (time.perf_counter() - start) * 1e3,
             "renderer": "rawk.reference (numpy float64)",
             "ray_caster": "embree" if isinstance(caster, _TrimeshCaster) else "numpy"}
    meta = frame_meta(scene, camera, width, height)
    instance = instance.reshape(height, width)
    return Frame(_display(hdr, settings), hdr.astype(np.float32),
                 depth.reshape(height, width).astype(np.float32), stats,
                 normal.reshape(height, width, 3).astype(np.float32),
                 albedo.reshape(height, width, 3).astype(np.float32), instance,
                 semantic_from_instance(instance, meta), meta)
