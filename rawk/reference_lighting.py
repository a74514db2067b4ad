"""The exact lighting and shadow model of rawk.reference (docs/scene-format.md), in float64:
the scene's triangles and lights, the shading inputs where a ray hits a surface, and there
each local light's ellipsoidal attenuation (times a spot's cone factor), N·L and Blinn-Phong
lobe, with shadows by a ray cast to the light's centre; each directional light's N·L and
lobe, with shadows by a ray cast along the light to infinity.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from . import model, reference_materials
from .reference_rays import BATCH, Caster
from .scene import Light, Material, Scene
from .scene.ambient import ambient_light


@dataclass(frozen=True)
class Triangles:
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
    # (T, 3, 3) corner tangents and bitangents (normal matrix applied) of normal-mapped
    # parts with texcoords, None where no part is; `mapped` (T,) says which triangles.
    tangents: np.ndarray | None = None
    bitangents: np.ndarray | None = None
    mapped: np.ndarray | None = None

    @classmethod
    def of(cls, scene: Scene, blended: bool = False) -> Triangles | None:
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
                frames = (g.tangent_frames() if material.normal_map is not None
                          and material.kind != "transparent" else None)
                if frames is None:
                    tangents = bitangents = np.zeros((len(idx), 3, 3))
                else:   # as the geometry pass: all three axes by the normal matrix
                    t = frames[:, :3].astype(np.float64)
                    b = np.cross(g.normals.astype(np.float64), t) * frames[:, 3:4]
                    tangents = (t @ np.linalg.inv(m[:3, :3]))[idx]
                    bitangents = (b @ np.linalg.inv(m[:3, :3]))[idx]
                rows.append((corners, normals, texcoords, colors, facing,
                             np.full(len(idx), len(materials)), np.full(len(idx), instance.id),
                             tangents, bitangents, np.full(len(idx), frames is not None)))
                materials.append(material)
        if not rows:
            return None
        (corners, normals, texcoords, colors, facing, index, ids, tangents, bitangents,
         mapped) = (np.concatenate(c) for c in zip(*rows))
        if not mapped.any():
            tangents = bitangents = mapped = None
        return cls(corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0],
                   normals, texcoords, colors, facing, index, materials, ids.astype(np.int32),
                   tangents, bitangents, mapped)

    def holes(self, k: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Which hits (triangle k at barycentrics u, v) fall in a cut-out's hole."""
        out = np.zeros(len(k), bool)
        w = np.stack([1.0 - u - v, u, v], axis=1)[:, :, None]
        for i, material in enumerate(self.materials):
            if material.alpha_cutoff is None or material.kind == "transparent":
                continue
            sel = np.flatnonzero(self.material[k] == i)
            if len(sel):
                uv = (self.texcoords[k[sel]] * w[sel]).sum(axis=1)
                out[sel] = reference_materials.holes(material, uv)
        return out

    @property
    def cut_out(self) -> bool:
        return any(m.alpha_cutoff is not None and m.kind != "transparent" for m in self.materials)

    def scale(self) -> float:
        """The bounding-box diagonal of all triangles."""
        pts = np.concatenate([self.v0, self.v0 + self.e1, self.v0 + self.e2])
        return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))


@dataclass(frozen=True)
class Lights:
    centre: np.ndarray      # (L, 3)
    to_unit: np.ndarray     # (L, 3, 3) diag(1/r) Rᵀ: world offset → unit-sphere coordinates
    colour: np.ndarray      # (L, 3) colour × intensity
    reach: np.ndarray       # (L,) largest radius: the bounding sphere
    shadows: np.ndarray     # (L,) bool
    cone: np.ndarray        # (L, 2) a spot's (cos inner, cos outer); NaN for other lights

    @classmethod
    def of(cls, lights: tuple[Light, ...]) -> Lights:
        """The local lights (not directional ones) that give any light."""
        lights = [light for light in lights
                  if light.intensity > 0 and any(light.color) and not light.directional]
        radii = np.array([light.radii for light in lights]).reshape(-1, 3)
        rotations = np.array([light.rotation_matrix() for light in lights]).reshape(-1, 3, 3)
        return cls(np.array([light.position for light in lights]).reshape(-1, 3),
                   rotations.transpose(0, 2, 1) / radii[:, :, None],
                   np.array([np.multiply(light.color, light.intensity)
                             for light in lights]).reshape(-1, 3),
                   radii.max(axis=1), np.array([light.shadows for light in lights], bool),
                   np.array([getattr(light, "cone", (np.nan, np.nan))
                             for light in lights], np.float64).reshape(-1, 2))


