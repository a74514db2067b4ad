"""Hemisphere ambient light (docs/scene-format.md, "Ambient light"): A(N) = ground + (sky −
ground)(1 + N·up)/2 on every path that adds ambient (resolve, forward, the skin passes, the
CPU reference), against the closed form at the analytic normal; a colour and a hemisphere
with sky = ground render the same frame bit for bit; bad values are refused naming them."""
from __future__ import annotations

import json

import numpy as np
import pytest

import rawk
from rawk.errors import SceneError
from rawk.meshes import primitive
from rawk.reference import render_reference

from conftest import pixel_rays

SKY = np.array([0.9, 0.6, 0.3])
GROUND = np.array([0.05, 0.2, 0.5])
UP = np.array([0.5, 1.0, -0.3]) / np.linalg.norm([0.5, 1.0, -0.3])   # tilted: not a view axis
HEMISPHERE = {"sky": SKY.tolist(), "ground": GROUND.tolist(), "up": [0.5, 1.0, -0.3]}
ALBEDO = np.array([0.8, 0.7, 0.5])
CAMERA = dict(position=(0.8, 1.1, 3.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=40.0)
W = H = 48
# Light that switches the skin passes on (they skip a frame without a light buffer) but
# reaches none of the visible sphere: its volume ends 1.5 from (0, 0, -3), behind it.
HIDDEN = rawk.PointLight(position=(0.0, 0.0, -3.0), radius=1.5)


def closed_form(normals: np.ndarray) -> np.ndarray:
    """albedo · A(N), written out here apart from rawk's own."""
    return ALBEDO * (GROUND + (SKY - GROUND) * ((1.0 + normals @ UP) / 2.0)[..., None])


def sphere_normals() -> tuple[np.ndarray, np.ndarray]:
    """The unit sphere's normal where each pixel's ray meets it (H, W, 3), and the pixels
    whose ray meets it at least 17° inside the outline, where the 128-segment mesh covers
    the pixel too."""
    rays = pixel_rays(CAMERA["position"], CAMERA["target"], CAMERA["up"], CAMERA["fov_y"], W, H)
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    o = np.asarray(CAMERA["position"], np.float64)
    b = d @ o
    disc = b * b - (o @ o - 1.0)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    n = o + t[..., None] * d
    inside = (disc > 0) & (-(d * n).sum(axis=-1) > 0.3)
    return n, inside


def sphere_scene(ambient, kind: str = "opaque", lights=(), **material) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(near=0.5, far=10.0, **CAMERA), ambient=ambient)
    scene.add_mesh(primitive("sphere", radius=1.0, segments=128),
                   material=rawk.Material(albedo=tuple(ALBEDO), kind=kind, **material))
    for light in lights:
        scene.add_light(light)
    return scene


# The mesh's interpolated normals are up to 1.2e-3 (0.1°) off the sphere's at these pixels
# (measured by the reference), so albedo · A is up to |albedo (sky − ground) / 2| · 1.2e-3
# = 4.1e-4 off the closed form on any path.
FACETS = 5e-4
# Each path that adds ambient light: (material kind, lights, settings, the stage that adds
# it, the tolerance against the closed form). Forward shading: the facets only (measured
# 3.4e-4). The G-buffer: its fp16 normal and albedo add up to 3e-4 (measured 4.0e-4 in all,
# the skin passes the same); compact, the albedo's 8-bit gamma-2 code (0.7 is stored as
# 0.6977: 2.1e-3 of albedo · A; measured 1.3e-3).
PATHS = {
    "prepass": ("opaque", (), {}, "resolve", 1e-3),
    "compact": ("opaque", (), {"gbuffer": "compact"}, "resolve", 3e-3),
    "forward": ("opaque", (), {"pipeline": "forward"}, "forward", FACETS),
    "skin jittered": ("skin", (HIDDEN,), {"sss.mode": "jittered"}, "skin", 1e-3),
    "skin separable": ("skin", (HIDDEN,), {"sss.mode": "separable"}, "skin", 1e-3),
}


@pytest.mark.parametrize("path", list(PATHS))
def test_an_ambient_only_sphere_is_albedo_times_the_hemisphere_at_its_normal(render, path):
    kind, lights, settings, stage, tolerance = PATHS[path]
    frame = render(sphere_scene(HEMISPHERE, kind, lights), W, H,
                   **{k.replace(".", "__"): v for k, v in settings.items()})
    assert stage in frame.stats["stages"]
    n, inside = sphere_normals()
    assert inside.sum() > 300 and np.isfinite(frame.depth[inside]).all()
    error = np.abs(frame.hdr[inside] - closed_form(n[inside])).max()
    assert error < tolerance, error
    # The hemisphere shows: the sky side and the ground side differ far beyond that.
    spread = np.ptp(frame.hdr[inside][:, 0])
    assert spread > 0.3, spread


