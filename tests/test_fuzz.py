"""Property tests: any input to the scene loader or the settings parser either loads or
raises the documented error type -- never anything else. Fixed seed, bounded examples."""
from __future__ import annotations

import json

from hypothesis import HealthCheck, example, given, seed, settings
from hypothesis import strategies as st

import rawk
from rawk.settings import Settings, options

KEYS = ["rawk_scene", "camera", "ambient", "background", "materials", "meshes", "lights", "settings",
        "position", "target", "up", "fov_y", "near", "far", "albedo", "specular", "specular_power",
        "kind", "opacity", "primitive", "size", "radius", "extents", "height", "material", "transform",
        "translation", "rotation", "scale", "matrix", "path", "dynamic", "type", "radii", "color",
        "intensity", "shadows", "floor", "skin", "point", "ellipsoid", "plane", "sphere", "box"]

scalars = st.one_of(st.none(), st.booleans(), st.integers(-3, 3), st.sampled_from([0.0, -1.0, 1e308, 0.5, 2.0]),
                    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(KEYS), st.text(max_size=4))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(st.sampled_from(KEYS), inner, max_size=5)),
                      max_leaves=25)


def plausible_scene():
    """Mostly-valid scenes with one part perturbed, so the loader's deep paths are reached."""
    base = {"rawk_scene": 1,
            "camera": {"position": [0, 2, 6], "target": [0, 1, 0]},
            "materials": {"floor": {"albedo": [0.5, 0.5, 0.5]}},
            "meshes": [{"primitive": "plane", "size": [4, 4], "material": "floor"},
                       {"primitive": "sphere", "radius": 0.5, "transform": {"translation": [0, 1, 0]}}],
            "lights": [{"type": "point", "position": [0, 3, 0], "radius": 8},
                       {"type": "ellipsoid", "position": [1, 1, 0], "radii": [2, 1, 1]}]}
    paths = [("camera", "fov_y"), ("materials", "floor", "albedo"), ("meshes", 0, "size"),
             ("meshes", 1, "radius"), ("meshes", 1, "transform"), ("lights", 0, "radius"),
             ("lights", 1, "radii"), ("lights", 1, "type"), ("settings",), ("meshes", 0, "material"),
             ("ambient",), ("lights", 0, "color")]

    @st.composite
    def build(draw):
        data = json.loads(json.dumps(base))
        for _ in range(draw(st.integers(1, 3))):
            path = draw(st.sampled_from(paths))
            node = data
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = draw(values)
        return data
    return build()


@seed(20261212)
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(values, plausible_scene()))
# Found by the search when other test modules were imported first (Hypothesis draws constants
# from loaded modules, so what it tries depends on collection): kept so every run checks it.
@example({"rawk_scene": 1, "meshes": [{"primitive": "sphere", "radius": 5.2e38}]})
def test_scene_loader_loads_or_raises_scene_error(data):
    try:
        scene = rawk.Scene.from_dict(data, source="fuzz.json")
    except rawk.SceneError as e:
        assert str(e).startswith("fuzz.json"), str(e)
    else:
        assert isinstance(scene, rawk.Scene)


KNOWN = [k for k, _ in options()]


@seed(20261212)
@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.one_of(st.sampled_from(KNOWN), st.text(max_size=8)), scalars, max_size=4))
def test_settings_parse_or_raise_settings_error(mapping):
    try:
        s = Settings.from_dict(mapping)
    except rawk.SettingsError:
        pass
    else:
        for key, value in mapping.items():
            if key != "preset":
                assert s.get(key) == value or str(s.get(key)) == str(value) or float(s.get(key)) == float(value)
