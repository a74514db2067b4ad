"""The reference of scene files and job files, generated from the loader's own metadata.

The tables of ``docs/scene-format.md`` and the JSON Schemas (draft 2020-12) in
``rawk/schemas/`` are built here from what the loader validates with, gathered as rows by
:mod:`rawk.scene_format_rows`: the ``Field`` descriptions of each class's fields, the
defaults of its constructor, the primitives' parameters
(:func:`rawk.primitives.primitive_fields`), the settings metadata
(:func:`rawk.settings.options`) and the job keys of :mod:`rawk.batch`. After changing any
of those, regenerate both (a test fails until they match)::

    python -m rawk.scene_format

A schema checks each value on its own; what relates values (``far`` > ``near``, a
capsule's ``height`` >= 2 × ``radius``, a material name that exists, a file that can be
read, an invertible matrix, no two jobs writing one file, a primitive so small that its
triangles have no area in float32) only the loader checks.
"""
from __future__ import annotations

import copy
import json
import re
import sys
from pathlib import Path
from typing import Any

from rawk import batch, meshes
from rawk.primitives import PRIMITIVES, SEGMENTS
from rawk.scene.ambient import HemisphereAmbient
from rawk.scene.lights import LIGHT_TYPES
from rawk.scene.loader import MAX_SCENE_FILE_BYTES
from rawk.scene.material import Material
from rawk.scene.values import FLOAT32_MAX
from rawk.scene_format_rows import (MESH_SOURCE, PATTERN_WORDS, Row, camera_rows, class_rows,
                                    job_rows, light_rows, mesh_rows, primitive_rows,
                                    setting_schema, top_rows, transform_rows)
from rawk.settings import Settings, options

__all__ = ["DOC", "SCHEMA_DIR", "job_schema", "render_doc", "scene_schema", "tables", "write"]

DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"
# The reference lives in the repository, not in the installed package.
DOC = Path(__file__).resolve().parent.parent / "docs" / "scene-format.md"

# Section anchors of docs/scene-format.md that the type column links to.
_ANCHORS = {"hemisphere": "ambient-light", "camera": "camera", "material": "materials", "mesh": "meshes", "light": "lights",
            "transform": "transform", "settings": "settings", "scene": "scene-files"}


# --------------------------------------------------------------------------- schemas


def _camera_object(rows: list[Row], placed: bool) -> dict:
    """A camera placed by `position` and `target` or by `cam_to_world` (`placed`: one of them
    must be there), never both."""
    extra: dict[str, Any] = {
        "dependentRequired": {"convention": ["cam_to_world"]},
        "if": {"required": ["cam_to_world"]},
        "then": {"properties": {"position": False, "target": False, "up": False}}}
    if placed:
        extra["anyOf"] = [{"required": ["position", "target"]}, {"required": ["cam_to_world"]}]
    return _object(rows, **extra)


def _object(rows: list[Row], **extra: Any) -> dict:
    props = {}
    for r in rows:
        prop = {**copy.deepcopy(r.schema), "description": _plain(r.doc)}
        if r.default is not None and not r.prose:
            prop["default"] = r.default
        props[r.key] = prop
    out = {"type": "object", "properties": props, "additionalProperties": False}
    required = [r.key for r in rows if r.required]
    if required:
        out["required"] = required
    return {**out, **extra}


def _branch(key: str, value: str, rows: list[Row]) -> dict:
    """The keys, required keys and defaults of the objects whose ``key`` is ``value``."""
    then: dict[str, Any] = {"propertyNames": {"enum": [r.key for r in rows]}}
    required = [r.key for r in rows if r.required]
    if required:
        then["required"] = required
    defaults = {r.key: {"default": r.default} for r in rows
                if r.default is not None and not r.prose}
    if defaults:
        then["properties"] = defaults
    return {"if": {"required": [key], "properties": {key: {"const": value}}}, "then": then}


def _plain(text: str) -> str:
    return text.replace("`", "")


