"""The materials model files bring, as :class:`rawk.Material` keyword arguments.

glTF 2.0: the core metallic-roughness material (base colour factor and texture, metallic and
roughness factors and their texture), ``normalTexture`` with its ``scale``,
``occlusionTexture`` with its ``strength``, ``emissiveFactor`` and ``emissiveTexture`` (with
``KHR_materials_emissive_strength``), ``alphaMode`` (``BLEND``: transparent, ``MASK``: a
cut-out at ``alphaCutoff``), ``doubleSided`` and ``KHR_texture_transform``; the values are
read from the file's JSON (trimesh keeps neither the texture infos' scale, strength,
texCoord and extensions nor the TANGENT attribute), the images from trimesh's decoding.
Every texture is read through TEXCOORD_0 (the only set trimesh loads): a texture info that
names another set gets one warning naming the file. Each texture's sampler is its
``samplers`` entry: ``wrapS``/``wrapT`` (REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT; default
REPEAT), ``magFilter`` and the within-level filter of ``minFilter`` (NEAREST or LINEAR;
mipmaps are always blended linearly); a value glTF does not define gets one warning naming
the file and reads as REPEAT / LINEAR.

OBJ/MTL (what trimesh's MTL reader keeps): ``Kd``/``map_Kd`` as before, ``Ks`` the specular
colour, ``Ns`` the specular power, ``map_Ks`` a specular colour map, ``norm`` a tangent-space
normal map, ``map_Bump``/``bump`` a normal map when it is colour or else a height map made
into one (``-bm`` its factor), ``d`` (or 1 - ``Tr``) below 1 a transparent material with that
opacity. Texture options other than ``-bm`` are ignored.
"""
from __future__ import annotations

import io
import json
import math
import warnings
from pathlib import Path

import numpy as np
from PIL import Image
from trimesh.visual.material import PBRMaterial, SimpleMaterial

from .errors import RawkWarning, SceneError
from .scene.values import Invalid, texture

__all__ = ["FileMaterials", "gltf_source"]

_TAG = "\x1frawk-material:"    # appended to each glTF material's name: its index in the JSON
_GREY = (0.5, 0.5, 0.5)
# glTF's sampler enums (GL's) as rawk's Sampler values; minFilter by its within-level filter.
_WRAPS = {10497: "repeat", 33071: "clamp_to_edge", 33648: "mirrored_repeat"}
_MAG = {9728: "nearest", 9729: "linear"}
_MIN = {9728: "nearest", 9984: "nearest", 9986: "nearest", 9729: "linear", 9985: "linear", 9987: "linear"}
_SAMPLER_KEYS = (("wrapS", "wrap_s", _WRAPS), ("wrapT", "wrap_t", _WRAPS),
                 ("magFilter", "mag", _MAG), ("minFilter", "min", _MIN))


def _chunks(data: bytes) -> tuple[dict, int]:
    """A GLB's JSON and where its chunks after the JSON one start."""
    length = int.from_bytes(data[12:16], "little")
    return json.loads(data[20:20 + length]), 20 + length


def gltf_source(path: Path, ext: str) -> tuple[io.BytesIO | str, dict]:
    """The glTF file as trimesh should read it, and its JSON: each material's name gets its
    index appended (so a part's material is found in the JSON) and each primitive's TANGENT
    becomes _TANGENT (a custom attribute, which trimesh keeps). A file with neither is
    read as it is (its path)."""
    data = path.read_bytes()
    view = memoryview(data)
    tree, rest = _chunks(data) if ext == ".glb" else (json.loads(data), None)
    if not isinstance(tree, dict):
        return str(path), {}
    edited, changed = json.loads(json.dumps(tree)), False
    for i, material in enumerate(edited.get("materials") or []):
        if isinstance(material, dict):
            material["name"] = f"{material.get('name', '')}{_TAG}{i}"
            changed = True
    for mesh in edited.get("meshes") or []:
        for prim in mesh.get("primitives", []) if isinstance(mesh, dict) else []:
            attributes = prim.get("attributes") if isinstance(prim, dict) else None
            if isinstance(attributes, dict) and "TANGENT" in attributes:
                attributes["_TANGENT"] = attributes.pop("TANGENT")
                changed = True
    if not changed:
        return str(path), tree
    text = json.dumps(edited).encode()
    if ext != ".glb":
        return io.BytesIO(text), tree
    text += b" " * (-len(text) % 4)
    size = 12 + 8 + len(text) + len(view) - rest
    return io.BytesIO(b"".join([b"glTF", (2).to_bytes(4, "little"), size.to_bytes(4, "little"),
                                len(text).to_bytes(4, "little"), b"JSON", text, view[rest:]])), tree


