"""Blended objects: forward-lit by the exact model, composited over the opaque image,
sorted or order-independent, shadowed, hidden behind walls, untouched by SSS."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import attenuation, pixel_rays, plane_hits

import rawk
from rawk.meshes import primitive
from rawk.reference import render_reference
from rawk.scene import transform_matrix

TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
EXACT = {"light_buffer": "rgba32f", "specular": "rgb", "aa": "none", "bloom.strength": 0.0}
LIGHT = dict(position=(0.2, 2.5, -0.1), radius=6.0, intensity=1.5)


def glass(albedo, opacity, specular=0.0):
    return rawk.Material(albedo=albedo, opacity=opacity, specular=specular, specular_power=24,
                         kind="transparent")


def floor_scene(ambient=(0.05, 0.05, 0.05)):
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=ambient)
    scene.add_mesh(primitive("plane", size=[12, 12]), material=rawk.Material(albedo=(0.7, 0.7, 0.7)))
    return scene


def lit_plane(height, albedo, w, h, light, ambient, specular=0.0, power=24.0):
    """Closed form of the model on the plane y = height (N = +y) seen from TOP."""
    cam = np.asarray(TOP["position"])
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    t = (height - cam[1]) / rays[..., 1]
    p = cam + t[..., None] * rays
    att, _ = attenuation(p, light.position, light.radii, light.rotation_matrix())
    l = np.asarray(light.position) - p
    l /= np.linalg.norm(l, axis=-1, keepdims=True)
    v = cam - p
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    hv = (l + v) / np.linalg.norm(l + v, axis=-1, keepdims=True)
    ndl = np.maximum(l[..., 1], 0)
    spec = np.maximum(hv[..., 1], 0) ** power
    c = light.intensity * np.asarray(light.color)
    a = np.asarray(albedo)
    return np.asarray(ambient) * a + (att * ndl)[..., None] * c * (a + spec[..., None] * specular), p


def pane_over_floor(render, light, size, albedo, opacity, specular, ambient=(0.05, 0.05, 0.05), w=48, h=48):
    """A glass pane of side ``size`` at y = 1 over the lit floor: the scene, its frame, the
    closed-form pane and floor radiance, and where each pixel's ray meets the pane's plane."""
    scene = floor_scene(ambient)
    scene.add_light(light)
    scene.add_mesh(primitive("plane", size=[size, size]), material=glass(albedo, opacity, specular=specular),
                   transform=transform_matrix((0, 1.0, 0)))
    frame = render(scene, w, h, **EXACT)
    pane, p = lit_plane(1.0, albedo, w, h, light, scene.ambient, specular=specular)
    floor, _ = lit_plane(0.0, (0.7, 0.7, 0.7), w, h, light, scene.ambient)
    return scene, frame, pane, floor, p


def test_half_transparent_pane_over_a_lit_plane(render):
    w = h = 48
    scene, frame, pane, floor, p = pane_over_floor(render, rawk.PointLight(**LIGHT), 2, (0.9, 0.3, 0.2), 0.5, 0.4)
    inside = (np.abs(p[..., 0]) < 0.95) & (np.abs(p[..., 2]) < 0.95)
    outside = (np.abs(p[..., 0]) > 1.05) | (np.abs(p[..., 2]) > 1.05)
    assert inside.sum() > 100 and outside.sum() > 100
    expected = 0.5 * pane + 0.5 * floor
    assert np.abs(frame.hdr[inside] - expected[inside]).max() < 2e-3
    assert np.abs(frame.hdr[outside] - floor[outside]).max() < 2e-3
    # The reference composites the same way.
    ref = render_reference(scene, w, h).hdr
    assert np.abs(ref[inside] - expected[inside]).max() < 1e-6
    assert frame.stats["transparent_lights"] == 1


def test_a_pane_under_a_rotated_ellipsoidal_light(render):
    # A long, thin, turned light: its footprint on the pane must be the rotated ellipse.
    light = rawk.EllipsoidLight(position=(0.1, 1.3, 0.0), radii=(1.6, 0.8, 0.4), rotation=(0, 35, 0), intensity=2.0)
    _, frame, pane, floor, p = pane_over_floor(render, light, 3, (0.8, 0.8, 0.8), 0.6, 0.3, ambient=(0, 0, 0))
    inside = (np.abs(p[..., 0]) < 1.45) & (np.abs(p[..., 2]) < 1.45)
    expected = 0.6 * pane + 0.4 * floor
    assert inside.sum() > 300 and pane[inside].max() > 0.3 and (pane[inside] == 0).any()
    np.testing.assert_allclose(frame.hdr[inside], expected[inside], atol=2e-3)


def two_panes(order):
    scene = floor_scene()
    scene.add_light(rawk.PointLight(**LIGHT))
    panes = [(glass((1.0, 0.1, 0.1), 0.6), (0.25, 1.0, 0.0)), (glass((0.1, 0.2, 1.0), 0.4), (-0.25, 1.6, 0.1))]
    for i in order:
        scene.add_mesh(primitive("plane", size=[1.6, 1.6]), material=panes[i][0],
                       transform=transform_matrix(panes[i][1]))
    return scene


def test_two_overlapping_panes_sorted_and_wboit(render):
    exact = render_reference(two_panes([0, 1]), 48, 48).hdr
    sorted_ = [render(two_panes(o), 48, 48, transparency="sorted", **EXACT).hdr for o in ([0, 1], [1, 0])]
    wboit = [render(two_panes(o), 48, 48, transparency="wboit", **EXACT).hdr for o in ([0, 1], [1, 0])]
    for img in sorted_:                         # whatever the draw order
        assert np.abs(img - exact).max() < 3e-3
    # WBOIT does not depend on the order at all, and approximates it: where the two panes
    # overlap their colours are weighted-averaged, not ordered (measured max error 0.22 on
    # llvmpipe, radiance ~0.5-1); where one pane covers the floor it is exact.
    assert np.abs(wboit[0] - wboit[1]).max() < 2e-3
    err = np.abs(wboit[0] - exact)
    assert err.max() < 0.25
    assert np.median(err) < 2e-3


def test_a_transparent_object_is_shadowed(render):
    scene = floor_scene(ambient=(0, 0, 0))
    light = scene.add_light(rawk.PointLight(**{**LIGHT, "position": (0.0, 2.5, 0.0)}, shadows=True))
    scene.add_mesh(primitive("sphere", radius=0.2), material=rawk.Material(),
                   transform=transform_matrix((0.6, 2.0, 0.0)))          # over the pane's right part
    scene.add_mesh(primitive("plane", size=[2.5, 2.5]), material=glass((1, 1, 1), 1.0),
                   transform=transform_matrix((0, 1.0, 0)))
    shadowed = render(scene, 64, 64, **EXACT).hdr
    light.shadows = False
    plain = render(scene, 64, 64, **EXACT).hdr
    light.shadows = True
    ref = render_reference(scene, 64, 64).hdr
    # Exact shadow of the sphere on the pane (opacity 1: what we see is the pane).
    dark_ref = ref[..., 0] < 0.5 * plain[..., 0]
    dark_gpu = shadowed[..., 0] < 0.5 * plain[..., 0]
    assert dark_ref.sum() > 15
    assert (dark_ref != dark_gpu).mean() < 0.01


def test_a_transparent_object_behind_a_wall_is_hidden(render):
    scene = floor_scene()
    scene.add_light(rawk.PointLight(**LIGHT))
    scene.add_mesh(primitive("box", extents=[3, 0.2, 3]), material=rawk.Material(albedo=(0.3, 0.6, 0.3)),
                   transform=transform_matrix((0, 2.0, 0)))               # an opaque slab above
    without = render(scene, 32, 32, **EXACT).hdr
    scene.add_mesh(primitive("plane", size=[1, 1]), material=glass((1, 0, 0), 0.8),
                   transform=transform_matrix((0, 1.0, 0)))               # below the slab
    with_pane = render(scene, 32, 32, **EXACT)
    assert "transparent" in with_pane.stats["stages"]
    np.testing.assert_array_equal(with_pane.hdr, without)


def test_sss_never_touches_transparent_pixels(render):
    scene = floor_scene()
    scene.add_light(rawk.PointLight(**LIGHT))
    skin = scene.add_mesh(primitive("sphere", radius=0.6), transform=transform_matrix((0, 0.6, 0)),
                          material=rawk.Material(albedo=(0.8, 0.5, 0.4), kind="skin"))
    pane = glass((0.2, 0.4, 1.0), 0.5)
    scene.add_mesh(primitive("plane", size=[1.4, 1.4]), material=pane, transform=transform_matrix((0.4, 1.5, 0)))
    got = {m: render(scene, 48, 48, **{**EXACT, "sss.mode": m}).hdr for m in ("off", "jittered")}
    scene.remove(scene.meshes[-1])
    bare = {m: render(scene, 48, 48, **{**EXACT, "sss.mode": m}).hdr for m in ("off", "jittered")}
    # The pane's own contribution is the same with and without SSS: only what is behind it
    # (the blurred skin) changes, by (1 - opacity) of its change.
    np.testing.assert_allclose(got["jittered"] - got["off"], 0.5 * (bare["jittered"] - bare["off"]),
                               atol=2e-3)
    del skin


def test_no_transparent_object_runs_no_pass(render):
    scene = floor_scene()
    scene.add_light(rawk.PointLight(**LIGHT))
    stats = render(scene, 16, 16, transparency="wboit").stats
    assert "transparent" not in stats["stages"]
    assert not any(t.startswith("wboit") for t in stats["targets"])