def _defs() -> dict[str, dict]:
    params = primitive_rows()
    mesh_keys = mesh_rows()
    source = {r.key: r for r in mesh_keys if r.key in MESH_SOURCE}
    common = [r for r in mesh_keys if r.key not in MESH_SOURCE]
    # A primitive's parameters with that primitive's defaults, in its branch only.
    union = [source["primitive"], *(r._replace(default=None) for r, _ in params), source["path"],
             *common]
    branches = []
    for kind in PRIMITIVES:
        own = [r._replace(default=SEGMENTS[kind], prose=False) if r.key == "segments"
               else r for r, kinds in params if kind in kinds]
        branches.append(_branch("primitive", kind, [source["primitive"], *own, *common]))
    path = _branch("path", "", [source["path"], *common])
    path["if"] = {"required": ["path"]}
    mesh = _object(union, oneOf=[{"required": ["primitive"]}, {"required": ["path"]}],
                   allOf=branches + [path])

    light_keys = {kind: light_rows(kind) for kind in LIGHT_TYPES}
    union = {}
    for rows in light_keys.values():
        for r in rows:
            if r.key in union and r.key != "type" and r.schema != union[r.key].schema:
                raise ValueError(f"light key {r.key!r} means different things for different types")
            union.setdefault(r.key, r)
    union["type"] = union["type"]._replace(schema={"enum": list(LIGHT_TYPES)})
    light = _object([r._replace(default=None, required=r.key == "type") for r in union.values()],
                    allOf=[_branch("type", kind, rows) for kind, rows in light_keys.items()])

    settings: dict[str, dict] = {}
    groups: dict[str, dict] = {}
    for key, meta in options():
        prop = {**setting_schema(meta), "description": _plain(meta["doc"])}
        settings[key] = prop
        if "." in key:
            prefix, rest = key.split(".", 1)
            groups.setdefault(prefix, {})[rest] = prop
    for prefix, props in groups.items():
        settings[prefix] = {"type": "object", "properties": props, "additionalProperties": False,
                            "description": f"The {prefix}.* settings as one object."}

    return {
        "hemisphere": _object(class_rows(HemisphereAmbient)),
        "camera": _camera_object(camera_rows(), placed=True),
        "material": _object(class_rows(Material)),
        "mesh": mesh,
        "transform": _object(transform_rows(),
                             **{"if": {"required": ["matrix"]}, "then": {"maxProperties": 1}}),
        "light": light,
        "settings": {"type": "object", "properties": settings, "additionalProperties": False},
    }


def scene_schema() -> dict:
    """The JSON Schema of a scene file."""
    return {"$schema": DIALECT, "title": "rawk scene file",
            "description": "A rawk scene (docs/scene-format.md).",
            **_object(top_rows()), "$defs": _defs()}


def job_schema() -> dict:
    """The JSON Schema of one line of a job file (``rawk batch``)."""
    defs = _defs()
    top = scene_schema()
    defs["scene"] = {k: v for k, v in top.items() if k not in ("$schema", "$defs")}
    defs["camera_overrides"] = _camera_object(camera_rows(), placed=False)
    outputs = [{"required": [k]} for k in batch.OUTPUTS]
    return {"$schema": DIALECT, "title": "rawk batch job",
            "description": "One line of a rawk batch job file (docs/scene-format.md).",
            **_object(job_rows(), anyOf=outputs), "$defs": defs}


# --------------------------------------------------------------------------- tables


def describe(schema: dict, plural: bool = False) -> str:
    """A schema fragment in words, as the tables' type column shows it."""
    if "$comment" in schema:     # a shape the words below cannot tell says itself
        return schema["$comment"]
    if "$ref" in schema:
        name = schema["$ref"].rsplit("/", 1)[1]
        name = "camera" if name == "camera_overrides" else name
        return f"{name} object{'s' if plural else ''} ([{name}](#{_ANCHORS[name]}))"
    for key in ("anyOf", "oneOf"):
        if key in schema:
            return " or ".join(describe(s, plural) for s in schema[key])
    if "enum" in schema:
        return ", ".join(f"`{json.dumps(v)}`" for v in schema["enum"])
    if "const" in schema:
        return f"`{json.dumps(schema['const'])}`"
    kind = schema.get("type")
    if kind in ("number", "integer"):
        word = kind + ("s" if plural else "")
        if schema.get("not") == {"const": 0}:
            return f"non-zero {word}"
        lo = schema.get("minimum", schema.get("exclusiveMinimum"))
        hi = schema.get("maximum", schema.get("exclusiveMaximum"))
        # float32's range bounds every number (said once, under the format's rules).
        lo = None if lo == -FLOAT32_MAX else lo
        hi = None if hi == FLOAT32_MAX else hi
        if lo is not None and hi is not None:
            return (f"{word} in {'(' if 'exclusiveMinimum' in schema else '['}{lo:g}, {hi:g}"
                    f"{')' if 'exclusiveMaximum' in schema else ']'}")
        if lo is not None:
            return f"{word} {'>' if 'exclusiveMinimum' in schema else '≥'} {lo:g}"
        return word
    if kind == "boolean":
        return "`true` or `false`"
    if kind == "string":
        if "pattern" in schema:
            return PATTERN_WORDS[schema["pattern"]]
        return "strings" if plural else "string"
    if kind == "array":
        if "prefixItems" in schema:
            rows = schema["prefixItems"]
            last = json.dumps(rows[-1]["const"])
            return f"{len(rows)} rows, each a {describe(rows[0])}; the last {last}"
        items = describe(schema["items"], plural=True)
        if schema.get("minItems") == schema.get("maxItems") is not None:
            return f"list of {schema['minItems']} {items}"
        return f"list of {items}"
    if kind == "object" and "additionalProperties" in schema:
        return f"object of named {describe(schema['additionalProperties'], plural=True)}"
    raise ValueError(f"no words for the schema {schema}")


