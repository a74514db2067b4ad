"""docs/scene-format.md and the JSON Schemas are what the loader's metadata generates, and the
schemas agree with the loader: the repository's scenes and job lines validate, broken ones
fail both, and (property test) a perturbed scene loads exactly when it validates, but for
the rules between values that only the loader checks."""
from __future__ import annotations

import copy
import importlib.util
import json
import math
import re
import zipfile
from pathlib import Path

import jsonschema
import pytest
from hypothesis import HealthCheck, example, given, seed, settings
from hypothesis import strategies as st

from rawk import scene_format
from rawk.batch import read_jobs
from rawk.demo import demo_scene
from rawk.errors import SceneError, SettingsError
from rawk.scene import Camera, EllipsoidLight, PointLight, Scene

from test_package import wheel  # noqa: F401  (the fixture)

ROOT = Path(__file__).resolve().parent.parent
REGENERATE = "run `python -m rawk.scene_format` and commit the result"
SCENE_SCHEMA = json.loads((scene_format.SCHEMA_DIR / "scene.schema.json").read_text())
JOB_SCHEMA = json.loads((scene_format.SCHEMA_DIR / "job.schema.json").read_text())
SCENE_VALIDATOR = jsonschema.Draft202012Validator(SCENE_SCHEMA)
JOB_VALIDATOR = jsonschema.Draft202012Validator(JOB_SCHEMA)


def schema_errors(validator, doc) -> list[str]:
    return [f"{e.json_path}: {e.message}" for e in validator.iter_errors(doc)]


def loader_error(doc) -> str | None:
    """None if the loader loads ``doc`` (no files involved), else its message."""
    try:
        Scene.from_dict(copy.deepcopy(doc), source="doc")
    except (SceneError, SettingsError) as e:
        return str(e)
    return None


# --------------------------------------------------------------------------- generated


def test_doc_tables_are_generated():
    text = scene_format.DOC.read_text()
    assert scene_format.render_doc(text) == text, f"docs/scene-format.md is stale: {REGENERATE}"


@pytest.mark.parametrize("name, make", [("scene", scene_format.scene_schema),
                                        ("job", scene_format.job_schema)])
def test_schemas_are_generated_and_valid(name, make):
    path = scene_format.SCHEMA_DIR / f"{name}.schema.json"
    assert path.read_text() == scene_format.schema_text(make()), f"{path} is stale: {REGENERATE}"
    jsonschema.Draft202012Validator.check_schema(json.loads(path.read_text()))


def test_render_doc_refuses_a_lost_block():
    text = scene_format.DOC.read_text()
    broken = re.sub(r"<!-- generated:camera:begin -->.*?<!-- generated:camera:end -->", "", text,
                    flags=re.S)
    with pytest.raises(KeyError, match="camera"):
        scene_format.render_doc(broken)


def test_every_loader_key_is_documented_and_in_the_schema():
    """The loader's key lists (derived from the classes) are what the schema and doc list."""
    from rawk.scene import loader as scene
    defs = SCENE_SCHEMA["$defs"]
    doc = scene_format.DOC.read_text()
    objects = {
        "top": (SCENE_SCHEMA, scene._TOP_KEYS),
        "camera": (defs["camera"], scene._CAMERA_KEYS),
        "material": (defs["material"], scene._MATERIAL_KEYS),
        "transform": (defs["transform"], scene._TRANSFORM_KEYS + ("matrix",)),
        "light": (defs["light"], ("type",) + sum((sum(k, ()) for k in scene._LIGHT_KEYS.values()), ())),
    }
    for name, (schema, keys) in objects.items():
        assert set(schema["properties"]) == set(keys), name
        for key in keys:
            assert f"| `{key}` |" in doc, f"{name}.{key} is missing from docs/scene-format.md"
    assert set(scene._MESH_KEYS) < set(defs["mesh"]["properties"])


def test_a_field_without_a_description_is_refused(monkeypatch):
    # A key added with a bare validator must not slip into the loader undocumented.
    monkeypatch.setitem(Camera._fields, "up", Camera._fields["up"].check)
    with pytest.raises(TypeError, match="'up' has no description"):
        scene_format.tables()


