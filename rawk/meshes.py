"""GPU-ready triangle geometry: validation, built-in primitives and mesh files (via trimesh).

Texture coordinates follow the OpenGL convention (v = 0 at the bottom of the image),
which is what trimesh produces for every format; texture arrays keep the file's row
order (row 0 = top), so a GL upload flips the rows.
"""

from __future__ import annotations

import base64
import functools
import io
import itertools
import json
import re
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from trimesh.visual.color import ColorVisuals
from trimesh.visual.material import PBRMaterial, SimpleMaterial
from PIL import Image, UnidentifiedImageError
from trimesh.visual.texture import TextureVisuals

from rawk import scene as _scene
from rawk.errors import SceneError

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_TRIANGLES",
    "MESH_FORMATS",
    "PRIMITIVES",
    "Geometry",
    "Part",
    "load_mesh_file",
    "parts_from_trimesh",
    "primitive",
]

MAX_FILE_BYTES = 512 * 2**20
MAX_TRIANGLES = 20_000_000
MESH_FORMATS = (".glb", ".gltf", ".obj", ".ply", ".stl")

_uids = itertools.count(1)
_GREY = (0.5, 0.5, 0.5)


class _EmptyMesh(SceneError):
    """A mesh with no valid triangles (a file may still have other, valid parts)."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


# --------------------------------------------------------------------------- geometry


class Geometry:
    """Immutable triangle arrays ready for GL; build with :meth:`from_arrays`.

    ``positions``/``normals`` float32 (N, 3) (normals unit length), ``texcoords`` float32
    (N, 2) or None, ``colors`` float32 (N, 3) linear RGB or None, ``indices`` uint32 (M, 3)
    with counter-clockwise front faces. ``uid`` is unique per Geometry (GPU-buffer key),
    ``bounds`` is the float64 (2, 3) min/max of the positions.
    """

    positions: np.ndarray
    normals: np.ndarray
    texcoords: np.ndarray | None
    colors: np.ndarray | None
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

    @classmethod
    def from_arrays(cls, positions, indices, normals=None, texcoords=None, colors=None,
                    name: str = "mesh") -> Geometry:
        """Validate and repair mesh arrays.

        Vertices with NaN/Inf are dropped with their triangles, zero-area triangles are
        dropped, unreferenced vertices removed; missing, non-finite or zero normals are
        replaced by area-weighted vertex normals. Indices must be integral and in range.
        """
        label = f"mesh '{name}'"
        pos = _array(positions, 3, "positions", label)
        n = len(pos)
        with np.errstate(over="ignore"):  # float64 beyond float32 range becomes inf: dropped
            pos = pos.astype(np.float32)
        idx = _indices(indices, n, label)
        extra = {key: None if value is None else _array(value, width, key, label, n)
                 for key, value, width in (("normals", normals, 3), ("texcoords", texcoords, 2),
                                           ("colors", colors, (3, 4)))}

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
            raise _EmptyMesh(f"{label} has no valid triangles")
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

        g = object.__new__(cls)
        d = g.__dict__
        d["positions"] = _frozen(pos)
        d["normals"] = _frozen(normals)
        d["texcoords"] = None if texcoords is None else _frozen(texcoords.astype(np.float32))
        d["colors"] = None if colors is None else _frozen(colors.astype(np.float32))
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
        raise _EmptyMesh(f"{label} has no valid triangles")
    if a.dtype.kind == "f":
        bad = ~np.isfinite(a) | (a != np.round(a))
        if bad.any():
            raise SceneError(f"{label}: indices must be integers, got {float(a[bad][0]):g}")
    low, high = a.min(), a.max()
    if low < 0 or high >= n:
        raise SceneError(f"{label}: index {low if low < 0 else high} is out of range "
                         f"for {n} vertices")
    return a.astype(np.int64)


# --------------------------------------------------------------------------- parts


@dataclass(frozen=True, eq=False)
class Part:
    """One drawable piece of a mesh: geometry, its own material and its model matrix."""

    geometry: Geometry
    material: _scene.Material
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if not isinstance(self.geometry, Geometry):
            raise SceneError(f"Part.geometry: expected a Geometry, got "
                             f"{type(self.geometry).__name__}")
        if not isinstance(self.material, _scene.Material):
            raise SceneError(f"Part.material: expected a Material, got "
                             f"{type(self.material).__name__}")
        try:
            object.__setattr__(self, "transform", _scene._matrix4(self.transform))
        except _scene._Invalid as e:
            raise SceneError(f"Part.transform{e.suffix}: {e.what}") from None


# A loaded part before its Material is made: geometry, Material kwargs, transform.
_Entry = tuple[Geometry, dict, np.ndarray]


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _is_placeholder(material: SimpleMaterial) -> bool:
    """trimesh invents a material (a tiny uniform grey image read from no file) for files
    with texture coordinates but none of their own; that is "no material", not a texture."""
    image = material.image
    if image is None or "file_path" in getattr(image, "info", {}):
        return False
    pixels = np.asarray(image).reshape(image.size[0] * image.size[1], -1)
    return len(pixels) <= 4 and len(np.unique(pixels, axis=0)) == 1


class _Resolver(trimesh.resolvers.FilePathResolver):
    """Finds files an MTL or glTF names with Windows separators (``map_Kd .\\tex.jpg``)."""

    def get(self, name: str) -> bytes:
        try:
            return super().get(name)
        except (FileNotFoundError, ValueError):
            return super().get(name.replace("\\", "/"))


def _file_normals(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """The vertex normals the file gave (or trimesh already holds), or None.

    trimesh keeps a file's normals in its cache; asking ``mesh.vertex_normals`` for a mesh
    without them makes trimesh compute them with scipy, which rawk does not depend on:
    without scipy it prints a traceback and falls back to a loop that grows quadratically
    (20 k triangles 3.4 s, 82 k 49 s). Geometry.from_arrays computes area-weighted normals
    with numpy instead, faster than trimesh even with scipy (1.3 M triangles: 0.36 s vs
    1.7 s), so rawk needs no scipy.
    """
    # "in" first hashes the arrays (0.15 s at 1.3 M triangles) to drop normals that an
    # in-memory mesh's later edits made stale.
    if "vertex_normals" not in mesh._cache:
        return None
    return np.asarray(mesh.vertex_normals)


def _vertex_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, NaN where they cancel out or corners are not finite
    (Geometry.from_arrays replaces those)."""
    xyz, corner = _rows(positions), np.array(faces.T, dtype=np.intp)
    c0, c1, c2 = (_at(xyz, i) for i in corner)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        summed = _summed(corner, _cross(_sub(c1, c0), _sub(c2, c0)), len(positions))
        return np.stack(summed, axis=1) / np.sqrt(_dot(summed, summed))[:, None]