def _cell(value: Any) -> str:
    return str(value).replace("|", "\\|").replace("\n", " ")


def _default(row: Row) -> str:
    if row.required:
        return "**required**"
    if row.default is None:
        return ""
    if row.prose:
        return row.default
    return f"`{_compact(row.default)}`"


def _compact(value: Any) -> str:
    """JSON as a person writes it: 1 rather than 1.0."""
    if isinstance(value, list):
        return "[" + ", ".join(map(_compact, value)) + "]"
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return json.dumps(value)


def _table(rows: list[Row], extra: dict[str, str] | None = None) -> str:
    head = "| key | type | default | unit | meaning |"
    if extra:
        head = "| key | for | type | default | unit | meaning |"
    out = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in rows:
        cells = [f"`{r.key}`"] + ([extra[r.key]] if extra else [])
        cells += [describe(r.schema), _default(r), r.unit, r.doc]
        out.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(out)


def _settings_table() -> str:
    out = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for key, meta in options():
        presets = meta["presets"]
        if len(set(map(str, presets.values()))) == 1:
            default = f"`{_compact(next(iter(presets.values())))}`"
        else:
            default = ", ".join(f"{p}: `{_compact(v)}`" for p, v in presets.items())
        if key == "preset":
            default = f"`{json.dumps(Settings.__dataclass_fields__['preset'].default)}`"
        out.append("| " + " | ".join(_cell(c) for c in (f"`{key}`", describe(setting_schema(meta)),
                                                        default, meta["doc"])) + " |")
    return "\n".join(out)


def tables() -> dict[str, str]:
    """Each generated block of docs/scene-format.md, by name."""
    params = primitive_rows()
    return {
        "top": _table(top_rows()),
        "ambient": _table(class_rows(HemisphereAmbient)),
        "camera": _table(camera_rows()),
        "material": _table(class_rows(Material)),
        "mesh": _table(mesh_rows()),
        "primitives": _table([r for r, _ in params],
                             {r.key: ", ".join(kinds) for r, kinds in params}),
        "transform": _table(transform_rows()),
        **{f"light-{kind}": _table(light_rows(kind)) for kind in LIGHT_TYPES},
        "settings": _settings_table(),
        "job": _table(job_rows()),
        "limits": (f"Scene files are at most {MAX_SCENE_FILE_BYTES // 2**20} MiB; model "
                   f"files at most {meshes.MAX_FILE_BYTES // 2**20} MiB and "
                   f"{meshes.MAX_TRIANGLES:,} triangles."),
    }


_BLOCK = re.compile(r"(<!-- generated:([\w-]+):begin -->\n).*?(<!-- generated:\2:end -->)", re.S)


def render_doc(text: str) -> str:
    """``text`` (docs/scene-format.md) with every generated block replaced by its table;
    raises if a block is missing or unknown."""
    blocks = tables()
    found = set()

    def fill(m: re.Match) -> str:
        if m.group(2) not in blocks:
            raise KeyError(f"unknown generated block {m.group(2)!r}")
        found.add(m.group(2))
        return m.group(1) + blocks[m.group(2)] + "\n" + m.group(3)

    out = _BLOCK.sub(fill, text)
    if found != set(blocks):
        raise KeyError(f"blocks without markers: {', '.join(sorted(set(blocks) - found))}")
    return out


def schema_text(schema: dict) -> str:
    return json.dumps(schema, indent=2, ensure_ascii=False) + "\n"


def write() -> None:
    """Regenerate docs/scene-format.md's tables and rawk/schemas/*.schema.json."""
    DOC.write_text(render_doc(DOC.read_text()))
    SCHEMA_DIR.mkdir(exist_ok=True)
    for name, schema in (("scene", scene_schema()), ("job", job_schema())):
        (SCHEMA_DIR / f"{name}.schema.json").write_text(schema_text(schema))


if __name__ == "__main__":
    write()
    print(f"wrote {DOC} and {SCHEMA_DIR}/*.schema.json", file=sys.stderr)