def cone_factor(u: np.ndarray, d2: np.ndarray, cone: np.ndarray) -> np.ndarray:
    """A spot's smoothstep(cos outer, cos inner, cos θ) at unit-sphere coordinates ``u``
    (the spot's axis is its frame's z, so cos θ = u_z / |u|); 1 at the apex and where
    ``cone`` is NaN (not a spot); equal edges are a hard edge, 1 from cos outer on."""
    inner, outer = cone[:, 0], cone[:, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(d2 > 0, u[:, 2] / np.sqrt(d2), 1.0)
        s = np.clip((cos - outer) / (inner - outer), 0.0, 1.0)
    smooth = np.where(inner > outer, s * s * (3.0 - 2.0 * s), (cos >= outer).astype(np.float64))
    return np.where(np.isnan(outer) | ~(d2 > 0), 1.0, smooth)


# --------------------------------------------------------------------------- shading

@dataclass(frozen=True)
class Surface:
    """The shading inputs at each ray hit (of the primary rays, or of a blended layer)."""

    points: np.ndarray      # (P, 3)
    normals: np.ndarray     # (P, 3) unit, facing the viewer's side of the surface
    views: np.ndarray       # (P, 3) unit, towards the eye
    eye_distance: np.ndarray  # (P,)
    albedo: np.ndarray      # (P, 3)
    specular: np.ndarray    # (P, 3)
    power: np.ndarray       # (P,)
    emission: np.ndarray    # (P, 3) emitted radiance
    occlusion: np.ndarray   # (P,) ambient occlusion factor

    @classmethod
    def at(cls, tris: Triangles, k: np.ndarray, u: np.ndarray, v: np.ndarray,
           points: np.ndarray, eye: np.ndarray) -> Surface:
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

        colors = (tris.colors[k] * w).sum(axis=1)
        albedo, specular = np.empty_like(colors), np.empty_like(colors)
        power, emission, occlusion = np.empty(len(k)), np.zeros_like(colors), np.ones(len(k))
        index = tris.material[k]
        for i, material in enumerate(tris.materials):
            sel = np.flatnonzero(index == i)
            if not len(sel):
                continue
            frame = None, None
            if tris.mapped is not None and tris.mapped[k[sel]].all():
                frame = ((tris.tangents[k[sel]] * w[sel]).sum(axis=1),
                         (tris.bitangents[k[sel]] * w[sel]).sum(axis=1))
            terms = reference_materials.shading(material, (tris.texcoords[k[sel]] * w[sel]).sum(1),
                                                colors[sel], n[sel], *frame)
            albedo[sel], specular[sel], power[sel] = terms["albedo"], terms["specular"], terms["power"]
            emission[sel], occlusion[sel], n[sel] = terms["emission"], terms["occlusion"], terms["normal"]
        # Two-sided, like the G-buffer: seen from its back, a surface shows its back.
        n *= np.where(np.einsum("ij,ij->i", face, views) < 0, -1.0, 1.0)[:, None]
        return cls(points, n, views, eye_distance, albedo, specular, power, emission, occlusion)

    def subset(self, sel: np.ndarray) -> Surface:
        return Surface(*(getattr(self, f.name)[sel] for f in dataclasses.fields(self)))


def light_sums(s: Surface, lights: Lights, caster: Caster,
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
    step = max(1, BATCH // count)
    for start in range(0, len(near), step):
        ids = near[start:start + step]
        # Degenerate radii (NUMERICS A.8) overflow d² to inf or NaN: both fail `d² < 1`.
        with np.errstate(over="ignore", invalid="ignore"):
            offsets = s.points[None] - lights.centre[ids, None]
            u = offsets @ lights.to_unit[ids].transpose(0, 2, 1)    # rows: diag(1/r) Rᵀ (p − c)
            d2 = (u * u).sum(axis=2)
        li, p = np.nonzero(d2 < 1.0)            # only pixels inside each light's ellipsoid
        att = (1.0 - d2[li, p]) ** 2 * cone_factor(u[li, p], d2[li, p], lights.cone[ids[li]])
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


def sun_sums(s: Surface, light: Light, caster: Caster,
             offset: float) -> tuple[np.ndarray, np.ndarray]:
    """A directional light's max(N·L, 0)·Vis·C and its lobe-weighted sum at each point: Att
    = 1, L = −direction, Vis by a ray cast along L to infinity."""
    l = -np.asarray(light.direction, np.float64)
    n_dot_l = s.normals @ l
    weight = np.maximum(n_dot_l, 0.0)
    h = l + s.views
    h_len = np.linalg.norm(h, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n_dot_h = np.where(h_len > 0, np.einsum("ij,ij->i", s.normals, h) / h_len, 0.0)
    lobe = np.maximum(n_dot_h, 0.0) ** s.power
    if light.shadows:
        cast = np.flatnonzero(n_dot_l > 0)
        origins = s.points[cast] + offset * s.normals[cast]
        blocked = caster.first_hit(origins, np.broadcast_to(l, origins.shape), 0.0, np.inf)[0]
        weight[cast[blocked >= 0]] = 0.0
    colour = np.multiply(light.color, light.intensity)
    return weight[:, None] * colour, (weight * lobe)[:, None] * colour


def shade(scene: Scene, s: Surface, tiles: np.ndarray, caster: Caster,
          offset: float) -> tuple[np.ndarray, np.ndarray]:
    """Radiance of the exact model at each surface point, and its diffuse part (what skin
    scatters); local lights are culled per screen tile, directional ones reach every point."""
    lights = Lights.of(scene.lights)
    light_diffuse, light_specular = np.zeros_like(s.points), np.zeros_like(s.points)
    if len(lights.centre):
        order = np.argsort(tiles, kind="stable")
        for sel in np.split(order, np.flatnonzero(np.diff(tiles[order])) + 1):
            light_diffuse[sel], light_specular[sel] = light_sums(s.subset(sel), lights, caster,
                                                                 offset)
    for light in scene.lights:
        if light.directional and light.intensity > 0 and any(light.color) and len(s.points):
            diffuse, specular = sun_sums(s, light, caster, offset)
            light_diffuse += diffuse
            light_specular += specular
    diffuse = light_diffuse * s.albedo
    ambient = ambient_light(scene.ambient, s.normals) * s.albedo * s.occlusion[:, None] + s.emission
    return ambient + diffuse + light_specular * s.specular, diffuse