def _convert(mesh: trimesh.Trimesh, name: str, srgb_colors: bool) -> tuple[Geometry, dict]:
    """A trimesh mesh's arrays and material, as a Geometry and Material kwargs."""
    positions, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    normals = _file_normals(mesh)
    texcoords = vertex_colors = None
    material: dict = {"albedo": _GREY, "name": ""}
    visual = mesh.visual
    if isinstance(visual, TextureVisuals):
        source, image = visual.material, None
        uv = visual.uv
        if uv is not None and len(uv) == len(positions):
            texcoords = uv
        if isinstance(source, PBRMaterial):
            # glTF's default baseColorFactor is white
            factor = np.full(4, 255) if source.baseColorFactor is None else source.baseColorFactor
            material["albedo"] = tuple(np.asarray(factor[:3]) / 255.0)
            if source.alphaMode == "BLEND":
                material.update(kind="transparent", opacity=float(factor[3]) / 255.0)
            image = source.baseColorTexture
        elif isinstance(source, SimpleMaterial) and not _is_placeholder(source):
            material["albedo"] = tuple(np.asarray(source.diffuse[:3]) / 255.0)
            image = source.image
        if source is not None and isinstance(getattr(source, "name", None), str):
            material["name"] = source.name
        if image is not None and texcoords is not None:
            try:  # trimesh decodes images lazily: a broken one fails only here
                material["texture"] = _scene._texture(image)
            except (_scene._Invalid, OSError, ValueError) as e:
                raise SceneError(f"mesh '{name}': its texture cannot be decoded ({e})") from None
        vertex_colors = visual.vertex_attributes.get("color")
    elif isinstance(visual, ColorVisuals) and visual.kind == "vertex":
        vertex_colors = visual.vertex_colors
    elif isinstance(visual, ColorVisuals) and visual.kind == "face":
        # Give every triangle its own corners so a face colour becomes a vertex colour.
        vertex_colors = np.repeat(visual.face_colors, 3, axis=0)
        if normals is None:  # smooth across the shared vertices, as they were
            normals = _vertex_normals(positions, faces)
        positions, normals = positions[faces].reshape(-1, 3), normals[faces].reshape(-1, 3)
        faces = np.arange(len(positions)).reshape(-1, 3)

    colors = None
    if vertex_colors is not None and len(vertex_colors) == len(positions):
        colors = np.asarray(vertex_colors)[:, :3] / 255.0
        if srgb_colors:
            colors = _srgb_to_linear(colors)
    geometry = Geometry.from_arrays(positions, faces, normals=normals, texcoords=texcoords,
                                    colors=colors, name=name)
    return geometry, material


