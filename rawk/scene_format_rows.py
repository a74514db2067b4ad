"""Each key of scene files and job lines as a Row: its schema, default, unit and meaning.

The rows come from what the loader validates with; :mod:`rawk.scene_format` makes the
JSON Schemas and the tables of docs/scene-format.md of them.
"""
from __future__ import annotations

import inspect
import re
from typing import Any, NamedTuple

from rawk import batch
from rawk.primitives import DEFAULTS, PRIMITIVES, SEGMENTS, primitive_fields
from rawk.scene.camera import POSE_FIELDS, Camera
from rawk.scene.instance import MeshInstance
from rawk.scene.lights import LIGHT_TYPES
from rawk.scene.scene import Scene
from rawk.scene.transforms import TRANSFORM_FIELDS, transform_matrix
from rawk.scene.values import Field, matrix4

# Keys of the scene file that no class field stands behind.
_FILE_ONLY = {
    "rawk_scene": ({"const": 1}, "The format version: 1."),
    "materials": ({"type": "object", "additionalProperties": {"$ref": "#/$defs/material"}},
                  "Materials by name, for meshes to refer to."),
    "meshes": ({"type": "array", "items": {"$ref": "#/$defs/mesh"}}, "The meshes, each a primitive or a model file."),
    "lights": ({"type": "array", "items": {"$ref": "#/$defs/light"}}, "The lights."),
}
_FILE_ONLY_DEFAULTS = {"materials": {}, "meshes": [], "lights": []}
MESH_SOURCE = {
    "primitive": ({"enum": list(PRIMITIVES)}, "A built-in shape; its parameters are in the next table."),
    "path": ({"type": "string"}, "A model file (glTF, GLB, OBJ, PLY or STL), relative to the "
                                 "scene file; its parts keep their own materials and node "
                                 "transforms."),
}
_MATRIX_DOC = ("The whole transform as an affine 4 × 4 matrix, rows of column-vector "
               "math (the translation is the last column); instead of the other keys.")
_LIGHT_TYPE_DOC = "The kind of light."


class Row(NamedTuple):
    """One key of one object: what the table shows and the schema holds."""
    key: str
    schema: dict
    required: bool
    default: Any        # a JSON value, or a str of prose (see ``prose``)
    prose: bool         # the default is a description, not a value
    unit: str
    doc: str


def _json_value(value: Any) -> Any:
    if isinstance(value, (tuple, list)):
        return [_json_value(v) for v in value]
    return value


def _field_rows(fields: dict, signature: inspect.Signature, required_ok: bool = True,
                exclude: tuple[str, ...] = ()) -> list[Row]:
    rows = []
    for key, param in signature.parameters.items():
        if key in exclude or key not in fields:
            continue
        field = fields[key]
        if not isinstance(field, Field):
            raise TypeError(f"field {key!r} has no description: declare it as a Field")
        if field.file is False:
            continue
        required = param.default is inspect.Parameter.empty
        if field.default is not None:
            default, prose = field.default, True
        else:
            default, prose = (None, False) if required else (_json_value(param.default), False)
        rows.append(Row(key, field.schema, required and required_ok, default, prose, field.unit,
                        field.doc))
    return rows


def class_rows(cls: type, **kwargs) -> list[Row]:
    return _field_rows(cls._fields, inspect.signature(cls.__init__), **kwargs)


def camera_rows() -> list[Row]:
    """A camera's keys: the Camera fields, then the pose that may place it instead (so no
    key is required by itself: the camera schema says which sets are)."""
    rows = class_rows(Camera, required_ok=False)
    for key, field in POSE_FIELDS.items():
        rows.append(Row(key, field.schema, False, field.default, key != "convention", field.unit,
                        field.doc))
    return rows


def top_rows() -> list[Row]:
    """The scene file's keys: the format version, the Scene's fields, then what it holds."""
    rows = []
    for key, (schema, doc) in _FILE_ONLY.items():
        default = _FILE_ONLY_DEFAULTS.get(key)
        rows.append(Row(key, schema, default is None, default, False, "", doc))
    return rows[:1] + class_rows(Scene) + rows[1:]


