"""Exact ray casting for rawk.reference: first hits of rays with triangles, in float64.

Two casters answer the same question (:class:`Caster`): :class:`BoxCaster`, numpy behind a
bounding-box tree, and :class:`TrimeshCaster`, which lets a trimesh intersector (Embree) find
the triangle and recomputes the hit on it in float64.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
import trimesh

# Barycentric slack of the ray-triangle test: a ray through a shared edge must hit one of
# the two triangles despite rounding (1e-9 of a triangle's size is far below any pixel).
_EDGE_SLACK = 1e-9
_LEAF = 4             # triangles per leaf box of the numpy caster (few: a big triangle
                      # makes its whole leaf a target for every ray)
_FANOUT = 8           # boxes per parent box
BATCH = 1 << 20       # elements per vectorised batch (ray × box, ray × triangle, light × pixel)


def intersect(v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, origins: np.ndarray,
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


class Caster(Protocol):
    def first_hit(self, origins: np.ndarray, dirs: np.ndarray, t_min: np.ndarray | float,
                  t_max: np.ndarray | float) -> tuple[np.ndarray, ...]:
        """(triangle or −1, t, u, v) of each ray's first hit with t in [t_min, t_max)."""


def empty_hits(n: int) -> tuple[np.ndarray, ...]:
    return np.full(n, -1), np.full(n, np.inf), np.zeros(n), np.zeros(n)


class BoxCaster:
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
        step = max(1, BATCH // (_FANOUT * 64))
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
            for s in range(0, len(rays), BATCH):
                r, k = rays[s:s + BATCH], boxes[s:s + BATCH]
                t, u, v, inside = intersect(self.v0[k], self.e1[k], self.e2[k], origins[r],
                                            dirs[r])
                ok = inside & (t >= t_min[r]) & (t < t_max[r])
                found.append(np.stack([r[ok], k[ok], t[ok], u[ok], v[ok]], axis=1))
        tri, t, u, v = empty_hits(n)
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


class TrimeshCaster:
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
        t, u, v, _ = intersect(self.v0[k], self.e1[k], self.e2[k], origins[hit], dirs[hit])
        keep = t < t_max[hit]             # a first hit past the segment's end is no hit
        out = empty_hits(n)
        for array, value in zip(out, (k, t, u, v)):
            array[hit[keep]] = value[keep]
        return out


class NoCaster:
    """Shadow rays of a scene with no opaque triangle: nothing blocks them."""

    def first_hit(self, origins, dirs, t_min, t_max):
        return empty_hits(len(origins))


class CutoutCaster:
    """First hits of ``inner`` that are not holes: a hit where ``hole(k, u, v)`` is true (a
    cut-out material's alpha below its cut-off) is stepped past, a millionth of its ray
    parameter beyond (past Embree's float32 rounding), and the ray cast on from there, up to
    PEEL times (a ray still in holes then hits nothing)."""

    PEEL = 64

    def __init__(self, inner: Caster, hole):
        self.inner, self.hole = inner, hole

    def first_hit(self, origins, dirs, t_min, t_max):
        n = len(origins)
        t_min = np.array(np.broadcast_to(t_min, (n,)), np.float64)
        t_max = np.broadcast_to(t_max, (n,))
        out = empty_hits(n)
        todo = np.arange(n)
        for _ in range(self.PEEL):
            if not len(todo):
                break
            k, t, u, v = self.inner.first_hit(origins[todo], dirs[todo], t_min[todo], t_max[todo])
            hole = np.zeros(len(todo), bool)
            hit = np.flatnonzero(k >= 0)
            hole[hit] = self.hole(k[hit], u[hit], v[hit])
            kept = ~hole
            for array, value in zip(out, (k, t, u, v)):
                array[todo[kept]] = value[kept]
            todo = todo[hole]
            t_min[todo] = np.maximum(t[hole] * (1.0 + 1e-6), np.nextafter(t[hole], np.inf))
        return out
