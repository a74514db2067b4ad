"""Scene files: JSON text to a Scene, every error naming the file, the JSON path and what
was expected (docs/scene-format.md is the format's reference)."""

from __future__ import annotations

import inspect
import io
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from rawk.errors import SceneError, SettingsError
from rawk.meshes import Part, load_mesh_file
from rawk.paths import check_text, confined, read_regular, show
from rawk.primitives import PRIMITIVES, primitive
from rawk.scene.camera import CAMERA_KEYS, camera_from_spec
from rawk.scene.instance import MeshInstance
from rawk.scene.lights import LIGHT_TYPES, Light
from rawk.scene.material import Material
from rawk.scene.scene import Scene
from rawk.scene.transforms import transform_matrix
from rawk.scene.values import (FieldError, Invalid, check_keys, choice, file_keys, key_suffix,
                               matrix4, show_value, string, suggest)
from rawk.settings import validate_overrides

# Scene files this large are certainly not hand-written scenes; refuse before parsing.
MAX_SCENE_FILE_BYTES = 64 * 2**20
_MAX_TEXTURE_FILE_BYTES = 256 * 2**20
# Parsed, a JSON value takes some 40 to 100 bytes: a file of more values than this is junk
# (meshes belong in model files), refused before parsing, so loading stays within a few
# hundred MiB whatever the file holds. Counted as commas: at least one per value but one.
MAX_JSON_VALUES = 2_000_000


def load(path: str | Path, root: str | Path | None = None) -> Scene:
    """A scene file as a Scene (see :meth:`Scene.load`)."""
    src = show(path)
    if root is not None:
        path = confined(path, root, "scene file", SceneError)
    raw = read_regular(path, "scene file", MAX_SCENE_FILE_BYTES, SceneError)
    if raw.count(b",") > MAX_JSON_VALUES:
        raise SceneError(f"{src}: more than {MAX_JSON_VALUES:,} JSON values; expected a "
                         "scene (meshes belong in model files, which paths name)")
    data = parse_json(raw, src)
    del raw
    return from_dict(data, base_dir=Path(path).parent, source=src, root=root)


def from_dict(data: Any, base_dir: str | Path = ".", source: str = "<dict>",
              root: str | Path | None = None) -> Scene:
    """Parsed scene-file JSON as a Scene (see :meth:`Scene.from_dict`)."""
    return _Loader(Path(base_dir), source, root).scene(data)


def parse_json(raw: bytes, src: str, where: str = "") -> Any:
    """Parsed JSON text (UTF-8, a BOM allowed), every failure a one-line SceneError:
    invalid bytes, syntax, integers past Python's digit limit, nesting too deep."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise SceneError(f"{src}{where}: expected UTF-8 JSON text, found an invalid byte at "
                         f"offset {e.start}") from None
    try:
        return json.loads(text, object_pairs_hook=JsonObject.from_pairs)
    except json.JSONDecodeError as e:
        at = f"line {e.lineno} column {e.colno}" if not where else f"column {e.colno}"
        raise SceneError(f"{src}{where}: {at}: invalid JSON: {e.msg}") from None
    except RecursionError:
        raise SceneError(f"{src}{where}: invalid JSON: nested too deeply") from None
    except ValueError as e:   # an integer of thousands of digits (Python's int limit)
        raise SceneError(f"{src}{where}: invalid JSON: {show(e, 100)}") from None


class JsonObject(dict):
    """A parsed JSON object that remembers keys it saw twice (json keeps the last one)."""

    duplicates: tuple[str, ...] = ()

    @classmethod
    def from_pairs(cls, pairs: list[tuple[str, Any]]) -> JsonObject:
        obj = cls(pairs)
        if len(obj) != len(pairs):
            seen: set[str] = set()
            obj.duplicates = tuple(k for k, _ in pairs if k in seen or seen.add(k))
        return obj


class _SceneSettingsError(SceneError, SettingsError):
    """A scene file's "settings" is invalid: both a scene and a settings error."""


def _key_path(path: str, key: str) -> str:
    return path + key_suffix(key)


# The keys of each object of a scene file, from the fields of the class it builds (what
# rawk.scene_format documents); a key listed here has no field behind it.
_TOP_KEYS = ("rawk_scene",) + file_keys(Scene)[1] + ("materials", "meshes", "lights")
_CAMERA_KEYS = CAMERA_KEYS
_MATERIAL_KEYS = file_keys(Material)[1]
_MESH_KEYS = file_keys(MeshInstance, exclude=("parts",))[1]
_TRANSFORM_KEYS = tuple(inspect.signature(transform_matrix).parameters)
_LIGHT_KEYS = {kind: file_keys(cls) for kind, cls in LIGHT_TYPES.items()}


