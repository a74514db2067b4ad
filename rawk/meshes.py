"""Meshes: parts (geometry, material, placement) and model files read with trimesh.

Texture coordinates follow the OpenGL convention (v = 0 at the bottom of the image),
which is what trimesh produces for every format; texture arrays keep the file's row
order (row 0 = top), so a GL upload flips the rows.

Geometry (:mod:`rawk.geometry`) and the built-in shapes (:mod:`rawk.primitives`) are
part of this API too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from trimesh.visual.color import ColorVisuals
from trimesh.visual.texture import TextureVisuals

from rawk.errors import SceneError
from rawk.file_materials import FileMaterials, gltf_source
from rawk.geometry import EmptyMesh, Geometry, vertex_normals
from rawk.mesh_checks import precheck
from rawk.primitives import PRIMITIVES, primitive
from rawk.scene.material import Material
from rawk.scene.values import Invalid, matrix4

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

_GREY = (0.5, 0.5, 0.5)


@dataclass(frozen=True, eq=False)
class Part:
    """One drawable piece of a mesh: geometry, its own material and its model matrix."""

    geometry: Geometry
    material: Material
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if not isinstance(self.geometry, Geometry):
            raise SceneError(f"Part.geometry: expected a Geometry, got "
                             f"{type(self.geometry).__name__}")
        if not isinstance(self.material, Material):
            raise SceneError(f"Part.material: expected a Material, got "
                             f"{type(self.material).__name__}")
        try:
            object.__setattr__(self, "transform", matrix4(self.transform))
        except Invalid as e:
            raise SceneError(f"Part.transform{e.suffix}: {e.what}") from None


# A loaded part before its Material is made: geometry, Material kwargs, transform.
_Entry = tuple[Geometry, dict, np.ndarray]


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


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


def _convert(mesh: trimesh.Trimesh, name: str, srgb_colors: bool,
             materials: FileMaterials) -> tuple[Geometry, dict]:
    """A trimesh mesh's arrays and material, as a Geometry and Material kwargs."""
    positions, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    normals = _file_normals(mesh)
    texcoords = vertex_colors = tangents = None
    material: dict = {"albedo": _GREY, "name": ""}
    visual = mesh.visual
    if isinstance(visual, TextureVisuals):
        uv = visual.uv
        if uv is not None and len(uv) == len(positions):
            texcoords = uv
        material = materials.kwargs(visual.material, name, texcoords is not None)
        vertex_colors = visual.vertex_attributes.get("color")
        tangents = mesh.vertex_attributes.get("_TANGENT")   # a glTF file's (file_materials)
        if tangents is not None and np.shape(tangents) != (len(positions), 4):
            tangents = None
    elif isinstance(visual, ColorVisuals) and visual.kind == "vertex":
        vertex_colors = visual.vertex_colors
    elif isinstance(visual, ColorVisuals) and visual.kind == "face":
        # Give every triangle its own corners so a face colour becomes a vertex colour.
        vertex_colors = np.repeat(visual.face_colors, 3, axis=0)
        if normals is None:  # smooth across the shared vertices, as they were
            normals = vertex_normals(positions, faces)
        positions, normals = positions[faces].reshape(-1, 3), normals[faces].reshape(-1, 3)
        faces = np.arange(len(positions)).reshape(-1, 3)

    colors = None
    if vertex_colors is not None and len(vertex_colors) == len(positions):
        colors = np.asarray(vertex_colors)[:, :3] / 255.0
        if srgb_colors:
            colors = _srgb_to_linear(colors)
    geometry = Geometry.from_arrays(positions, faces, normals=normals, texcoords=texcoords,
                                    colors=colors, name=name, tangents=tangents)
    return geometry, material


def _entries(obj, srgb_colors: bool, materials: FileMaterials) -> list[_Entry]:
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
                converted[id(mesh)] = _convert(mesh, str(key), srgb_colors, materials)
            except EmptyMesh:
                converted[id(mesh)] = None  # one degenerate part must not reject a whole file
        if converted[id(mesh)] is not None:
            geometry, material = converted[id(mesh)]
            entries.append((geometry, material, matrix4(np.asarray(matrix, np.float64))))
    if not entries:
        raise SceneError("has no valid triangles (all are degenerate or have non-finite vertices)")
    return entries


def _parts(entries: list[_Entry]) -> list[Part]:
    # Fresh Materials each time: editing one instance's material must not edit the cache.
    return [Part(g, Material(**m), t) for g, m, t in entries]


def parts_from_trimesh(obj: trimesh.Trimesh | trimesh.Scene) -> list[Part]:
    """Parts of an in-memory trimesh object (its vertex colours taken as sRGB display colours)."""
    try:
        return _parts(_entries(obj, srgb_colors=True, materials=FileMaterials()))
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
        precheck(path, ext, MAX_TRIANGLES)
        try:
            resolver = _Resolver(str(path))
            if ext in (".glb", ".gltf"):   # its JSON too: what trimesh does not keep of it
                source, tree = gltf_source(path, ext)
                loaded = trimesh.load(source, file_type=ext[1:], force="scene", process=False,
                                      resolver=resolver)
            else:
                tree = None
                loaded = trimesh.load(str(path), force="scene", process=False, resolver=resolver)
            # glTF stores linear vertex colours; PLY and OBJ store display (sRGB) colours.
            entries = _entries(loaded, srgb_colors=ext not in (".glb", ".gltf"),
                               materials=FileMaterials(path, tree, resolver))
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


def clear_file_cache() -> None:
    """Forget every model file read so far: the next load of each reads and converts it
    again (a cold load, as a benchmark times it)."""
    _file_cache.clear()