def _entries(obj, srgb_colors: bool) -> list[_Entry]:
    """Parts of a trimesh Trimesh or Scene (node transforms composed by trimesh)."""
    if isinstance(obj, trimesh.Trimesh):
        nodes = [(np.eye(4), "mesh", obj)]
    elif isinstance(obj, trimesh.Scene):
        nodes = []
        for node in obj.graph.nodes_geometry:
            matrix, key = obj.graph[node]
            nodes.append((matrix, key, obj.geometry[key]))
    else:
        raise SceneError(f"expected a trimesh.Trimesh or trimesh.Scene, got {type(obj).__name__}")
    unique = {id(m): m for _, _, m in nodes if isinstance(m, trimesh.Trimesh) and len(m.faces)}
    if not unique:
        raise SceneError("has no triangles (only points, lines or nothing)")
    triangles = sum(len(m.faces) for m in unique.values())
    if triangles > MAX_TRIANGLES:
        raise SceneError(f"has {triangles:,} triangles, more than the limit of {MAX_TRIANGLES:,}")

    converted: dict[int, tuple[Geometry, dict] | None] = {}  # instanced meshes share a Geometry
    entries = []
    for matrix, key, mesh in nodes:
        if id(mesh) not in unique:
            continue  # points, lines or empty: nothing to shade
        if id(mesh) not in converted:
            try:
                converted[id(mesh)] = _convert(mesh, str(key), srgb_colors)
            except _EmptyMesh:
                converted[id(mesh)] = None  # one degenerate part must not reject a whole file
        if converted[id(mesh)] is not None:
            geometry, material = converted[id(mesh)]
            entries.append((geometry, material, _scene._matrix4(np.asarray(matrix, np.float64))))
    if not entries:
        raise SceneError("has no valid triangles (all are degenerate or have non-finite vertices)")
    return entries


def _parts(entries: list[_Entry]) -> list[Part]:
    # Fresh Materials each time: editing one instance's material must not edit the cache.
    return [Part(g, _scene.Material(**m), t) for g, m, t in entries]


def parts_from_trimesh(obj: trimesh.Trimesh | trimesh.Scene) -> list[Part]:
    """Parts of an in-memory trimesh object (its vertex colours taken as sRGB display colours)."""
    try:
        return _parts(_entries(obj, srgb_colors=True))
    except SceneError as e:
        raise SceneError(f"{type(obj).__name__}: {e}") from None


# --------------------------------------------------------------------------- mesh files

_file_cache: dict[Path, tuple[tuple[int, int], list[_Entry]]] = {}
FILE_CACHE_ENTRIES = 64