def test_the_reference_is_the_closed_form_and_agrees_with_the_gpu(render):
    scene = sphere_scene(HEMISPHERE)
    ref = render_reference(scene, W, H)
    n, inside = sphere_normals()
    error = np.abs(ref.hdr[inside] - closed_form(n[inside])).max()
    assert error < FACETS, error                           # measured 3.4e-4
    # At its own normals (frame.normal, float32) the reference is the closed form.
    own = np.abs(ref.hdr[inside] - closed_form(ref.normal[inside].astype(np.float64))).max()
    assert own < 1e-6, own                                 # measured 3.8e-8
    # The GPU on the same facets: forward in fp32 (measured 2.4e-7), prepass through the
    # G-buffer's fp16 normal and albedo (measured 2.2e-4).
    for settings, tolerance in (({"pipeline": "forward"}, 2e-6), ({}, 5e-4)):
        gpu = render(scene, W, H, **settings)
        hit = np.isfinite(ref.depth) & np.isfinite(gpu.depth)
        assert hit.sum() > 0.99 * np.isfinite(ref.depth).sum()
        gap = np.abs(ref.hdr[hit] - gpu.hdr[hit]).max()
        assert gap < tolerance, (settings, gap)


def test_a_blended_plane_is_lit_by_the_hemisphere_in_world_space(render):
    """A transparent plane (N = +y) at opacity 0.5 over the black background: half of
    albedo · A(+y), from the forward shader of blended objects."""
    top = dict(position=(0.0, 4.0, 1.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=30.0)
    scene = rawk.Scene(camera=rawk.Camera(near=0.5, far=10.0, **top), ambient=HEMISPHERE)
    scene.add_mesh(primitive("plane", size=[2.0, 2.0]), material=rawk.Material(
        albedo=tuple(ALBEDO), kind="transparent", opacity=0.5))
    frame = render(scene, 16, 16)
    assert "transparent" in frame.stats["stages"]
    covered = frame.hdr.max(axis=-1) > 0
    assert covered.mean() > 0.3
    expected = 0.5 * closed_form(np.array([0.0, 1.0, 0.0]))
    error = np.abs(frame.hdr[covered] - expected).max()
    assert error < 1e-6, error      # float32 throughout (measured 1.5e-8)


def test_the_hemisphere_follows_the_normal_map(render):
    """A constant tilted normal map (the plane's T = +x, B = -z, N = +y: test_gltf_materials)
    turns the normal the hemisphere is evaluated at."""
    texel = np.array([60, 200, 200])     # tilted away from UP: A changes by 0.15
    t = 2.0 * texel / 255.0 - 1.0
    mapped = np.array([t[0], t[2], -t[1]]) / np.linalg.norm(t)
    top = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=30.0)
    scene = rawk.Scene(camera=rawk.Camera(near=0.5, far=10.0, **top), ambient=HEMISPHERE)
    scene.add_mesh(primitive("plane", size=[2.0, 2.0]), material=rawk.Material(
        albedo=tuple(ALBEDO), normal_map=np.tile(np.array([*texel, 255], np.uint8), (2, 2, 1))))
    frame, ref = render(scene, 24, 24), render_reference(scene, 24, 24)
    hit = np.isfinite(frame.depth) & np.isfinite(ref.depth)
    assert hit.mean() > 0.3
    expected = closed_form(mapped)
    # The G-buffer's fp16 normal and albedo (measured 1.7e-4); the reference in float64
    # (measured 1.5e-8).
    np.testing.assert_allclose(frame.hdr[hit], np.tile(expected, (hit.sum(), 1)), rtol=0, atol=1e-3)
    np.testing.assert_allclose(ref.hdr[hit], np.tile(expected, (hit.sum(), 1)), rtol=0, atol=1e-7)
    flat = closed_form(np.array([0.0, 1.0, 0.0]))
    assert np.abs(expected - flat).max() > 0.05       # the map matters


# --------------------------------------------------------------------------- a colour


COLOUR = (0.3, 0.25, 0.2)
SAME = {"sky": list(COLOUR), "ground": list(COLOUR), "up": [0.5, 1.0, -0.3]}
LIT = (rawk.PointLight(position=(1.0, 1.5, 1.5), radius=4.0, intensity=1.5),
       rawk.SpotLight(position=(-1.5, 1.0, 1.0), direction=(1.0, -0.5, -0.6), radius=5.0))


# Resolve's emission variant (ambient times occlusion) and the blended path besides PATHS.
MATERIALS = {"emissive": {"emissive": (0.1, 0.0, 0.2)}, "transparent": {"opacity": 0.5}}


