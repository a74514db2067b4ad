"""Property tests: any input to the scene loader or the settings parser either loads or
raises the documented error type -- never anything else -- and a scene that loads renders
finite on every light path. Fixed seed, bounded examples."""
from __future__ import annotations

import json
import warnings

import numpy as np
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


def lit_scene():
    """A floor and a sphere under one to four lights of every type, their numbers drawn from
    the ordinary and the extreme (up to fp32's edge)."""
    coord = st.one_of(st.floats(-5, 5), st.sampled_from([0.0, 1e-30, 1e30, -1e30, 3e38, -3e38]))
    vec = st.lists(coord, min_size=3, max_size=3)
    reach = st.sampled_from([1e-6, 0.5, 5.0, 1e4, 1e30])
    extra = {"shadows": st.booleans(), "intensity": st.sampled_from([0.0, 1.0, 1e4])}
    light = st.one_of(
        st.fixed_dictionaries({"type": st.just("point"), "position": vec, "radius": reach}, optional=extra),
        st.fixed_dictionaries({"type": st.just("spot"), "position": vec, "direction": vec, "radius": reach,
                               "outer_angle": st.sampled_from([1e-3, 10.0, 45.0, 89.999]),
                               "inner_angle": st.sampled_from([0.0, 1e-3, 5.0])}, optional=extra),
        st.fixed_dictionaries({"type": st.just("directional"), "direction": vec}, optional=extra),
        st.fixed_dictionaries({"type": st.just("ellipsoid"), "position": vec,
                               "radii": st.lists(st.sampled_from([1e-4, 0.5, 2.0, 1e5]), min_size=3, max_size=3)},
                              optional=extra))
    return st.fixed_dictionaries({
        "rawk_scene": st.just(1),
        "camera": st.just({"position": [0, 2, 6], "target": [0, 1, 0]}),
        "meshes": st.just([{"primitive": "plane", "size": [4, 4]},
                           {"primitive": "sphere", "radius": 0.5, "transform": {"translation": [0, 1, 0]}}]),
        "lights": st.lists(light, min_size=1, max_size=4)})


@seed(20261222)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(lit_scene())
# Found by a longer search: a view-space centre past fp32's range warned when the tiled pass packed it.
@example({"rawk_scene": 1, "camera": {"position": [0, 2, 6], "target": [0, 1, 0]},
          "lights": [{"type": "point", "position": [-1.0, 3e38, 3e38], "radius": 1e4}]})
# Found on NVIDIA: such a centre made the box path's light volume NaN, and a radius past
# ~7e12 m the unit-sphere map's inverse.
@example({"rawk_scene": 1, "camera": {"position": [0, 2, 6], "target": [0, 1, 0]},
          "meshes": [{"primitive": "plane", "size": [4, 4]}],
          "lights": [{"type": "point", "position": [0.0, -3e38, -3e38], "radius": 1e-6},
                     {"type": "point", "position": [0.0, 0.0, 0.0], "radius": 1e30}]})
def test_a_scene_that_loads_renders_finite_and_warns_nothing_on_every_light_path(gl_ctx, data):
    try:
        scene = rawk.Scene.from_dict(data, source="fuzz.json")
    except rawk.SceneError:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for bounds in ("gs", "tiled", "compute"):
            with rawk.Renderer(16, 12, settings=Settings(light_bounds=bounds), ctx=gl_ctx, strict_gl=True) as r:
                frame = r.render(scene, outputs=("hdr",))
            assert np.isfinite(frame.hdr).all(), bounds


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