def test_wheel_carries_the_schemas(wheel):  # noqa: F811
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"rawk/schemas/scene.schema.json", "rawk/schemas/job.schema.json"} <= names


# --------------------------------------------------------------------------- valid files


def readme_scene() -> dict:
    return json.loads(re.search(r"```json\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1))


def doc_blocks() -> list[str]:
    return re.findall(r"```json\n(.*?)```", scene_format.DOC.read_text(), re.S)


def example_module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def scene_as_file(s: Scene) -> dict:
    """A scene built in code, written as a scene file: primitives at their default
    parameters (a Geometry does not keep its own), transforms as matrices."""
    def fields(obj, skip=()):
        return {k: (list(v) if isinstance(v, tuple) else v) for k in type(obj)._fields
                if k not in skip and (v := getattr(obj, k)) is not None}

    materials, meshes = {}, []
    for m in s.meshes:
        (part,) = m.parts
        mat = m.material
        assert materials.setdefault(mat.name, mat) is mat
        meshes.append({"primitive": part.geometry.name, "material": mat.name,
                       "transform": {"matrix": m.transform.tolist()}, "dynamic": m.dynamic,
                       "name": m.name})
    return {"rawk_scene": 1, "camera": fields(s.camera),
            "ambient": list(s.ambient), "background": list(s.background), "settings": s.settings,
            "materials": {n: fields(m, ("name", "texture")) for n, m in materials.items()},
            "meshes": meshes,
            "lights": [{"type": "point" if isinstance(l, PointLight) else "ellipsoid", **fields(l)}
                       for l in s.lights]}


def valid_scenes():
    from test_cli import SCENE as cli_scene
    from test_scene import FORMAT_EXAMPLE
    from test_batch import SCENE as batch_scene
    yield "examples/orbit_scene.json", json.loads((ROOT / "examples" / "orbit_scene.json").read_text()), True
    yield "examples/render_model.py", example_module("render_model").STILL_LIFE, True
    yield "README.md", readme_scene(), True
    yield "docs/scene-format.md", json.loads(doc_blocks()[0]), True
    yield "demo (as a scene file)", scene_as_file(demo_scene(lights=20)), True
    yield "tests/test_cli.py", cli_scene, True
    yield "tests/test_batch.py", batch_scene, True
    yield "tests/test_scene.py", FORMAT_EXAMPLE, False       # names a model file the test makes


@pytest.mark.parametrize("name, doc, loads", list(valid_scenes()), ids=lambda v: v if isinstance(v, str) else "")
def test_repository_scenes_validate(name, doc, loads):
    assert schema_errors(SCENE_VALIDATOR, doc) == []
    if loads:
        assert loader_error(doc) is None


def test_the_demo_written_as_a_file_loads_as_the_demo():
    built = demo_scene(lights=20)
    loaded = Scene.from_dict(scene_as_file(built))
    assert loaded.camera.position == built.camera.position
    assert [type(l) for l in loaded.lights] == [type(l) for l in built.lights]
    assert [m.material.name for m in loaded.meshes] == [m.material.name for m in built.meshes]


def valid_jobs():
    from test_batch import orbit_jobs
    yield from orbit_jobs()[:10]
    yield json.loads(doc_blocks()[1])
    yield {"scene": {"rawk_scene": 1}, "depth": "sub/d.EXR", "width": 8, "height": 8}


@pytest.mark.parametrize("job", list(valid_jobs()))
def test_job_lines_validate(job, tmp_path):
    assert schema_errors(JOB_VALIDATOR, job) == []
    (tmp_path / "scene.json").write_text(json.dumps({"rawk_scene": 1}))
    assert len(read_jobs([job], base_dir=tmp_path)) == 1


# --------------------------------------------------------------------------- broken files

def base() -> dict:
    return {"rawk_scene": 1, "camera": {"position": [0, 2, 6], "target": [0, 1, 0]},
            "ambient": {"sky": [0.2, 0.3, 0.4], "ground": [0.05, 0.04, 0.03], "up": [0, 1, 0]},
            "materials": {"m": {"albedo": [0.5, 0.5, 0.5]}},
            "meshes": [{"primitive": "plane", "size": [4, 4], "material": "m"},
                       {"primitive": "sphere", "radius": 0.5, "transform": {"translation": [0, 1, 0]}}],
            "lights": [{"type": "point", "position": [0, 3, 0], "radius": 8},
                       {"type": "ellipsoid", "position": [1, 1, 0], "radii": [2, 1, 1]}]}


def broken(path: str, value) -> dict:
    """``base()`` with the value at a dotted path (list indices as numbers) replaced;
    value None deletes the key, ``**`` merges a dict into the object there."""
    doc = base()
    *parents, last = [int(k) if k.isdigit() else k for k in path.split(".")] if path else [None]
    node = doc
    for key in parents:
        node = node[key]
    if last is None:
        doc.update(value)
    elif value is None:
        del node[last]
    else:
        node[last] = value
    return doc


BROKEN = {
    "unknown top-level key": broken("", {"lihgts": []}),
    "missing rawk_scene": broken("rawk_scene", None),
    "wrong format version": broken("rawk_scene", 2),
    "missing camera target": broken("camera.target", None),
    "unknown camera key": broken("camera.fov", 40),
    "fov_y out of range": broken("camera", {"position": [0, 0, 1], "target": [0, 0, 0], "fov_y": 180}),
    "near not positive": broken("camera", {"position": [0, 0, 1], "target": [0, 0, 0], "near": 0}),
    "position of 2 numbers": broken("camera.position", [0, 2]),
    "position as a string": broken("camera.position", "origin"),
    "negative ambient": broken("ambient", [0, 0, -1]),
    "ambient as a string": broken("ambient", "dim"),
    "hemisphere without ground": broken("ambient.ground", None),
    "negative sky": broken("ambient.sky", [0, -1, 0]),
    "sky of 2 numbers": broken("ambient.sky", [1, 1]),
    "zero up": broken("ambient.up", [0, -0.0, 0]),
    "unknown hemisphere key": broken("ambient.horizon", [0.1, 0.1, 0.1]),
    "materials as a list": broken("materials", []),
    "albedo as a string": broken("materials.m.albedo", "red"),
    "unknown material kind": broken("materials.m.kind", "glass"),
    "opacity above 1": broken("materials.m.opacity", 1.5),
    "negative specular colour": broken("materials.m.specular", [1, -1, 1]),
    "texture as a number": broken("materials.m.texture", 3),
    "material name inside a material": broken("materials.m.name", "m"),
    "meshes as an object": broken("meshes", {}),
    "mesh with neither primitive nor path": broken("meshes.0", {"material": "m"}),
    "mesh with both primitive and path": broken("meshes.0.path", "a.obj"),
    "unknown primitive": broken("meshes.0.primitive", "cube"),
    "another primitive's parameter": broken("meshes.1.extents", [1, 1, 1]),
    "parameter on a model file": broken("meshes.0", {"path": "a.obj", "radius": 1}),
    "zero radius": broken("meshes.1.radius", 0),
    "radius past float32": broken("meshes.1.radius", 5.2e38),
    "two segments": broken("meshes.1.segments", 2),
    "too many segments": broken("meshes.1.segments", 1025),
    "fractional segments": broken("meshes.1.segments", 40.5),
    "plane size of 3": broken("meshes.0.size", [1, 1, 1]),
    "material as a number": broken("meshes.0.material", 3),
    "inline material with an unknown key": broken("meshes.0.material", {"colour": [1, 0, 0]}),
    "dynamic as a string": broken("meshes.0.dynamic", "yes"),
    "name as a number": broken("meshes.0.name", 7),
    "unknown transform key": broken("meshes.1.transform.position", [0, 0, 0]),
    "zero scale": broken("meshes.1.transform.scale", 0),
    "a zero in a scale": broken("meshes.1.transform.scale", [1, -0.0, 1]),
    "rotation as strings": broken("meshes.1.transform.rotation", [0, "90", 0]),
    "matrix with other keys": broken("meshes.1.transform", {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0],
                                                                       [0, 0, 1, 0], [0, 0, 0, 1]],
                                                            "scale": 2}),
    "matrix of 3 rows": broken("meshes.1.transform", {"matrix": [[1, 0, 0, 0]] * 3}),
    "matrix not affine": broken("meshes.1.transform", {"matrix": [[1, 0, 0, 0], [0, 1, 0, 0],
                                                                  [0, 0, 1, 0], [0, 0, 1, 1]]}),
    "light without type": broken("lights.0.type", None),
    "unknown light type": broken("lights.0.type", "area"),
    "light without position": broken("lights.0.position", None),
    "radii on a point light": broken("lights.0.radii", [1, 1, 1]),
    "radius on an ellipsoid light": broken("lights.1.radius", 1),
    "zero radius of a light": broken("lights.0.radius", 0),
    "zero semi-axis": broken("lights.1.radii", [1, 1, 0]),
    "negative intensity": broken("lights.0.intensity", -1),
    "shadows as a number": broken("lights.0.shadows", 1),
    "unknown setting": broken("", {"settings": {"no.such.setting": 1}}),
    "setting out of range": broken("", {"settings": {"shadow.resolution": 8}}),
    "unknown nested setting": broken("", {"settings": {"shadow": {"resolutoin": 512}}}),
    "setting of the wrong choice": broken("", {"settings": {"specular": "fancy"}}),
    "fractional integer setting": broken("", {"settings": {"shadow.resolution": 512.5}}),
}