def _dict(value) -> dict:
    """A JSON object, or {} for anything else (a malformed file's value is ignored)."""
    return value if isinstance(value, dict) else {}


def _floats(value, default: tuple) -> list[float]:
    """A JSON list of len(default) finite numbers, or ``default``."""
    if not isinstance(value, list) or len(value) != len(default):
        return list(default)
    numbers = [_number(x) for x in value]
    return list(default) if None in numbers else numbers


def _texture_transform(info: dict) -> tuple | None:
    """KHR_texture_transform of a texture info as rawk's 2x3 uv matrix (v up), or None.

    In glTF's uv space (v down) uv' = R S uv + offset, R turning the image clockwise on
    screen by ``rotation`` ([[c, s], [-s, c]], as TextureTransformTest's markers show); in
    rawk's (v up) that is F (R S uv + offset) with F: v -> 1 - v on both sides."""
    ext = _dict(info.get("extensions")).get("KHR_texture_transform")
    if not isinstance(ext, dict):
        return None
    (ox, oy), (sx, sy) = _floats(ext.get("offset"), (0.0, 0.0)), _floats(ext.get("scale"), (1.0, 1.0))
    rotation = _number(ext.get("rotation")) or 0.0
    c, s = math.cos(rotation), math.sin(rotation)
    gltf = np.array([[c * sx, s * sy, ox], [-s * sx, c * sy, oy], [0.0, 0.0, 1.0]])
    flip = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, 1.0]])
    return tuple((flip @ gltf @ flip)[:2].reshape(-1))