@pytest.mark.parametrize("path", [*PATHS, *MATERIALS])
def test_a_colour_and_an_even_hemisphere_render_the_same_frame(render, path):
    kind, _, settings, _, _ = PATHS.get(path, ("opaque", (), {}, "", 0))
    kind = "transparent" if path == "transparent" else kind
    settings = {k.replace(".", "__"): v for k, v in settings.items()}

    def frame(ambient):
        return render(sphere_scene(ambient, kind, LIT, **MATERIALS.get(path, {})), 32, 32,
                      **settings)

    a, b = frame(list(COLOUR)), frame(SAME)
    assert isinstance(sphere_scene(SAME).ambient, rawk.HemisphereAmbient)
    for name in ("hdr", "color", "depth"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.hdr.max(axis=-1) > 0).mean() > 0.3 and a.hdr.max() > 0.1
    # ... and not because the ambient is ignored: another colour changes the frame.
    assert not np.array_equal(frame([0.1, 0.25, 0.2]).hdr, a.hdr)


def test_the_reference_renders_a_colour_and_an_even_hemisphere_alike():
    a, b = (render_reference(sphere_scene(amb, lights=LIT), 24, 24) for amb in (COLOUR, SAME))
    assert np.array_equal(a.hdr, b.hdr)


# --------------------------------------------------------------------------- values


def test_values_are_normalised():
    scene = rawk.Scene(ambient=[0.1, 0.2, 0.3])
    assert scene.ambient == (0.1, 0.2, 0.3)
    scene.ambient = {"sky": [1, 1, 1], "ground": np.array([0, 0.5, 0])}
    assert scene.ambient == rawk.HemisphereAmbient(sky=(1, 1, 1), ground=(0, 0.5, 0), up=(0, 1, 0))
    scene.ambient = rawk.HemisphereAmbient(sky=(1, 1, 1), ground=(0, 0, 0), up=(0, 0, -4))
    assert scene.ambient.up == (0, 0, -1)
    loaded = rawk.Scene.from_dict({"rawk_scene": 1, "ambient": HEMISPHERE})
    assert loaded.ambient.up == pytest.approx(tuple(UP), abs=1e-15)
    assert loaded.ambient.sky == tuple(SKY) and loaded.ambient.ground == tuple(GROUND)


def scene_with(ambient) -> dict:
    return {"rawk_scene": 1, "ambient": ambient}


@pytest.mark.parametrize("doc, expected", [
    (scene_with({"sky": [1, 1], "ground": [0, 0, 0]}),
     "$.ambient.sky: expected a list of 3 numbers (a finite number >= 0 each), got [1, 1]"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, -1]}),
     "$.ambient.ground[2]: expected a finite number >= 0, got -1"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, 2e4]}),
     "$.ambient.ground[2]: expected at most 10000"),
    ('{"rawk_scene": 1, "ambient": {"sky": [0, NaN, 0], "ground": [0, 0, 0]}}',
     "$.ambient.sky[1]: expected a finite number, got NaN"),
    (scene_with("bright"), "$.ambient: expected a list of 3 numbers (a finite number >= 0 "
                           "each) or an object of 'sky', 'ground' and 'up', got \"bright\""),
    (scene_with([0.1, 0.1]), "$.ambient: expected a list of 3 numbers (a finite number >= 0 "
                             "each), got [0.1, 0.1]"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, 0], "upp": [0, 1, 0]}),
     "$.ambient.upp: unknown key (did you mean 'up'?); expected one of 'sky', 'ground', 'up'"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, 0], "the horizon": 1}),
     "$.ambient[\"the horizon\"]: unknown key; expected one of 'sky', 'ground', 'up'"),
    (scene_with({"sky": [1, 1, 1]}), "$.ambient: missing required key 'ground'"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, 0], "up": [0, 0, 0]}),
     "$.ambient.up: expected a non-zero direction, got [0, 0, 0]"),
    (scene_with({"sky": [1, 1, 1], "ground": [0, 0, 0], "up": [0, "1", 0]}),
     "$.ambient.up[1]: expected a finite number, got \"1\""),
])
def test_bad_values_in_a_file_name_the_key(tmp_path, doc, expected):
    path = tmp_path / "scene.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    with pytest.raises(SceneError) as info:
        rawk.Scene.load(path)
    assert str(info.value).startswith(f"{path}: {expected}"), str(info.value)


def test_bad_values_in_python_name_the_field():
    with pytest.raises(SceneError, match=r"^Scene\.ambient\.up: expected a non-zero direction"):
        rawk.Scene(ambient={"sky": (1, 1, 1), "ground": (0, 0, 0), "up": (0, -0.0, 0)})
    with pytest.raises(SceneError, match=r"^Scene\.ambient\.sky\[0\]: expected a finite number "
                                         r">= 0, got NaN"):
        rawk.Scene().ambient = {"sky": (float("nan"), 1, 1), "ground": (0, 0, 0)}
    with pytest.raises(SceneError, match=r"^Scene\.ambient: expected a list of 3 numbers .* or "
                                         r"an object of 'sky', 'ground' and 'up', got 0\.5"):
        rawk.Scene(ambient=0.5)
    with pytest.raises(SceneError, match=r"^HemisphereAmbient\.ground\[1\]: expected a finite "
                                         r"number >= 0, got -1"):
        rawk.HemisphereAmbient(sky=(1, 1, 1), ground=(0, -1, 0))