def load_mesh_file(path: str | Path) -> list[Part]:
    """Load OBJ, PLY, STL, glTF or GLB with node transforms and the file's own materials.

    The same unchanged file (absolute path, mtime, size) gives the same Geometry objects.
    """
    path = Path(path)
    shown, ext = str(path), path.suffix.lower()
    if ext not in MESH_FORMATS:
        raise SceneError(f"{shown}: unsupported mesh format '{path.suffix}'; expected one of "
                         f"{', '.join(MESH_FORMATS)}")
    try:
        st = path.stat()
    except FileNotFoundError:
        raise SceneError(f"{shown}: no such mesh file (looked for {path.absolute()})") from None
    except OSError as e:
        raise SceneError(f"{shown}: cannot read mesh file ({e.strerror or e})") from None
    if not path.is_file():
        raise SceneError(f"{shown}: expected a mesh file, found a directory or special file")
    if st.st_size > MAX_FILE_BYTES:
        raise SceneError(f"{shown}: mesh file is {st.st_size / 2**20:.0f} MiB, more than the "
                         f"limit of {MAX_FILE_BYTES // 2**20} MiB")
    key, stamp = path.resolve(), (st.st_mtime_ns, st.st_size)
    cached = _file_cache.get(key)
    if cached is not None and cached[0] == stamp:
        _file_cache[key] = _file_cache.pop(key)   # most recently used last
        return _parts(cached[1])
    try:
        _precheck(path, ext)
        try:
            loaded = trimesh.load(str(path), force="scene", process=False, resolver=_Resolver(str(path)))
            # glTF stores linear vertex colours; PLY and OBJ store display (sRGB) colours.
            entries = _entries(loaded, srgb_colors=ext not in (".glb", ".gltf"))
        except SceneError:
            raise
        except Exception as e:  # trimesh raises anything from KeyError to MemoryError
            raise SceneError(f"cannot be loaded ({type(e).__name__}: {e})") from None
    except SceneError as e:
        raise SceneError(f"{shown}: {e}") from None
    _file_cache[key] = (stamp, entries)
    while len(_file_cache) > FILE_CACHE_ENTRIES:   # a batch over thousands of files stays bounded
        _file_cache.pop(next(iter(_file_cache)))
    return _parts(entries)


def _precheck(path: Path, ext: str) -> None:
    """Refuse glTF 1.0 and files declaring too many triangles before trimesh allocates them."""
    if ext in (".glb", ".gltf"):
        tree = _gltf_header(path, ext)
        triangles = _gltf_triangles(tree)
        _check_gltf_images(path, ext, tree)
    elif ext == ".ply":
        triangles = _ply_faces(path)
    elif ext == ".obj":
        triangles = _obj_faces(path)
    else:
        return  # STL: at most ~10 M triangles fit in MAX_FILE_BYTES
    if triangles > MAX_TRIANGLES:
        raise SceneError(f"declares {triangles:,} triangles, more than the limit of "
                         f"{MAX_TRIANGLES:,}")


def _gltf_header(path: Path, ext: str) -> dict:
    with path.open("rb") as f:
        if ext == ".glb":
            head = f.read(20)
            if len(head) < 20 or head[:4] != b"glTF":
                raise SceneError("expected a GLB file (starting with 'glTF'), found other data")
            version = int.from_bytes(head[4:8], "little")
            if version != 2:
                raise SceneError(f"is a glTF {version}.0 binary; only glTF 2.0 is supported "
                                 "(convert it, e.g. with gltf-pipeline or Blender)")
            text = f.read(int.from_bytes(head[12:16], "little"))
        else:
            text = f.read()
    try:
        tree = json.loads(text)
    except (ValueError, RecursionError) as e:
        raise SceneError(f"has an invalid glTF JSON header ({e})") from None
    asset = tree.get("asset") if isinstance(tree, dict) else None
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(tree, dict) or isinstance(tree.get("meshes"), dict) or \
            (version is not None and not str(version).startswith("2")):
        raise SceneError(f"is glTF {version or '1.0'}; only glTF 2.0 is supported "
                         "(convert it, e.g. with gltf-pipeline or Blender)")
    required = tree.get("extensionsRequired")
    if isinstance(required, list) and "KHR_draco_mesh_compression" in required:
        raise SceneError("uses Draco mesh compression (KHR_draco_mesh_compression), which "
                         "cannot be decoded; export it without Draco")
    return tree