def primitive_rows() -> list[tuple[Row, tuple[str, ...]]]:
    """(row, the primitives that take it) of each primitive parameter."""
    fields, out = primitive_fields(), []
    for key in dict.fromkeys(k for ps in PRIMITIVES.values() for k in ps):
        kinds = tuple(k for k, ps in PRIMITIVES.items() if key in ps)
        field = fields[key]
        if key == "segments":
            default = ", ".join(f"{SEGMENTS[k]} ({k})" for k in kinds)
            out.append((Row(key, field.schema, False, default, True, field.unit, field.doc), kinds))
        else:
            out.append((Row(key, field.schema, False, _json_value(DEFAULTS[key]), False,
                            field.unit, field.doc), kinds))
    return out


def mesh_rows() -> list[Row]:
    source = [Row(k, s, False, None, False, "", d) for k, (s, d) in MESH_SOURCE.items()]
    return source + class_rows(MeshInstance, exclude=("parts",))


def transform_rows() -> list[Row]:
    rows = _field_rows(TRANSFORM_FIELDS, inspect.signature(transform_matrix))
    return rows + [Row("matrix", matrix4.schema, False, None, False, "m", _MATRIX_DOC)]


def light_rows(kind: str) -> list[Row]:
    cls = LIGHT_TYPES[kind]
    return [Row("type", {"const": kind}, True, None, False, "", _LIGHT_TYPE_DOC)] + class_rows(cls)


def setting_schema(meta: dict) -> dict:
    if meta["choices"] is not None:
        return {"enum": list(meta["choices"])}
    kind = {int: "integer", float: "number"}[meta["type"]]
    return {"type": kind, "minimum": meta["lo"], "maximum": meta["hi"]}


def job_rows() -> list[Row]:
    sizes = inspect.signature(batch.read_jobs).parameters
    schemas = {
        "scene": {"anyOf": [{"type": "string"}, {"$ref": "#/$defs/scene"}]},
        **{key: _output_schema(suffixes) for key, (_, suffixes) in batch.OUTPUTS.items()},
        "camera": {"$ref": "#/$defs/camera_overrides"},
        "settings": {"$ref": "#/$defs/settings"},
        "width": {"type": "integer", "minimum": 1, "maximum": batch.MAX_SIZE},
        "height": {"type": "integer", "minimum": 1, "maximum": batch.MAX_SIZE},
    }
    defaults = {"camera": ({}, False), "settings": ({}, False),
                **{k: (f"the batch's `--{k}` ({sizes[k].default} unless given)", True)
                   for k in ("width", "height")}}
    units = {"width": "pixels", "height": "pixels"}
    if set(schemas) != set(batch.JOB_KEYS):
        raise KeyError(f"job keys {sorted(set(batch.JOB_KEYS) ^ set(schemas))} are described "
                       "in only one of rawk.batch.JOB_KEYS and rawk.scene_format")
    return [Row(key, schemas[key], key == "scene", *defaults.get(key, (None, False)),
                units.get(key, ""), doc) for key, doc in batch.JOB_KEYS.items()]


# The type column's words for the patterns of output paths.
PATTERN_WORDS: dict[str, str] = {}


def _output_schema(suffixes: tuple[str, ...]) -> dict:
    """A relative path inside the output folder (no '..') ending in one of ``suffixes``,
    matched without regard to case as the loader does."""
    ends = "|".join("".join(f"[{c.lower()}{c.upper()}]" if c.isalpha() else re.escape(c)
                            for c in s) for s in suffixes)
    pattern = rf"^(?!/)(?!(.*/)?\.\.(/|$)).*(^|/)[^/]+(?:{ends})$"
    PATTERN_WORDS[pattern] = f"relative path ending in {' or '.join(suffixes)}"
    return {"type": "string", "pattern": pattern}