class FileMaterials:
    """Material kwargs of one model file's (or in-memory object's) trimesh materials; images
    used by several materials become one texture array."""

    def __init__(self, path: Path | None = None, tree: dict | None = None, resolver=None):
        self.path, self.tree, self.resolver = path, tree, resolver
        self._images: dict[int, tuple[object, np.ndarray]] = {}
        self._warned: set[str] = set()

    def _warn(self, topic: str, what: str, depth: int = 0) -> None:
        """One warning per file and topic: a file repeating a problem says it once. It points
        at the caller of :meth:`kwargs`, from a method ``depth`` calls below ``_pbr``/``_mtl``."""
        if topic not in self._warned:
            self._warned.add(topic)
            warnings.warn(f"{self.path}: {what}", RawkWarning, stacklevel=4 + depth)

    def _sampler(self, info: dict, label: str, attr: str) -> dict:
        """The Sampler fields (a dict; {} for the default) of a texture info's sampler."""
        textures, samplers = self.tree.get("textures"), self.tree.get("samplers")
        index = info.get("index")
        entry = textures[index] if (isinstance(textures, list) and isinstance(index, int)
                                    and 0 <= index < len(textures)) else None
        ref = _dict(entry).get("sampler")
        if ref is None:
            return {}
        valid = isinstance(samplers, list) and isinstance(ref, int) and 0 <= ref < len(samplers)
        spec = _dict(samplers[ref]) if valid else {}
        out, bad = {}, [] if valid else [f"sampler index {ref!r}"]
        for key, field, table in _SAMPLER_KEYS:
            value = spec.get(key)
            name = table.get(value) if type(value) is int else None
            if name is not None:
                out[field] = name
            elif value is not None:
                bad.append(f"{key} {value!r}")
        if bad:
            self._warn("sampler", f"material '{label}': the sampler of its {attr} has "
                       f"{', '.join(bad)}, which glTF does not define; read as REPEAT / LINEAR",
                       depth=1)
        return out

    def _array(self, image, what: str, name: str) -> np.ndarray:
        entry = self._images.get(id(image))
        if entry is None:
            try:  # trimesh decodes images lazily: a broken one fails only here
                entry = (image, texture(image))
            except (Invalid, OSError, ValueError) as e:
                raise SceneError(f"mesh '{name}': its {what} cannot be decoded ({e})") from None
            self._images[id(image)] = entry
        return entry[1]

    def kwargs(self, source, name: str, textured: bool) -> dict:
        """Material kwargs of a trimesh material (None: the default grey). Maps only with
        texcoords (``textured``)."""
        out: dict = {"albedo": _GREY, "name": ""}
        if isinstance(source, PBRMaterial):
            out.update(self._pbr(source, name, textured))
        elif isinstance(source, SimpleMaterial) and not _is_placeholder(source):
            out.update(self._mtl(source, name, textured))
        elif source is not None and isinstance(getattr(source, "name", None), str):
            out["name"] = source.name
        if out.get("kind") == "transparent" and (dropped := _unused_when_blended(out)):
            self._warn("blended", _blended_message(out["name"], dropped), depth=-1)
        return out

    # -- glTF -----------------------------------------------------------------------------
    def _pbr(self, source: PBRMaterial, name: str, textured: bool) -> dict:
        label = source.name if isinstance(source.name, str) else ""
        spec, from_file = None, False
        if _TAG in label:
            label, index = label.rsplit(_TAG, 1)
            spec = (self.tree.get("materials") or [])[int(index)]
        spec = _dict(spec)
        if not spec or "KHR_materials_pbrSpecularGlossiness" in _dict(spec.get("extensions")):
            spec = _from_trimesh(source)   # converted by trimesh, or an in-memory material
        else:
            from_file = True
        pbr = _dict(spec.get("pbrMetallicRoughness"))
        factor = _floats(pbr.get("baseColorFactor"), (1.0, 1.0, 1.0, 1.0))
        out = {"name": label, "albedo": tuple(min(max(x, 0.0), 1e3) for x in factor[:3]),
               "metallic": _unit(pbr.get("metallicFactor", 1.0)),
               "roughness": _unit(pbr.get("roughnessFactor", 1.0)),
               "double_sided": spec.get("doubleSided") is True}
        mode = spec.get("alphaMode", "OPAQUE")
        if mode == "BLEND":
            out.update(kind="transparent", opacity=_unit(factor[3]))
        elif mode == "MASK":
            cutoff = _number(spec.get("alphaCutoff"))
            out.update(alpha_cutoff=_unit(0.5 if cutoff is None else cutoff), opacity=_unit(factor[3]))
        strength = _number(_dict(_dict(spec.get("extensions")).get("KHR_materials_emissive_strength"))
                           .get("emissiveStrength"))
        scale = 1.0 if strength is None else strength
        out["emissive"] = tuple(min(max(x * scale, 0.0), 1e4)
                                for x in _floats(spec.get("emissiveFactor"), (0.0, 0.0, 0.0)))
        maps = {"texture": ("baseColorTexture", pbr.get("baseColorTexture")),
                "metallic_roughness_map": ("metallicRoughnessTexture",
                                           pbr.get("metallicRoughnessTexture")),
                "normal_map": ("normalTexture", spec.get("normalTexture")),
                "occlusion_map": ("occlusionTexture", spec.get("occlusionTexture")),
                "emissive_map": ("emissiveTexture", spec.get("emissiveTexture"))}
        transforms, samplers = {}, {}
        for key, (attr, info) in maps.items():
            image = getattr(source, attr, None)
            if image is None or not textured:
                continue
            what = "texture" if key == "texture" else attr
            out[key] = self._array(image, what, name)
            info = _dict(info)
            transform = _texture_transform(info)
            ext = _dict(_dict(info.get("extensions")).get("KHR_texture_transform"))
            if _number(ext.get("texCoord", info.get("texCoord", 0))) not in (None, 0.0):
                self._warn("texCoord", f"material '{label}' reads its {attr} through a texture "
                           "coordinate set other than TEXCOORD_0; rawk reads every texture "
                           "through TEXCOORD_0 (the only set it loads)")
            if transform is not None:
                transforms[key] = transform
            sampler = self._sampler(info, label, attr) if from_file else {}
            if sampler:
                samplers[key] = sampler
            if key == "normal_map":
                scale = _number(info.get("scale"))
                out["normal_scale"] = 1.0 if scale is None else max(min(scale, 1e6), -1e6)
            if key == "occlusion_map":
                out["occlusion_strength"] = _unit(info.get("strength", 1.0))
        if transforms:
            out["uv_transforms"] = transforms
        if samplers:
            out["samplers"] = samplers
        return out

    # -- OBJ/MTL --------------------------------------------------------------------------
    def _mtl(self, source: SimpleMaterial, name: str, textured: bool) -> dict:
        out = {"albedo": tuple(np.asarray(source.diffuse[:3]) / 255.0)}
        if isinstance(source.name, str):
            out["name"] = source.name
        if source.image is not None and textured:
            out["texture"] = self._array(source.image, "texture", name)
        extra = {k.lower(): v for k, v in (getattr(source, "kwargs", None) or {}).items()}
        if "ks" in extra:
            ks = np.broadcast_to(np.asarray(extra["ks"], np.float64).reshape(-1)[:3], 3)
            out["specular"] = tuple(float(min(max(x, 0.0), 1e3)) for x in ks)
        if "ns" in extra:
            out["specular_power"] = float(min(max(float(np.ravel(extra["ns"])[0]), 0.0), 1e6))
        opacity = _number(extra.get("d"))
        if opacity is None and _number(extra.get("tr")) is not None:
            opacity = 1.0 - _number(extra["tr"])
        if opacity is not None and opacity < 1.0:
            out.update(kind="transparent", opacity=_unit(opacity))
        if textured:
            specular = self._mtl_image(extra.get("map_ks"), name)
            if specular is not None:
                out["specular_map"] = specular[0]
            normal = self._mtl_image(extra.get("norm"), name)
            if normal is not None:
                out["normal_map"] = normal[0]
            else:
                bump = self._mtl_image(extra.get("map_bump", extra.get("bump")), name)
                if bump is not None:
                    image, factor = bump
                    out["normal_map"] = _height_to_normals(image, factor) if _grey(image) else image
        return out

    def _mtl_image(self, tokens, name: str) -> tuple[np.ndarray, float] | None:
        """An MTL map statement's image (read through the file's resolver) and its -bm."""
        if not tokens or self.resolver is None:
            return None
        tokens, factor, file = list(tokens), 1.0, []
        counts = {"-bm": 1, "-blendu": 1, "-blendv": 1, "-boost": 1, "-cc": 1, "-clamp": 1,
                  "-imfchan": 1, "-texres": 1, "-type": 1, "-mm": 2, "-o": 3, "-s": 3, "-t": 3}
        i = 0
        while i < len(tokens):
            word = tokens[i]
            if word.lower() in counts:
                args = [t for t in tokens[i + 1:i + 1 + counts[word.lower()]]
                        if _number(t) is not None] or tokens[i + 1:i + 2]
                if word.lower() == "-bm" and args and _number(args[0]) is not None:
                    factor = _number(args[0])
                i += 1 + len(args)
            else:
                file.append(word)
                i += 1
        rel = " ".join(file)
        try:
            with Image.open(io.BytesIO(self.resolver.get(rel))) as image:
                return texture(image.convert("RGBA")), factor
        except Exception as e:   # a missing or unreadable map: the material without it
            warnings.warn(f"{self.path}: material map '{rel}' of mesh '{name}' cannot be read "
                          f"({type(e).__name__}); rendered without it", RawkWarning, stacklevel=5)
            return None


