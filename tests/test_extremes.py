"""Stability at the extremes: every case against the exact reference or a stated property,
and never a NaN or Inf in what is read back. The failure modes behind each case are
described in docs/NUMERICS.md."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import attenuation, pixel_rays, plane_hits

import rawk
from rawk.meshes import Geometry, primitive
from rawk.reference import render_reference
from rawk.scene import transform_matrix

TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
EXACT = {"specular": "rgb", "light_buffer": "rgba32f"}


def finite(frame):
    assert np.isfinite(frame.hdr).all(), "NaN/Inf in frame.hdr"
    assert not np.isnan(frame.depth).any()
    return frame


def plane(camera=TOP, albedo=(0.5, 0.5, 0.5), specular=0.0, power=16.0, size=20.0, **cam):
    scene = rawk.Scene(camera=rawk.Camera(**{**camera, **cam}))
    scene.add_mesh(primitive("plane", size=[size, size]),
                   material=rawk.Material(albedo=albedo, specular=specular, specular_power=power))
    return scene


def close_to_reference(frame, scene, atol, w, h, frac=1.0):
    ref = render_reference(scene, w, h).hdr
    ok = np.abs(frame.hdr - ref) <= atol + 1e-3 * np.abs(ref)
    assert ok.all(axis=-1).mean() >= frac, np.abs(frame.hdr - ref).max()


# -- specular power and the N.L / N.H edge cases -----------------------------------------
@pytest.mark.parametrize("power", [0.0, 1.0, 2048.0])
def test_specular_power_matches_the_reference(render, power):
    scene = plane(specular=0.5, power=power)
    scene.add_light(rawk.PointLight(position=(0.4, 1.0, 0.2), radius=3.0, intensity=1.5))
    frame = finite(render(scene, 48, 48, **EXACT))
    # n = 2048: a sub-pixel highlight; fp16 normals (0.02 deg) move its peak by a few %.
    close_to_reference(frame, scene, 2e-3, 48, 48, frac=0.995 if power > 1000 else 1.0)


def test_specular_power_1e6_is_finite_and_clamped_like_the_documented_limit(render):
    """fp16 G-buffer: powers above 65504 are stored as 65504 (documented); never NaN."""
    images = []
    for power in (1e6, 65504.0):
        scene = plane(specular=1.0, power=power)
        scene.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=3.0))
        images.append(finite(render(scene, 32, 32, **EXACT)).hdr)
    np.testing.assert_array_equal(images[0], images[1])


def test_n_dot_l_zero_and_negative_give_no_light(render):
    """A light exactly in the plane (N.L = 0) and one below it (N.L < 0): black, not NaN."""
    scene = plane(specular=1.0, power=0.0)        # n = 0 is where pow(0, 0) would be NaN
    scene.add_light(rawk.PointLight(position=(1.0, 0.0, 0.0), radius=3.0, intensity=5.0))
    scene.add_light(rawk.PointLight(position=(-1.0, -0.5, 0.0), radius=3.0, intensity=5.0))
    frame = finite(render(scene, 32, 32, **EXACT))
    assert frame.hdr.max() == 0.0


# -- lights at, in and around things -----------------------------------------------------
def test_receiver_exactly_at_a_light_centre(render):
    scene = plane()
    # The pixel centre nearest the image centre hits the plane at (x, 0, z); put a light there.
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], 33, 33)
    p, _ = plane_hits(TOP["position"], rays)
    scene.add_light(rawk.PointLight(position=tuple(p[16, 16]), radius=1.0))
    frame = finite(render(scene, 33, 33, **EXACT))
    # Stated property: a receiver at the centre is lit head-on (N.L = 1, Att = 1).
    np.testing.assert_allclose(frame.hdr[16, 16], [0.5, 0.5, 0.5], rtol=1e-3)
    close_to_reference(frame, scene, 2e-3, 33, 33)


def test_light_inside_a_mesh_and_camera_inside_a_light(render):
    scene = plane(camera=dict(position=(0.0, 1.0, 3.0), target=(0.0, 0.0, 0.0), up=(0, 1, 0), fov_y=60.0))
    scene.add_mesh(primitive("box", extents=[1, 1, 1]), material=rawk.Material(albedo=(0.8, 0.3, 0.3)),
                   transform=transform_matrix((0, 0.5, 0)))
    scene.add_light(rawk.PointLight(position=(0, 0.5, 0), radius=2.0, intensity=3.0))     # in the box
    scene.add_light(rawk.PointLight(position=(0, 1.0, 3.0), radius=5.0, intensity=0.5))   # around the eye
    for bounds in ("gs", "fullscreen", "tiled"):
        frame = finite(render(scene, 48, 36, light_bounds=bounds, **EXACT))
        close_to_reference(frame, scene, 3e-3, 48, 36, frac=0.995)   # silhouette pixels


@pytest.mark.parametrize("intensity", [0.0, 1e4])
def test_light_colour_zero_and_hdr(render, intensity):
    scene = plane(specular=0.3, power=32)
    scene.add_light(rawk.PointLight(position=(0.2, 1.0, 0.0), radius=3.0, intensity=intensity))
    frame = finite(render(scene, 32, 32, **EXACT))
    assert np.isfinite(frame.color).all()
    if intensity == 0:
        assert frame.hdr.max() == 0.0 and "lighting" not in frame.stats["stages"]
    else:
        close_to_reference(frame, scene, 1e-4 * intensity, 32, 32)


def test_near_black_albedo_under_coloured_lights_keeps_its_highlight(render):
    """RGB = 0 in the light buffer (black albedo does not matter: RGB is irradiance), but a
    diffuse-free pixel with a highlight: the chromaticity epsilon keeps it finite."""
    scene = plane(albedo=(1e-4, 1e-4, 1e-4), specular=1.0, power=64)
    scene.add_light(rawk.PointLight(position=(-0.5, 0.7, 0), radius=3.0, color=(1, 0, 0)))
    scene.add_light(rawk.PointLight(position=(0.5, 0.7, 0), radius=3.0, color=(0, 0, 1)))
    lum = finite(render(scene, 32, 32, specular="luminance", light_buffer="rgba32f"))
    rgb = finite(render(scene, 32, 32, **EXACT))
    assert rgb.hdr.max() > 0.1
    # Luminance of the rebuilt specular is right up to epsilon, only its hue is approximate.
    w = np.array([0.2126, 0.7152, 0.0722])
    np.testing.assert_allclose(lum.hdr @ w, rgb.hdr @ w, rtol=0.02, atol=1e-4)


# -- many tiny lights and the light-buffer formats ----------------------------------------
def tiny_lights_scene(n=10000, each=1e-4):
    scene = plane(albedo=(1, 1, 1))
    for _ in range(n):
        scene.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=100.0, intensity=each))
    return scene


def test_ten_thousand_tiny_lights_in_each_format(render):
    """Sum of 10,000 x 1e-4 lights at the pixel under them (exact: Att * N.L * 1 = ~1)."""
    scene = tiny_lights_scene()
    one = plane(albedo=(1, 1, 1))
    one.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=100.0, intensity=1.0))
    exact = finite(render(one, 17, 17, light_buffer="rgba32f")).hdr[8, 8, 0]
    got = {fmt: finite(render(scene, 17, 17, light_buffer=fmt)).hdr[8, 8, 0]
           for fmt in ("rgba8", "rgba16f", "rgba32f")}
    assert abs(got["rgba32f"] - exact) < 1e-3 * exact          # fp32 holds it
    # Documented limits: fp16 stops growing once half an ulp of the sum exceeds 1e-4
    # (at 0.125-0.25), RGBA8 rounds every 1e-4 increment to 0.
    assert 0.06 <= got["rgba16f"] <= 0.26
    assert got["rgba8"] == 0.0


def test_rgba8_light_buffer_clamps_at_one(render):
    scene = plane(albedo=(1, 1, 1))
    scene.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=5.0, intensity=4.0))
    got = finite(render(scene, 9, 9, light_buffer="rgba8")).hdr[4, 4]
    np.testing.assert_allclose(got, [1.0, 1.0, 1.0], atol=1 / 255)


def test_an_invalid_light_is_refused_on_the_cpu_and_never_reaches_the_frame():
    with pytest.raises(rawk.SceneError, match=r"position\[1\]: expected a finite number"):
        rawk.PointLight(position=(0.0, float("nan"), 0.0))
    light = rawk.PointLight(position=(0.0, 1.0, 0.0))
    with pytest.raises(rawk.SceneError, match="intensity"):
        light.intensity = float("inf")
    assert light.intensity == 1.0                  # the old value stays


# -- degenerate ellipsoids ----------------------------------------------------------------
def test_thin_slab_ellipsoid_is_finite_and_exact(render):
    light = rawk.EllipsoidLight(position=(0.0, 0.5, 0.0), radii=(2.0, 2.0, 2e-4), rotation=(90, 0, 0),
                                intensity=1.0)    # 1:1:1e-4, the thin axis along y: a slab over the plane
    scene = plane(albedo=(1, 1, 1))
    scene.add_light(light)
    frame = finite(render(scene, 32, 32, **EXACT))
    assert frame.hdr.max() == 0.0                  # the slab does not reach y = 0
    light.position = (0.0, 1e-4, 0.0)              # now it grazes the plane
    frame = finite(render(scene, 32, 32, **EXACT))
    assert frame.hdr.max() > 0
    close_to_reference(frame, scene, 2e-3, 32, 32)


def test_zero_radius_is_a_clear_error():
    with pytest.raises(rawk.SceneError, match=r"radii\[2\]: expected a finite number > 0, got 0"):
        rawk.EllipsoidLight(position=(0, 0, 0), radii=(1, 1, 0))
    with pytest.raises(rawk.SceneError, match="radius"):
        rawk.PointLight(position=(0, 0, 0), radius=0.0)


# -- shadows at the near plane and at the far radius ----------------------------------------
@pytest.mark.parametrize("where", ["near", "far"])
def test_occluders_at_the_near_plane_and_at_the_far_radius(render, where):
    """A small occluder almost touching the light, or just inside its radius: the plane below
    is shadowed where the exact visibility says so."""
    # The light is off to the side so the shadow falls beside the occluder, not under it.
    centre = np.array([-1.0, 1.6, 0.0])
    scene = plane(albedo=(1, 1, 1))
    # "far": the occluder at 0.8 and the receiver at ~0.95 of the light's radius.
    radius = 2.6 if where == "near" else 2.1
    light = scene.add_light(rawk.PointLight(position=tuple(centre), radius=radius, intensity=2.0, shadows=True))
    towards = -centre / np.linalg.norm(centre)
    at, r = (centre + 0.02 * towards, 0.004) if where == "near" else (np.array([0.0, 0.25, 0.0]), 0.2)
    scene.add_mesh(primitive("sphere", radius=r), material=rawk.Material(), transform=transform_matrix(tuple(at)))
    frame = finite(render(scene, 64, 64, **EXACT))
    ref = render_reference(scene, 64, 64)
    light.shadows = False
    plain = render(scene, 64, 64, **EXACT).hdr
    shadowed_gpu = frame.hdr[..., 0] < 0.5 * plain[..., 0]
    shadowed_ref = ref.hdr[..., 0] < 0.5 * plain[..., 0]
    assert shadowed_ref.sum() > 12
    assert (shadowed_gpu != shadowed_ref).mean() < 0.02


# -- depth range and viewports -------------------------------------------------------------
@pytest.mark.parametrize("near,far", [(1e-3, 1.0), (0.1, 1e3), (1e-3, 1e3), (0.01, 1e4)])
def test_near_far_ratios_keep_linear_depth(render, near, far):
    cam = dict(position=(0.0, 0.5, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov_y=60.0,
               near=near, far=far)
    scene = rawk.Scene(camera=rawk.Camera(**cam))
    scene.add_mesh(primitive("plane", size=[4 * far, 4 * far]), material=rawk.Material())
    frame = finite(render(scene, 32, 32))
    rays = pixel_rays(cam["position"], cam["target"], cam["up"], cam["fov_y"], 32, 32)
    _, t = plane_hits(cam["position"], rays)
    inside = (t > near * 1.01) & (t < far * 0.99)
    assert inside.sum() > 50
    # Near the horizon the rasteriser interpolates 1/w from a vertex clipped at the near plane
    # (1/w = 1/near): fp32's 6e-8 of that is up to ~1e-3 of the depth 43 m away at near = 1e-3
    # (docs/NUMERICS.md); the R32F depth itself holds 6e-8.
    np.testing.assert_allclose(frame.depth[inside], t[inside], rtol=2e-3)
    assert np.isinf(frame.depth[~np.isfinite(t)]).all()


def test_a_far_wall_just_inside_a_lights_reach_with_a_tiny_near_plane(render):
    # near 0.01, a wall 100 m away: one 24-bit depth step is ~6 cm there. The light's far
    # side lies 5 cm behind the wall, so a box placed at the far side without margin could
    # fail the depth test against the wall and drop light it reaches (Att ~ 1e-2 at its centre).
    camera = dict(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov_y=0.5,
                  near=0.01, far=1000.0)
    scene = rawk.Scene(camera=rawk.Camera(**camera))
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material(albedo=(1, 1, 1)),
                   transform=transform_matrix((0.0, 0.0, -100.0), rotation=(90, 0, 0)))
    scene.add_light(rawk.PointLight(position=(0.0, 0.0, -99.05), radius=1.0, intensity=50.0))
    gs = finite(render(scene, 32, 32, light_bounds="gs", **EXACT))
    full = finite(render(scene, 32, 32, light_bounds="fullscreen", **EXACT))
    tiled = finite(render(scene, 32, 32, light_bounds="tiled", **EXACT))
    assert full.hdr.max() > 0.2 and (full.hdr.max(axis=-1) > 0).sum() > 200
    np.testing.assert_allclose(gs.hdr, full.hdr, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(tiled.hdr, full.hdr, rtol=1e-4, atol=1e-7)


def test_one_pixel_viewport(render):
    scene = plane()
    scene.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=3.0))
    frame = finite(render(scene, 1, 1, **EXACT))
    ref = render_reference(scene, 1, 1).hdr
    np.testing.assert_allclose(frame.hdr, ref, rtol=1e-3)


def test_viewport_beyond_the_gpu_limit_is_a_clear_error(gl_ctx):
    limit = gl_ctx.info["GL_MAX_TEXTURE_SIZE"]
    with rawk.Renderer(limit + 1, 1, ctx=gl_ctx) as r:
        with pytest.raises(rawk.ContextError, match=rf"exceeds this GPU's limit of {limit}x"):
            r.render(plane())
    assert gl_ctx.error == "GL_NO_ERROR"


@pytest.mark.parametrize("size", [(0, 8), (8, -1), (8.0, 8), (True, 8), ("8", 8)])
def test_a_size_that_is_not_a_positive_integer_is_a_settings_error(gl_ctx, size):
    """Refused before any GL work, at construction and at resize alike."""
    with pytest.raises(rawk.SettingsError, match=r"(width|height): expected a positive integer"):
        rawk.Renderer(*size, ctx=gl_ctx)
    with rawk.Renderer(8, 8, ctx=gl_ctx) as r:
        with pytest.raises(rawk.SettingsError, match=r"expected a positive integer"):
            r.resize(*size)
        assert (r.width, r.height) == (8, 8)
    assert gl_ctx.error == "GL_NO_ERROR"


# -- broken meshes ----------------------------------------------------------------------------
def quad(y=0.0):
    pos = np.array([[-1, y, -1], [1, y, -1], [1, y, 1], [-1, y, 1]], np.float64)
    return pos, np.array([[0, 2, 1], [0, 3, 2]])


def test_nan_and_inf_vertices_render_as_the_cleaned_mesh(render):
    pos, idx = quad()
    bad = np.vstack([pos, [[np.nan, 0, 0], [np.inf, 1, 0], [0, -np.inf, 1]]])
    bad_idx = np.vstack([idx, [[4, 5, 6], [0, 4, 1], [2, 5, 3], [0, 0, 1]]])   # last: zero area
    normals = np.vstack([np.tile([0, 1, 0], (4, 1)), [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, 0]]])
    clean = Geometry.from_arrays(pos, idx, name="clean")
    dirty = Geometry.from_arrays(bad, bad_idx, normals=normals, name="dirty")
    frames = []
    for g in (clean, dirty):
        scene = rawk.Scene(camera=rawk.Camera(**TOP))
        scene.add_mesh(g, material=rawk.Material())
        scene.add_light(rawk.PointLight(position=(0.3, 1.0, 0.0), radius=3.0))
        frames.append(finite(render(scene, 24, 24)))
    np.testing.assert_array_equal(frames[0].hdr, frames[1].hdr)


def test_empty_and_out_of_range_meshes_are_clear_errors():
    with pytest.raises(rawk.SceneError, match="no valid triangles"):
        Geometry.from_arrays(np.zeros((3, 3)), np.array([[0, 1, 2]]), name="flat")
    with pytest.raises(rawk.SceneError, match="index"):
        Geometry.from_arrays(np.eye(3), np.array([[0, 1, 7]]), name="oob")


# -- only what the scene requires ------------------------------------------------------------
def test_stages_and_memory_follow_the_scene(gl_ctx):
    scene = plane()
    with rawk.Renderer(24, 24, ctx=gl_ctx) as r:
        none = r.render(scene).stats
        assert "lighting" not in none["stages"] and "shadows" not in none["stages"]
        assert not any(t.startswith("light") for t in none["targets"])
        light = scene.add_light(rawk.PointLight(position=(0, 1, 0), radius=2))
        lit = r.render(scene).stats
        assert "lighting" in lit["stages"] and "shadows" not in lit["stages"]
        light.shadows = True
        shadowed = r.render(scene).stats
        assert "shadows" in shadowed["stages"] and shadowed["shadow_maps_rendered"] == 1
        assert shadowed["gpu_bytes"] >= lit["gpu_bytes"] + shadowed["shadow_cache_bytes"]
        assert r.render(scene).stats["shadow_maps_rendered"] == 0       # unchanged: no work
        scene.remove(light)
        gone = r.render(scene).stats
        assert gone["stages"] == none["stages"] and gone["gpu_bytes"] == none["gpu_bytes"]