@pytest.mark.parametrize("name", list(BROKEN))
def test_broken_scenes_fail_the_schema_and_the_loader(name):
    doc = BROKEN[name]
    assert schema_errors(SCENE_VALIDATOR, doc), f"the schema accepts a scene with {name}"
    assert loader_error(doc) is not None, f"the loader accepts a scene with {name}"


def test_the_base_of_the_broken_scenes_is_valid():
    assert schema_errors(SCENE_VALIDATOR, base()) == [] and loader_error(base()) is None


BROKEN_JOBS = {
    "unknown key": {"scene": "scene.json", "out": "a.png", "frame": 3},
    "no scene": {"out": "a.png"},
    "no output": {"scene": "scene.json"},
    "scene as a number": {"scene": 3, "out": "a.png"},
    "wrong suffix": {"scene": "scene.json", "out": "a.jpg"},
    "JPEG for depth": {"scene": "scene.json", "depth": "d.jpg"},
    "absolute output": {"scene": "scene.json", "out": "/tmp/a.png"},
    "output outside the folder": {"scene": "scene.json", "out": "../a.png"},
    "output named by its suffix only": {"scene": "scene.json", "out": "sub/.png"},
    "zero width": {"scene": "scene.json", "out": "a.png", "width": 0},
    "width as a string": {"scene": "scene.json", "out": "a.png", "width": "320"},
    "unknown camera key": {"scene": "scene.json", "out": "a.png", "camera": {"fov": 40}},
    "camera fov_y out of range": {"scene": "scene.json", "out": "a.png", "camera": {"fov_y": 0}},
    "unknown setting": {"scene": "scene.json", "out": "a.png", "settings": {"spec": "rgb"}},
    "broken inline scene": {"scene": {"rawk_scene": 1, "ambient": [0, 0]}, "out": "a.png"},
}


