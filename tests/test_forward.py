"""pipeline=forward, the baseline the light pre-pass is measured against: the exact model
per fragment, so it must equal the closed form where the pre-pass equals it, and agree with
the pre-pass (rgb specular, fp32 buffers) everywhere else, shadows included."""
from __future__ import annotations

import numpy as np
from test_render import ANGLED, TOP, exact_plane, plane_scene, random_lights
from test_transparency import EXACT

import rawk
from rawk.meshes import primitive
from rawk.scene import transform_matrix



def test_forward_is_the_exact_model_on_a_glossy_plane(render):
    lights = [rawk.PointLight(position=(-0.6, 0.8, 0.0), color=(1.0, 0.1, 0.05), intensity=1.5, radius=3.0),
              rawk.EllipsoidLight(position=(0.7, 0.4, 0.3), radii=(1.5, 0.8, 0.6), rotation=(0, 40, 0),
                                  color=(0.1, 0.2, 1.0), intensity=1.5)]
    albedo, s, power = (0.3, 0.3, 0.3), 0.8, 24.0
    scene = plane_scene(ANGLED, albedo, specular=s, power=power, ambient=(0.05, 0.05, 0.05))
    for light in lights:
        scene.add_light(light)
    exact = exact_plane(ANGLED, 48, 48, lights, albedo, s, power, ambient=(0.05, 0.05, 0.05))[0]
    frame = render(scene, 48, 48, pipeline="forward", **EXACT)
    assert frame.stats["stages"] == ["forward", "display"]
    on_plane = np.isfinite(frame.depth)          # the 40 m plane ends short of the horizon
    assert on_plane.sum() > 1500 and (~on_plane).sum() > 30
    assert np.isfinite(exact[on_plane]).all() and exact[on_plane].max() > 0.3
    assert np.abs(frame.hdr[on_plane] - exact[on_plane]).max() < 1e-3
    assert (frame.hdr[~on_plane] == 0).all()


def test_forward_agrees_with_the_prepass_on_many_lights_and_curved_meshes(render):
    scene = plane_scene(ANGLED, specular=0.5, power=32, ambient=(0.02, 0.03, 0.04))
    scene.background = (0.2, 0.1, 0.3)
    scene.add_mesh(primitive("sphere", radius=0.6), material=rawk.Material(albedo=(0.7, 0.6, 0.5), specular=0.4),
                   transform=transform_matrix((0.0, 0.6, 0.0)))
    # A mirrored box: its normals must still face outwards.
    scene.add_mesh(primitive("box"), material=rawk.Material(albedo=(0.4, 0.7, 0.4)),
                   transform=transform_matrix((1.4, 0.5, 0.3), scale=(-1.0, 1.0, 1.0)))
    for light in random_lights(80, seed=3):
        scene.add_light(light)
    pre = render(scene, 64, 48, pipeline="prepass", **EXACT)
    fwd = render(scene, 64, 48, pipeline="forward", **EXACT)
    hit = np.isfinite(pre.depth)
    assert hit.sum() > 1500 and (~hit).sum() > 50 and pre.hdr.max() > 0.2
    np.testing.assert_allclose(fwd.depth[hit], pre.depth[hit], rtol=1e-5)
    assert np.isinf(fwd.depth[~hit]).all()
    np.testing.assert_allclose(fwd.hdr[~hit], np.broadcast_to([0.2, 0.1, 0.3], ((~hit).sum(), 3)), rtol=1e-6)
    diff = np.abs(fwd.hdr - pre.hdr).max(axis=-1)
    # The pre-pass keeps normals in fp16 (|error| ~ 5e-4, times (N.H)^32's slope): a few
    # pixels on the sphere's highlight differ by more than the rest.
    assert np.median(diff[hit]) < 1e-4
    assert np.percentile(diff[hit], 99) < 5e-3


def test_forward_shadows_match_the_prepass(render):
    scene = plane_scene(TOP, albedo=(0.8, 0.8, 0.8))
    scene.add_mesh(primitive("sphere", radius=0.4), material=rawk.Material(albedo=(0.5, 0.5, 0.5)),
                   transform=transform_matrix((0.0, 0.8, 0.0)))
    scene.add_light(rawk.PointLight(position=(0.0, 2.0, 0.0), radius=5.0, intensity=2.0, shadows=True))
    pre = render(scene, 48, 48, pipeline="prepass", **EXACT)
    fwd = render(scene, 48, 48, pipeline="forward", **EXACT)
    assert "shadows" in fwd.stats["stages"] and fwd.stats["shadow_maps_rendered"] == 1
    # The sphere's shadow on the plane is dark in both; everything else agrees.
    plane = np.isfinite(pre.depth) & (pre.depth > 3.9)
    shadowed = plane & (pre.hdr[..., 0] < 0.05)
    assert shadowed.sum() > 30 and (plane & ~shadowed).sum() > 500
    assert (fwd.hdr[shadowed] < 0.06).all()
    assert np.percentile(np.abs(fwd.hdr - pre.hdr), 99) < 1e-2


def test_skin_under_forward_is_shaded_as_opaque(render):
    scene = plane_scene(TOP)
    scene.add_mesh(primitive("sphere", radius=0.5), material=rawk.Material(albedo=(0.8, 0.5, 0.4), kind="skin"),
                   transform=transform_matrix((0.0, 0.5, 0.0)))
    scene.add_light(rawk.PointLight(position=(0.3, 1.5, 0.2), radius=4.0))
    frame = render(scene, 32, 32, pipeline="forward", **EXACT)
    assert "skin" not in frame.stats["stages"] and "geometry" not in frame.stats["stages"]
    no_sss = render(scene, 32, 32, pipeline="prepass", sss__mode="off", **EXACT)
    assert np.abs(frame.hdr - no_sss.hdr).max() < 5e-3


def test_forward_with_more_object_light_pairs_than_a_texture_column(render):
    # 300 objects, 70 lights that each reach them all: 21,000 (object, light) pairs, more
    # than llvmpipe's 16,384-texel texture side, in rows of the light texture.
    scene = plane_scene(TOP, albedo=(0.5, 0.5, 0.5))
    box = primitive("box", extents=[0.1, 0.1, 0.1])
    for i in range(299):
        scene.add_mesh(box, material=rawk.Material(albedo=(0.7, 0.6, 0.5)),
                       transform=transform_matrix(((i % 23 - 11) * 0.15, 0.05, (i // 23 - 6) * 0.15)))
    rng = np.random.default_rng(2)
    for _ in range(70):
        scene.add_light(rawk.PointLight(tuple(rng.uniform([-1, 1, -1], [1, 2, 1])), radius=8.0, intensity=0.02,
                                        color=tuple(rng.uniform(0.3, 1, 3))))
    fwd = render(scene, 48, 48, pipeline="forward", **EXACT)
    pre = render(scene, 48, 48, pipeline="prepass", **EXACT)
    assert fwd.stats["forward_lights"] == 300 * 70
    assert fwd.hdr.max() > 0.1
    assert np.percentile(np.abs(fwd.hdr - pre.hdr), 99) < 2e-3