def _from_trimesh(source: PBRMaterial) -> dict:
    """A glTF material spec from trimesh's PBRMaterial (no JSON: in memory, or converted)."""
    pbr: dict = {}
    if source.baseColorFactor is not None:
        pbr["baseColorFactor"] = (np.asarray(source.baseColorFactor, np.float64) / 255.0).tolist()
    for key in ("metallicFactor", "roughnessFactor"):
        if getattr(source, key, None) is not None:
            pbr[key] = float(getattr(source, key))
    spec: dict = {"pbrMetallicRoughness": pbr, "doubleSided": bool(source.doubleSided)}
    if source.alphaMode is not None:
        spec["alphaMode"] = source.alphaMode
    if source.alphaCutoff is not None:
        spec["alphaCutoff"] = float(source.alphaCutoff)
    if source.emissiveFactor is not None:
        spec["emissiveFactor"] = np.asarray(source.emissiveFactor, np.float64).reshape(3).tolist()
    return spec


def _number(value) -> float | None:
    if isinstance(value, (list, tuple)) and value:
        value = value[0]
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _unit(value) -> float:
    x = _number(value)
    return 0.0 if x is None else min(max(x, 0.0), 1.0)


def _grey(image: np.ndarray) -> bool:
    return bool((image[:, :, 0] == image[:, :, 1]).all() and (image[:, :, 1] == image[:, :, 2]).all())