@pytest.mark.parametrize("name", list(BROKEN_JOBS))
def test_broken_job_lines_fail_the_schema_and_the_loader(name, tmp_path):
    job = BROKEN_JOBS[name]
    assert schema_errors(JOB_VALIDATOR, job), f"the schema accepts a job line with {name}"
    (tmp_path / "scene.json").write_text(json.dumps({"rawk_scene": 1}))
    with pytest.raises((SceneError, SettingsError)):
        read_jobs([job], base_dir=tmp_path)


# --------------------------------------------------------------------------- property

# What the loader refuses and a schema cannot see: relations between values, a primitive
# too small for its triangles to have area in float32, a singular matrix, and integers
# written with a zero fraction (JSON Schema cannot tell 40.0 from 40).
LOADER_ONLY = re.compile(r"2 \* radius|has no valid triangles|singular matrix|expected an integer in")

# Mostly values of about the right shape, many on a boundary, so that both loading and
# refusing are common; now and then anything.
def bounds(schema) -> set[float]:
    """Every bound in the scene schema, so a wrong one is probed from both sides."""
    found = set()
    if isinstance(schema, dict):
        for key, value in schema.items():
            if key in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
                found.add(value)
            found |= bounds(value)
    elif isinstance(schema, list):
        for value in schema:
            found |= bounds(value)
    return found