def _check_gltf_images(path: Path, ext: str, tree: dict) -> None:
    """Decode every image a glTF file holds or names: trimesh drops one it cannot decode
    with only a log line, so a corrupt texture would render untextured without a word."""
    images = tree.get("images")
    if not isinstance(images, list) or not images:
        return
    def uri_bytes(uri: str) -> bytes:
        if uri.startswith("data:"):
            return base64.b64decode(uri.split(",", 1)[1])
        return (path.parent / urllib.parse.unquote(uri)).read_bytes()

    def view_bytes(index: int) -> bytes:
        view = tree["bufferViews"][index]
        buffer = tree["buffers"][view.get("buffer", 0)]
        offset, length = view.get("byteOffset", 0), view["byteLength"]
        if "uri" in buffer:
            return uri_bytes(buffer["uri"])[offset:offset + length]
        # A GLB's own buffer is its BIN chunk, after the 12-byte header and the JSON chunk
        # (8 bytes of length and type, then the text): read only the image's bytes of it.
        with path.open("rb") as f:
            f.seek(12)
            json_length = int.from_bytes(f.read(4), "little")
            f.seek(20 + json_length + 8 + offset)
            return f.read(length)

    for i, image in enumerate(images):
        label = f"texture image {i}" + (f" ('{image['name']}')" if isinstance(image, dict)
                                         and isinstance(image.get("name"), str) else "")
        try:
            blob = view_bytes(image["bufferView"]) if "bufferView" in image else uri_bytes(image["uri"])
            with Image.open(io.BytesIO(blob)) as img:
                img.load()
        except FileNotFoundError as e:
            raise SceneError(f"its {label} names a file that does not exist "
                             f"({Path(e.filename).name})") from None
        except UnidentifiedImageError:
            raise SceneError(f"its {label} cannot be decoded (no image format Pillow "
                             "reads)") from None
        except Exception as e:  # Pillow, base64 and a malformed tree raise many types
            raise SceneError(f"its {label} cannot be decoded "
                             f"({type(e).__name__}: {str(e) or 'no data'})") from None


def _gltf_triangles(tree: dict) -> int:
    """Triangles the file's meshes declare (each mesh once, however many nodes use it)."""
    try:
        accessors, total = tree.get("accessors", []), 0
        for mesh in tree.get("meshes", []):
            for prim in mesh.get("primitives", []):
                mode = prim.get("mode", 4)
                if mode not in (4, 5, 6):
                    continue  # points and lines
                source = prim["indices"] if "indices" in prim else prim["attributes"]["POSITION"]
                count = int(accessors[source]["count"])
                total += count // 3 if mode == 4 else max(count - 2, 0)
        return total
    except (KeyError, IndexError, TypeError, ValueError, AttributeError):
        return 0  # malformed: trimesh reports it in its own words


def _ply_faces(path: Path) -> int:
    with path.open("rb") as f:
        header = f.read(65536)
    end = header.find(b"end_header")
    for line in header[:end if end >= 0 else None].splitlines():
        words = line.split()
        if len(words) == 3 and words[:2] == [b"element", b"face"] and words[2].isdigit():
            return int(words[2])
    return 0


# An OBJ polygon of more vertices is refused: fanned into triangles it is thousands of
# slivers around one vertex, which the normals and the render gain nothing from.
OBJ_POLYGON_MAX = 4096
_OBJ_LONG_FACE = re.compile(rb"\nf(?:[ \t]+[^\s]+){%d}" % (OBJ_POLYGON_MAX + 1))


def _obj_faces(path: Path) -> int:
    count, tail = 0, b"\n"
    with path.open("rb") as f:
        while chunk := f.read(1 << 24):
            data = tail + chunk
            # The tail's faces were counted with the chunk before.
            count += (data.count(b"\nf ") + data.count(b"\nf\t")
                      - tail.count(b"\nf ") - tail.count(b"\nf\t"))
            if _OBJ_LONG_FACE.search(data):
                raise SceneError(f"has a polygon of more than {OBJ_POLYGON_MAX:,} vertices; "
                                 "expected at most that many (split it into smaller faces)")
            tail = data[-(1 << 20):]  # a long face may straddle two chunks
    return count


# --------------------------------------------------------------------------- primitives