def _height_to_normals(height: np.ndarray, factor: float) -> np.ndarray:
    """A tangent-space normal map of a height map (red channel, 0-1, times ``factor``):
    n = normalize(-dh/dx, -dh/dy, 1), central differences per texel (x right, y up the
    image), repeat-wrapped."""
    h = height[:, :, 0].astype(np.float64) / 255.0 * factor
    dx = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / 2.0
    dy = (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)) / 2.0     # row 0 is the top
    n = np.stack([-dx, -dy, np.ones_like(h)], axis=2)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    rgba = np.concatenate([np.round((n + 1.0) * 127.5), np.full(h.shape + (1,), 255.0)], axis=2)
    return texture(np.clip(rgba, 0, 255).astype(np.uint8))


def _is_placeholder(material: SimpleMaterial) -> bool:
    """trimesh invents a material (a tiny uniform grey image read from no file) for files
    with texture coordinates but none of their own; that is "no material", not a texture."""
    image = material.image
    if image is None or "file_path" in getattr(image, "info", {}):
        return False
    pixels = np.asarray(image).reshape(image.size[0] * image.size[1], -1)
    return len(pixels) <= 4 and len(np.unique(pixels, axis=0)) == 1


def _unused_when_blended(out: dict) -> list[str]:
    """What of a blended material's kwargs its parts never apply: they shade by their factors
    and base colour texture alone (docs/scene-format.md, "Where each applies")."""
    names = {"metallic_roughness_map": "metallic-roughness map", "normal_map": "normal map",
             "occlusion_map": "occlusion map", "emissive_map": "emissive map",
             "specular_map": "specular map"}
    dropped = [names[key] for key in names if key in out]
    return dropped + (["emission"] if any(out.get("emissive", ())) else [])


def _blended_message(label: str, dropped: list[str]) -> str:
    verb = "is" if len(dropped) == 1 else "are"
    return (f"material '{label}' is blended: its {', '.join(dropped)} {verb} not applied "
            "(blended parts shade by their factors and base colour texture alone)")