class _Loader:
    """Turns scene-file JSON into a Scene; every error names source, JSON path and expectation."""

    def __init__(self, base_dir: Path, source: str, root: str | Path | None = None):
        self.base_dir, self.source, self.root = base_dir, source, root

    def file(self, rel: str, path: str, what: str) -> str:
        """A file the scene names, relative to its folder: a real file name, inside the root
        when there is one (checked first, so the message tells nothing of files outside)."""
        try:
            check_text(rel, what, SceneError)
            full = os.path.join(self.base_dir, rel)
            return full if self.root is None else confined(full, self.root, what, SceneError)
        except SceneError as e:
            self.fail(path, str(e))

    def fail(self, path: str, what: str):
        raise SceneError(f"{self.source}: {path}: {what}")

    def object(self, value: Any, path: str, required: tuple[str, ...] = (),
               optional: tuple[str, ...] = ()) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(path, f"expected an object, got {show_value(value)}")
        try:
            check_keys(value, required, optional)
        except Invalid as e:
            self.fail(path + e.suffix, e.what)
        return value

    def build(self, make: Callable[..., Any], path: str, **kwargs: Any) -> Any:
        """Call a constructor, mapping its errors to JSON paths: a FieldError to its field
        under `path`, any other SceneError (a mesh left with no valid triangles, say) to
        `path` itself, so every error of a file names the file and where in it."""
        try:
            return make(**kwargs)
        except FieldError as e:
            self.fail(f"{path}.{e.field}{e.suffix}", e.what)
        except SceneError as e:
            self.fail(path, str(e))

    def check(self, validator: Callable[[Any], Any], value: Any, path: str) -> Any:
        try:
            return validator(value)
        except Invalid as e:
            self.fail(path + e.suffix, e.what)

    def scan(self, data: Any) -> None:
        """Reject NaN/Infinity and duplicate keys anywhere. Depth first with one iterator per
        open container (JSON may nest deeply, and memory stays that of the nesting, not of the
        elements); a value's JSON path is spelled out only when it is reported, from the
        chain of (parent, key) links."""

        def spell(node) -> str:
            keys = []
            while node is not None:
                node, key = node
                keys.append(key)
            out = "$"
            for key in reversed(keys):
                out = f"{out}[{key}]" if isinstance(key, int) else _key_path(out, show(key, 60))
            return out

        def children(value, where):
            if isinstance(value, dict):
                for key in getattr(value, "duplicates", ()):
                    self.fail(spell((where, key)), "duplicate key; expected each key once")
                return ((v, (where, k)) for k, v in value.items())
            return ((v, (where, i)) for i, v in enumerate(value))

        if isinstance(data, float) and not math.isfinite(data):
            self.fail("$", f"expected a finite number, got {show_value(data)}")
        if not isinstance(data, (dict, list)):
            return
        stack = [children(data, None)]
        while stack:
            for value, where in stack[-1]:
                if isinstance(value, float):
                    if not math.isfinite(value):
                        self.fail(spell(where), f"expected a finite number, got {show_value(value)}")
                elif isinstance(value, (dict, list)):
                    stack.append(children(value, where))
                    break
            else:
                stack.pop()

    def sequence(self, value: Any, path: str) -> list:
        if not isinstance(value, list):
            self.fail(path, f"expected a list, got {show_value(value)}")
        return value

    def scene(self, data: Any) -> Scene:
        # The top level's keys first: junk under an unknown key is refused without a walk.
        if isinstance(data, dict):
            for key in getattr(data, "duplicates", ()):
                self.fail(_key_path("$", show(key, 60)), "duplicate key; expected each key once")
        self.object(data, "$", required=("rawk_scene",), optional=_TOP_KEYS[1:])
        self.scan(data)
        top = data
        version = top["rawk_scene"]
        if type(version) is not int or version != 1:
            self.fail("$.rawk_scene",
                      f"expected 1 (the scene format version), got {show_value(version)}")

        camera = None
        if "camera" in top:
            posed = isinstance(top["camera"], dict) and "cam_to_world" in top["camera"]
            placement = () if posed else ("position", "target")
            fields = self.object(top["camera"], "$.camera", required=placement,
                                 optional=tuple(k for k in _CAMERA_KEYS if k not in placement))
            camera = self.build(camera_from_spec, "$.camera", spec=fields)
        colours = {k: self.check(Scene._fields[k].check, top[k], f"$.{k}")
                   for k in ("ambient", "background") if k in top}
        settings = {}
        if "settings" in top:
            try:
                settings = validate_overrides(top["settings"], f"{self.source}: $.settings")
            except SettingsError as e:
                raise _SceneSettingsError(str(e)) from e

        raw_materials = top.get("materials", {})
        if not isinstance(raw_materials, dict):
            self.fail("$.materials", f"expected an object of named materials, got "
                                     f"{show_value(raw_materials)}")
        materials = {name: self.material(spec, _key_path("$.materials", name), name)
                     for name, spec in raw_materials.items()}
        instances = [self.mesh(spec, f"$.meshes[{i}]", materials, i)
                     for i, spec in enumerate(self.sequence(top.get("meshes", []), "$.meshes"))]
        lights = [self.light(spec, f"$.lights[{i}]")
                  for i, spec in enumerate(self.sequence(top.get("lights", []), "$.lights"))]

        scene = Scene(camera=camera, settings=settings, **colours)
        owners: dict[int, int] = {}
        for i, instance in enumerate(instances):
            if instance.id in owners:
                self.fail(f"$.meshes[{i}].id", f"expected an id unique in the scene, got "
                          f"{instance.id}, the id of $.meshes[{owners[instance.id]}] (a mesh "
                          "without \"id\" takes its index)")
            owners[instance.id] = i
            scene._append(scene._meshes, instance)
        for light in lights:
            scene._append(scene._lights, light)
        return scene

    def material(self, spec: Any, path: str, name: str) -> Material:
        fields = dict(self.object(spec, path, optional=_MATERIAL_KEYS))
        if "texture" in fields:
            fields["texture"] = self.image(fields["texture"], f"{path}.texture")
        return self.build(Material, path, name=name, **fields)

    def image(self, value: Any, path: str) -> np.ndarray:
        rel = self.check(string, value, path)
        file = self.file(rel, path, "texture")
        if not os.path.exists(file):
            self.fail(path, f"expected an image file, found no file '{show(rel)}' (looked for "
                            f"{show(file)})")
        try:
            data = read_regular(file, "texture", _MAX_TEXTURE_FILE_BYTES, SceneError)
        except SceneError as e:
            self.fail(path, f"expected a readable image file: {e}")
        try:
            with Image.open(io.BytesIO(data)) as img:
                return np.asarray(img.convert("RGBA"))
        except Exception as e:  # Pillow raises many types for unreadable or hostile images
            self.fail(path, f"expected a readable image file, '{show(rel)}' failed: "
                            f"{show(e, 200)}")

    def mesh(self, spec: Any, path: str, materials: dict[str, Material], index: int) -> MeshInstance:
        if not isinstance(spec, dict):
            self.fail(path, f"expected an object, got {show_value(spec)}")
        if ("primitive" in spec) == ("path" in spec):
            self.fail(path, "expected exactly one of 'primitive' or 'path'")
        if "primitive" in spec:
            kind = self.check(choice(*PRIMITIVES), spec["primitive"], f"{path}.primitive")
            params = PRIMITIVES[kind]
            for key in spec:
                owners = [k for k, ps in PRIMITIVES.items() if key in ps and k != kind]
                if key not in params and owners:
                    self.fail(_key_path(path, key), f"unknown key for a {kind} ('{key}' is a "
                              f"parameter of {' and '.join(owners)}); expected one of "
                              f"{', '.join(repr(k) for k in params)}")
            self.object(spec, path, optional=("primitive",) + params + _MESH_KEYS)
            geometry = self.build(primitive, path, kind=kind,
                                  **{k: spec[k] for k in params if k in spec})
            parts = [Part(geometry, Material(name="default"), np.eye(4))]
            default_name = kind
        else:
            self.object(spec, path, optional=("path",) + _MESH_KEYS)
            rel = self.check(string, spec["path"], f"{path}.path")
            file = self.file(rel, f"{path}.path", "mesh file")
            try:
                parts = load_mesh_file(file)
            except SceneError as e:
                self.fail(f"{path}.path", str(e))
            default_name = Path(rel).stem

        material = None
        if "material" in spec:
            ref, mpath = spec["material"], f"{path}.material"
            if isinstance(ref, str):
                if ref not in materials:
                    listed = ", ".join(f"'{k}'" for k in materials) or "none defined"
                    self.fail(mpath, f"expected the name of a material in $.materials ({listed}), "
                                     f"got {show_value(ref)}{suggest(ref, materials)}")
                material = materials[ref]
            elif isinstance(ref, dict):
                material = self.material(ref, mpath, name="")
            else:
                self.fail(mpath, f"expected a material name or a material object, got {show_value(ref)}")

        transform = np.eye(4)
        if "transform" in spec:
            transform = self.transform(spec["transform"], f"{path}.transform")
        return self.build(MeshInstance, path, parts=parts, transform=transform, material=material,
                          dynamic=spec.get("dynamic", False),
                          name=spec.get("name", default_name), id=spec.get("id", index),
                          label=spec.get("label", ""))

    def transform(self, spec: Any, path: str) -> np.ndarray:
        fields = self.object(spec, path, optional=_TRANSFORM_KEYS + ("matrix",))
        if "matrix" not in fields:
            return self.build(transform_matrix, path, **fields)
        if len(fields) > 1:
            self.fail(path, "expected either 'matrix' or 'translation'/'rotation'/'scale', "
                            f"got both ({', '.join(sorted(fields))})")
        return self.check(matrix4, fields["matrix"], f"{path}.matrix")

    def light(self, spec: Any, path: str) -> Light:
        if not isinstance(spec, dict):
            self.fail(path, f"expected an object, got {show_value(spec)}")
        if "type" not in spec:
            kinds = ", ".join(f"'{k}'" for k in LIGHT_TYPES)
            self.fail(path, f"missing required key 'type' (expected one of {kinds})")
        kind = self.check(choice(*LIGHT_TYPES), spec["type"], f"{path}.type")
        required, optional = _LIGHT_KEYS[kind]
        fields = dict(self.object(spec, path, required=("type",) + required, optional=optional))
        del fields["type"]
        return self.build(LIGHT_TYPES[kind], path, **fields)