# Parameters of each primitive, as the scene file spells them.
PRIMITIVES: dict[str, tuple[str, ...]] = {
    "plane": ("size",),
    "box": ("extents",),
    "sphere": ("radius", "segments"),
    "cylinder": ("radius", "height", "segments"),
    "capsule": ("radius", "height", "segments"),
}
_DEFAULTS = {"size": (1.0, 1.0), "extents": (1.0, 1.0, 1.0), "radius": 0.5, "height": 1.0}
_SEGMENTS = {"sphere": 40, "cylinder": 48, "capsule": 40}


@functools.cache
def primitive_fields() -> dict[str, "_scene._Field"]:
    """Each primitive parameter's validator and documentation (built on first use, as
    rawk.scene imports this module); docs/scene-format.md is generated from them."""
    # Vertices are float32 on the GPU: a larger size would leave no finite vertex.
    size = _scene._number(0.0, _scene.FLOAT32_MAX, lo_open=True)
    field = _scene._Field
    return {
        "size": field(_scene._vector(2, size), "[x, z] side lengths of the plane, which lies "
                      "in y = 0 facing +y.", "m"),
        "extents": field(_scene._vector(3, size), "[x, y, z] side lengths of the box.", "m"),
        "radius": field(size, "Radius (of the sphere, or of the cylinder or capsule around "
                        "the y axis).", "m"),
        "height": field(size, "Length along y, end to end (a capsule's includes its two "
                        "hemispheres, so it is at least 2 × radius).", "m"),
        "segments": field(_scene._integer(3, 1024), "Facets around the y axis (a sphere has "
                          "half as many rings)."),
    }


def primitive(kind: str, **params) -> Geometry:
    """A built-in shape centred at the origin (plane in y = 0; cylinder and capsule along y).

    plane: ``size`` [x, z] (default [1, 1]); box: ``extents`` [x, y, z] (default [1, 1, 1]);
    sphere: ``radius`` (0.5); cylinder, capsule: ``radius`` (0.5), ``height`` (1, end to end);
    sphere, cylinder, capsule: ``segments`` around the axis (3..1024). Same parameters give
    the same Geometry.
    """
    if kind not in PRIMITIVES:
        raise SceneError(f"unknown primitive {kind!r}{_scene._suggest(kind, PRIMITIVES)}; "
                         f"expected one of {', '.join(PRIMITIVES)}")
    for name in params:
        if name not in PRIMITIVES[kind]:
            raise SceneError(f"{kind}: unknown parameter {name!r}"
                             f"{_scene._suggest(name, PRIMITIVES[kind])}; expected one of "
                             f"{', '.join(PRIMITIVES[kind])}")
    checks = primitive_fields()
    values = {}
    for name in PRIMITIVES[kind]:
        value = params.get(name, _SEGMENTS[kind] if name == "segments" else _DEFAULTS.get(name))
        try:
            values[name] = checks[name](value)
        except _scene._Invalid as e:
            raise _scene.FieldError(kind, name, e.what, e.suffix) from None
    if kind == "capsule" and values["height"] < 2.0 * values["radius"]:
        raise _scene.FieldError(kind, "height", f"expected a number >= 2 * radius "
                                f"({2.0 * values['radius']:g}; height is end to end), "
                                f"got {values['height']:g}")
    return _build(kind, tuple(values.items()))


