"""Checks of a mesh file made before trimesh reads it: the glTF version and extensions,
the triangles a header declares, OBJ polygons, and that every glTF image decodes.

Each raises a SceneError whose message follows the file's name.
"""

from __future__ import annotations

import base64
import io
import json
import re
import urllib.parse
from pathlib import Path

from PIL import Image, UnidentifiedImageError

from rawk.errors import SceneError

__all__ = ["OBJ_POLYGON_MAX", "gltf_tree", "precheck"]


def precheck(path: Path, ext: str, max_triangles: int) -> None:
    """Refuse glTF 1.0 and files declaring more than ``max_triangles`` triangles before
    trimesh allocates them."""
    if ext in (".glb", ".gltf"):
        tree = _gltf_header(path, ext)
        triangles = _gltf_triangles(tree)
        _check_gltf_images(path, ext, tree)
    elif ext == ".ply":
        triangles = _ply_faces(path)
    elif ext == ".obj":
        triangles = _obj_faces(path)
    else:
        return  # STL: at most ~10 M triangles fit in rawk.meshes.MAX_FILE_BYTES
    if triangles > max_triangles:
        raise SceneError(f"declares {triangles:,} triangles, more than the limit of "
                         f"{max_triangles:,}")


def gltf_tree(path: Path, ext: str) -> dict:
    """The JSON of a glTF file (``ext`` ".gltf") or of a GLB's JSON chunk (".glb"), checked
    to be glTF 2.0 without Draco; a SceneError otherwise."""
    return _gltf_header(path, ext)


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
