"""GPU-ready triangle geometry: validation and repair, vertex normals, the closed check.

Texture coordinates follow the OpenGL convention (v = 0 at the bottom of the image).
"""

from __future__ import annotations

import itertools

import numpy as np

from rawk.errors import SceneError

__all__ = ["EmptyMesh", "Geometry", "uv_tangents", "vertex_normals"]

_uids = itertools.count(1)


class EmptyMesh(SceneError):
    """A mesh with no valid triangles (a file may still have other, valid parts)."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


class Geometry:
    """Immutable triangle arrays ready for GL; build with :meth:`from_arrays`.

    ``positions``/``normals`` float32 (N, 3) (normals unit length), ``texcoords`` float32
    (N, 2) or None, ``colors`` float32 (N, 3) linear RGB or None, ``tangents`` float32
    (N, 4) or None (a file's: unit xyz along increasing u, w = ±1 the handedness, the
    bitangent being w · normal × tangent), ``indices`` uint32 (M, 3) with counter-clockwise
    front faces. ``uid`` is unique per Geometry (GPU-buffer key), ``bounds`` is the float64
    (2, 3) min/max of the positions.
    """

    positions: np.ndarray
    normals: np.ndarray
    texcoords: np.ndarray | None
    colors: np.ndarray | None
    tangents: np.ndarray | None
    indices: np.ndarray
    uid: int
    name: str
    bounds: np.ndarray

    def __init__(self, *args, **kwargs):
        raise TypeError("use Geometry.from_arrays(...) to build a validated Geometry")

    def __setattr__(self, name, value):
        raise AttributeError("Geometry is immutable")

    def __repr__(self) -> str:
        return (f"Geometry(name={self.name!r}, uid={self.uid}, vertices={len(self.positions)}, "
                f"triangles={len(self.indices)})")

    @property
    def closed(self) -> bool:
        """Watertight with every triangle wound counter-clockwise seen from outside (vertices
        merged by position): from any eye outside it, its back faces are hidden by its front
        faces, so the geometry pass may cull them. Computed once."""
        closed = self.__dict__.get("_closed")
        if closed is None:
            closed = _is_closed(self.positions, self.indices)
            object.__setattr__(self, "_closed", closed)
        return closed

    def tangent_frames(self) -> np.ndarray | None:
        """float32 (N, 4) tangents for normal mapping: the file's, else :func:`uv_tangents`
        of the texcoords (computed once); None without texcoords."""
        if self.tangents is not None or self.texcoords is None:
            return self.tangents
        frames = self.__dict__.get("_tangents")
        if frames is None:
            frames = _frozen(uv_tangents(self.positions, self.normals, self.texcoords,
                                         self.indices).astype(np.float32))
            object.__setattr__(self, "_tangents", frames)
        return frames

    @classmethod
    def from_arrays(cls, positions, indices, normals=None, texcoords=None, colors=None,
                    name: str = "mesh", tangents=None) -> Geometry:
        """Validate and repair mesh arrays.

        Vertices with NaN/Inf are dropped with their triangles, zero-area triangles are
        dropped, unreferenced vertices removed; missing, non-finite or zero normals are
        replaced by area-weighted vertex normals. Indices must be integral and in range.
        Tangents (N, 4) are kept only with texcoords and only if every one is finite with a
        non-zero xyz (else they are generated from the texcoords when needed).
        """
        label = f"mesh '{name}'"
        pos = _array(positions, 3, "positions", label)
        n = len(pos)
        with np.errstate(over="ignore"):  # float64 beyond float32 range becomes inf: dropped
            pos = pos.astype(np.float32)
        idx = _indices(indices, n, label)
        extra = {key: None if value is None else _array(value, width, key, label, n)
                 for key, value, width in (("normals", normals, 3), ("texcoords", texcoords, 2),
                                           ("colors", colors, (3, 4)), ("tangents", tangents, 4))}

        # Keep triangles whose corners are finite and that have area at float32 precision.
        xyz = _rows(pos)
        finite = np.isfinite(xyz[0]) & np.isfinite(xyz[1]) & np.isfinite(xyz[2])
        corner = np.array(idx.T, dtype=np.intp)
        c0, c1, c2 = (_at(xyz, i) for i in corner)
        with np.errstate(invalid="ignore", over="ignore"):
            e01, e12, e20 = _sub(c1, c0), _sub(c2, c1), _sub(c0, c2)
            cross = _cross(e01, _sub(c2, c0))
            twice_area = np.sqrt(_dot(cross, cross))
            longest = np.maximum(np.maximum(_dot(e01, e01), _dot(e12, e12)), _dot(e20, e20))
            keep = finite[corner[0]] & finite[corner[1]] & finite[corner[2]] & \
                (twice_area > 1e-10 * longest)
        del c0, c1, c2, e01, e12, e20
        if not keep.any():
            raise EmptyMesh(f"{label} has no valid triangles")
        if not keep.all():
            idx, twice_area = idx[keep], twice_area[keep]
            cross = tuple(c[keep] for c in cross)

        used = np.zeros(n, dtype=bool)
        used[idx] = True
        if not used.all():
            idx = (np.cumsum(used) - 1)[idx]
            pos = pos[used]
        m = len(pos)

        normals = np.empty((m, 3), dtype=np.float32)
        ok = None
        if extra["normals"] is not None:
            given = _rows(extra["normals"] if m == n else extra["normals"][used])
            with np.errstate(invalid="ignore", over="ignore"):
                glen = np.sqrt(_dot(given, given))
                ok = np.isfinite(glen) & (glen > 1e-12)
                for k in range(3):
                    normals[:, k] = np.where(ok, given[k] / np.where(ok, glen, 1.0), 0.0)
        if ok is None or not ok.all():
            # Area-weighted vertex normals: |cross| is twice the triangle's area.
            summed = _summed(np.array(idx.T, dtype=np.intp), cross, m)
            length = np.sqrt(_dot(summed, summed))
            cancelled = length == 0
            if cancelled.any():
                # Where adjacent faces cancel out, take any one adjacent face's normal.
                face = np.empty(m, dtype=np.int64)
                face[idx.ravel()] = np.repeat(np.arange(len(idx)), 3)
                face = face[cancelled]
                for s, c in zip(summed, cross):
                    s[cancelled] = c[face]
                length[cancelled] = twice_area[face]
            for k in range(3):
                smooth = summed[k] / length
                normals[:, k] = smooth if ok is None else np.where(ok, normals[:, k], smooth)

        texcoords = extra["texcoords"]
        if texcoords is not None:
            texcoords = np.nan_to_num(texcoords[used], nan=0.0, posinf=0.0, neginf=0.0)
        colors = extra["colors"]
        if colors is not None:
            colors = np.clip(np.nan_to_num(colors[used, :3], nan=0.0, posinf=0.0, neginf=0.0),
                             0.0, None)

        tangents = extra["tangents"]
        if tangents is not None:
            tangents = _file_tangents(tangents[used], texcoords is not None)

        g = object.__new__(cls)
        d = g.__dict__
        d["positions"] = _frozen(pos)
        d["normals"] = _frozen(normals)
        d["texcoords"] = None if texcoords is None else _frozen(texcoords.astype(np.float32))
        d["colors"] = None if colors is None else _frozen(colors.astype(np.float32))
        d["tangents"] = None if tangents is None else _frozen(tangents)
        d["indices"] = _frozen(idx.astype(np.uint32))
        d["uid"] = next(_uids)
        d["name"] = str(name)
        d["bounds"] = _frozen(np.array([[c.min() for c in pos.T], [c.max() for c in pos.T]],
                                       dtype=np.float64))
        return g


# Vectors of many points as (x, y, z) tuples of 1-D arrays: numpy gathers 1-D arrays
# several times faster than rows of an (N, 3) array (1.3 M triangles: 5 ms vs 70 ms a corner).
Rows = tuple[np.ndarray, np.ndarray, np.ndarray]


def _rows(a: np.ndarray) -> Rows:
    """The columns of an (N, 3) array as contiguous float64 arrays."""
    return tuple(np.array(a.T, dtype=np.float64, order="C"))


def _at(v: Rows, i: np.ndarray) -> Rows:
    return v[0][i], v[1][i], v[2][i]


def _sub(u: Rows, v: Rows) -> Rows:
    return u[0] - v[0], u[1] - v[1], u[2] - v[2]


def _cross(u: Rows, v: Rows) -> Rows:
    return u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]


def _dot(u: Rows, v: Rows) -> np.ndarray:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _summed(corner: np.ndarray, face: Rows, m: int) -> Rows:
    """Per-vertex sums of one vector per face, over the corners (3, M) of the faces."""
    return tuple(sum(np.bincount(i, weights=f, minlength=m) for i in corner) for f in face)


def vertex_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, NaN where they cancel out or corners are not finite
    (Geometry.from_arrays replaces those)."""
    xyz, corner = _rows(positions), np.array(faces.T, dtype=np.intp)
    c0, c1, c2 = (_at(xyz, i) for i in corner)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        summed = _summed(corner, _cross(_sub(c1, c0), _sub(c2, c0)), len(positions))
        return np.stack(summed, axis=1) / np.sqrt(_dot(summed, summed))[:, None]