EDGES = sorted({x + d for b in bounds(SCENE_SCHEMA) for x in (b, math.nextafter(b, math.inf),
                                                             math.nextafter(b, -math.inf))
                for d in (-1, 0, 1)} | {-0.0, 40.0, 3.5e38})
numbers = st.one_of(st.sampled_from(EDGES), st.integers(-2, 1100), st.floats(-5, 200))
triples = st.lists(numbers, min_size=3, max_size=3)
names = st.sampled_from(["point", "ellipsoid", "plane", "box", "sphere", "cylinder", "capsule",
                         "opaque", "skin", "transparent", "m", "radius", "height", "segments",
                         "size", "extents", "radii", "scale", "rotation", "translation", "type"])
anything = st.recursive(st.one_of(numbers, st.booleans(), names, st.none()),
                        lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                st.dictionaries(names, inner, max_size=3)),
                        max_leaves=8)
transforms = st.one_of(
    st.fixed_dictionaries({}, optional={"translation": triples, "rotation": triples,
                                        "scale": st.one_of(numbers, triples)}),
    st.builds(lambda rows, last: {"matrix": rows + [last]},
              st.lists(st.lists(numbers, min_size=4, max_size=4), min_size=3, max_size=3),
              st.sampled_from([[0, 0, 0, 1], [0, 0, 0, 2], [0, 0, 0]])))
values = st.one_of(numbers, triples, st.lists(st.floats(0.01, 10), min_size=3, max_size=3),
                   st.lists(numbers, min_size=2, max_size=4), names,
                   st.booleans(), transforms, anything)
# Keys whose values meet no other value's rule (near/far, target/up and material names do).
PATHS = ["camera.fov_y", "materials.m.albedo", "materials.m.specular", "materials.m.kind",
         "materials.m.opacity", "materials.m.specular_power", "meshes.0.size", "meshes.1.radius",
         "meshes.1.segments", "meshes.1.transform", "meshes.1.transform.scale",
         "meshes.1.height", "meshes.1.primitive", "lights.0.radius", "lights.0.type",
         "lights.1.radii", "lights.1.rotation", "lights.0.shadows", "lights.0.color", "ambient",
         "ambient.sky", "ambient.ground", "ambient.up", "ambient.horizon",
         "background", "rawk_scene", "meshes.1.dynamic", "lights.0.radii", "lights.1.radius",
         "meshes.0.extents", "meshes.1.size", "lights.0.intensity", "meshes.0.segments"]


@seed(20261217)
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(PATHS), values), min_size=1, max_size=2))
# Found by the search: a scale one float64 ulp past float32's range, which the schema of
# transform.scale did not bound as the loader does.
@example([("meshes.1.transform.scale", -3.402823466385289e+38)])
def test_a_perturbed_scene_loads_exactly_when_it_validates(changes):
    doc = base()
    for path, value in changes:
        *parents, last = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = doc
        for key in parents:
            if isinstance(node, dict) and key in node or isinstance(node, list) and key < len(node):
                node = node[key]
            else:
                node = None
        if isinstance(node, dict):
            node[last] = value
    error, errors = loader_error(doc), schema_errors(SCENE_VALIDATOR, doc)
    if error is None:
        assert errors == [], f"the loader loads {doc} but the schema says {errors}"
    elif not errors:
        assert LOADER_ONLY.search(error), f"the schema accepts {doc}, the loader says {error}"