@functools.lru_cache(maxsize=256)  # Geometry is immutable, so equal primitives can share
def _build(kind: str, items: tuple) -> Geometry:
    p = dict(items)
    if kind == "plane":
        return _plane(*p["size"])
    if kind == "box":
        return _box(*p["extents"])
    r, segments = p["radius"], p["segments"]
    if kind == "sphere":
        theta = np.linspace(0.0, np.pi, max(2, segments // 2) + 1)
        profile = np.stack([r * np.sin(theta), r * np.cos(theta), np.sin(theta), np.cos(theta),
                            1.0 - theta / np.pi], axis=1)
        return _from_parts("sphere", [_revolve(profile, segments)])
    h = p["height"] / 2.0
    if kind == "cylinder":
        side = _revolve(np.array([[r, h, 1, 0, 1], [r, -h, 1, 0, 0]], float), segments)
        top = _revolve(np.array([[0, h, 0, 1, 0], [r, h, 0, 1, 0]], float), segments, cap=(r, 1))
        bottom = _revolve(np.array([[r, -h, 0, -1, 0], [0, -h, 0, -1, 0]], float), segments,
                          cap=(r, -1))
        return _from_parts("cylinder", [side, top, bottom])
    # capsule: two hemispheres whose equators are joined by the straight side
    theta = np.linspace(0.0, np.pi / 2.0, max(2, segments // 4) + 1)
    top = np.stack([r * np.sin(theta), h - r + r * np.cos(theta), np.sin(theta), np.cos(theta)], 1)
    bottom = top[::-1] * (1, -1, 1, -1)
    profile = np.concatenate([top, bottom])
    profile = np.column_stack([profile, (profile[:, 1] + h) / (2.0 * h)])
    return _from_parts("capsule", [_revolve(profile, segments)])


def _revolve(profile: np.ndarray, segments: int, cap: tuple[float, int] | None = None):
    """Surface of revolution about y of profile rows (rho, y, n_rho, n_y, v), listed
    top to bottom along the outline so that faces wind counter-clockwise outside.
    Caps get planar texcoords instead of (angle, v)."""
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    s, c = np.sin(phi), np.cos(phi)
    rho = np.where(np.abs(profile[:, :1]) < 1e-12, 0.0, profile[:, :1])  # exact poles
    ones = np.ones_like(phi)
    pos = np.stack([rho * s, profile[:, 1:2] * ones, rho * c], axis=-1).reshape(-1, 3)
    nrm = np.stack([profile[:, 2:3] * s, profile[:, 3:4] * ones, profile[:, 2:3] * c],
                   axis=-1).reshape(-1, 3)
    if cap is None:
        uv = np.stack([np.broadcast_to(phi / (2.0 * np.pi), (len(profile), len(phi))),
                       np.broadcast_to(profile[:, 4:5], (len(profile), len(phi)))],
                      axis=-1).reshape(-1, 2)
    else:
        radius, side = cap
        uv = np.stack([pos[:, 0] / (2 * radius) + 0.5, -side * pos[:, 2] / (2 * radius) + 0.5], 1)
    cols = segments + 1
    i, j = np.meshgrid(np.arange(len(profile) - 1), np.arange(segments), indexing="ij")
    a = (i * cols + j).ravel()
    b, d = a + cols, a + 1
    tris = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, d], 1)])
    return pos, nrm, uv, tris


def _from_parts(name: str, pieces) -> Geometry:
    offset, tris = 0, []
    for pos, _, _, t in pieces:
        tris.append(t + offset)
        offset += len(pos)
    return Geometry.from_arrays(np.concatenate([p[0] for p in pieces]), np.concatenate(tris),
                                normals=np.concatenate([p[1] for p in pieces]),
                                texcoords=np.concatenate([p[2] for p in pieces]), name=name)


def _plane(sx: float, sz: float) -> Geometry:
    x, z = sx / 2.0, sz / 2.0
    pos = np.array([[-x, 0, z], [x, 0, z], [x, 0, -z], [-x, 0, -z]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)  # v = 1 at the far (−z) edge
    return Geometry.from_arrays(pos, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 1, 0], (4, 1)),
                                texcoords=uv, name="plane")


# Per face: outward normal n and in-face axes u, v with u × v = n (so quads wind CCW).
_BOX_FACES = [
    ((1, 0, 0), (0, 0, -1), (0, 1, 0)), ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
    ((0, 1, 0), (1, 0, 0), (0, 0, -1)), ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((0, 0, -1), (-1, 0, 0), (0, 1, 0)),
]


def _box(ex: float, ey: float, ez: float) -> Geometry:
    half = np.array([ex, ey, ez]) / 2.0
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    pos, nrm, uv, tris = [], [], [], []
    for k, (n, u, v) in enumerate(_BOX_FACES):
        n, u, v = (np.array(a, float) for a in (n, u, v))
        pos.append((n + corners[:, :1] * u + corners[:, 1:] * v) * half)
        nrm.append(np.tile(n, (4, 1)))
        uv.append((corners + 1.0) / 2.0)
        tris += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    return Geometry.from_arrays(np.concatenate(pos), tris, normals=np.concatenate(nrm),
                                texcoords=np.concatenate(uv), name="box")