def _file_tangents(tangents: np.ndarray, textured: bool) -> np.ndarray | None:
    """A file's tangents as unit xyz and w = ±1, or None when unusable."""
    t = np.asarray(tangents, np.float64)
    length = np.linalg.norm(t[:, :3], axis=1)
    if not textured or not (np.isfinite(t).all() and (length > 1e-12).all()):
        return None
    w = np.where(t[:, 3] < 0.0, -1.0, 1.0)
    return np.column_stack([t[:, :3] / length[:, None], w]).astype(np.float32)


def uv_tangents(positions: np.ndarray, normals: np.ndarray, texcoords: np.ndarray,
                indices: np.ndarray) -> np.ndarray:
    """Per-vertex tangents (N, 4) from the texcoords, MikkTSpace-like: each triangle's
    dP/du and dP/dv (weighted by the triangle's area in uv, the sign of its uv winding kept)
    summed over the vertex's triangles, the u direction made orthogonal to the normal and
    unit, w = sign((n × t) · dP/dv): -1 where the uvs are mirrored. Where the uvs give no
    direction, any unit vector orthogonal to the normal, w = 1."""
    p = np.asarray(positions, np.float64)
    n = np.asarray(normals, np.float64)
    uv = np.asarray(texcoords, np.float64)
    idx = np.asarray(indices, np.int64)
    e1, e2 = p[idx[:, 1]] - p[idx[:, 0]], p[idx[:, 2]] - p[idx[:, 0]]
    d1, d2 = uv[idx[:, 1]] - uv[idx[:, 0]], uv[idx[:, 2]] - uv[idx[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    sign = np.where(det < 0.0, -1.0, 1.0)[:, None]
    # dP/du and dP/dv times |det|: triangles count by their uv area.
    tu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * sign
    tv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * sign
    t_sum, b_sum = np.zeros_like(p), np.zeros_like(p)
    for k in range(3):
        np.add.at(t_sum, idx[:, k], tu)
        np.add.at(b_sum, idx[:, k], tv)
    t = t_sum - n * np.einsum("ij,ij->i", t_sum, n)[:, None]
    length = np.linalg.norm(t, axis=1)
    bad = length <= 1e-12 * np.maximum(np.linalg.norm(t_sum, axis=1), 1e-300)
    bad |= length == 0.0
    if bad.any():  # any direction orthogonal to the normal
        axis = np.where(np.abs(n[bad, 0:1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        t[bad] = axis - n[bad] * np.einsum("ij,ij->i", axis, n[bad])[:, None]
        length[bad] = np.linalg.norm(t[bad], axis=1)
    t /= length[:, None]
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), b_sum) < 0.0, -1.0, 1.0)
    w[bad] = 1.0
    return np.column_stack([t, w])


def _is_closed(positions: np.ndarray, indices: np.ndarray) -> bool:
    # Merge vertices that coincide to 1e-6 of the mesh's size (a UV sphere's seam is
    # sin(2 pi) ~ 1e-16 off, not 0): 20 bits a coordinate, one int64 key a vertex.
    xyz = _rows(positions)
    lo = [c.min() for c in xyz]
    step = 1e-6 * max(max(c.max() - low for c, low in zip(xyz, lo)), 1e-30)
    qx, qy, qz = (np.round((c - low) / step).astype(np.int64) for c, low in zip(xyz, lo))
    merged, ids = np.unique((qx << 42) | (qy << 21) | qz, return_inverse=True)
    indices = np.array(indices.T, dtype=np.intp)                   # (3, M): corner k of each
    corner = ids.reshape(-1)[indices]
    if ((corner[0] == corner[1]) | (corner[1] == corner[2]) | (corner[2] == corner[0])).any():
        return False
    n = len(merged)
    a = corner.ravel()                                       # edges v0v1, v1v2, v2v0
    b = np.concatenate((corner[1], corner[2], corner[0]))
    # Each directed edge once, and its reverse once (manifold, closed, consistently wound):
    # the edges going up (a < b) are distinct and are those going down, reversed.
    up = a < b
    rising, falling = np.sort(a[up] * n + b[up]), np.sort(b[~up] * n + a[~up])
    if not np.array_equal(rising, falling) or (rising[1:] == rising[:-1]).any():
        return False
    # Wound outwards, not inside-out: the signed volume of every connected piece is > 0.
    c0, c1, c2 = (_at(xyz, i) for i in indices)
    volumes = _dot(c0, _cross(c1, c2))
    piece = _components(n, a[up], b[up])[corner[0]]
    faces = np.bincount(piece, minlength=n)
    return bool((np.bincount(piece, weights=volumes, minlength=n)[faces > 0] > 0).all())


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected-component label (its smallest vertex) of each of n vertices joined by
    edges a-b: each tree root hooks under the smallest root an edge joins it to, every
    vertex jumps to its root, and the edges between two trees go on to the next round."""
    parent = np.arange(n)
    low, high = np.minimum(a, b), np.maximum(a, b)
    while len(low):
        np.minimum.at(parent, high, low)       # always to a smaller root: no cycles
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped
        low, high = parent[low], parent[high]
        apart = low != high
        low, high = low[apart], high[apart]
        low, high = np.minimum(low, high), np.maximum(low, high)
    return parent


def _array(value, width, what: str, label: str, rows: int | None = None) -> np.ndarray:
    """A numeric (rows, width) array; width may be a tuple of allowed widths."""
    widths = width if isinstance(width, tuple) else (width,)
    shape = f"(N, {' or '.join(map(str, widths))})"
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise SceneError(f"{label}: {what} must be a numeric {shape} array ({e})") from None
    if a.dtype.kind not in "iuf" or a.ndim != 2 or a.shape[1] not in widths:
        raise SceneError(f"{label}: {what} must be a numeric {shape} array, got shape "
                         f"{a.shape} of {a.dtype}")
    if rows is not None and len(a) != rows:
        raise SceneError(f"{label}: {what} has {len(a)} rows, expected one per vertex ({rows})")
    return a


def _indices(value, n: int, label: str) -> np.ndarray:
    try:
        a = np.asarray(value)
    except (ValueError, TypeError) as e:
        raise SceneError(f"{label}: indices must be an integer (M, 3) array ({e})") from None
    if a.ndim == 1 and a.size % 3 == 0:
        a = a.reshape(-1, 3)
    if a.dtype.kind not in "iuf" or a.ndim != 2 or a.shape[1] != 3:
        raise SceneError(f"{label}: indices must be an integer (M, 3) array, got shape "
                         f"{a.shape} of {a.dtype}")
    if a.size == 0:
        raise EmptyMesh(f"{label} has no valid triangles")
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (a != np.round(a))
        if bad.any():
            raise SceneError(f"{label}: indices must be integers, got {float(a[bad][0]):g}")
    low, high = a.min(), a.max()
    if low < 0 or high >= n:
        raise SceneError(f"{label}: index {low if low < 0 else high} is out of range "
                         f"for {n} vertices")
    return a.astype(np.int64)
