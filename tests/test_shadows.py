"""Cube shadow maps: the three paths agree, the shadow of a sphere is the exact one, the
cache renders only what changed and stays within its budget, ESM is finite at every k."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import pixel_rays, plane_hits

import rawk
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.stages.shadows import ShadowStage

TOP = dict(position=(0.0, 7.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)


@pytest.fixture(autouse=True)
def _cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))   # shadow.path=auto calibration


def shadow_stage(renderer) -> ShadowStage:
    return next(s for s in renderer.pipeline.stages if isinstance(s, ShadowStage))


def faces(renderer) -> np.ndarray:
    """The first cube map of the pool as (6, R, R) distances in [0, 1]."""
    pool = shadow_stage(renderer).pool
    dtype = np.uint16 if pool.bits == 16 else np.float32
    data = np.frombuffer(pool.texture.read(), dtype).reshape(-1, pool.resolution, pool.resolution)[:6]
    return data / 65535.0 if pool.bits == 16 else data.astype(np.float64)


def straddling_scene():
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 3, 6), target=(0, 0, 0)))
    # A box across the +X/+Y/+Z faces' edges and a sphere across -X/-Z, around a light at 0.
    scene.add_mesh(primitive("box", extents=[1.0, 1.2, 0.8]), material=rawk.Material(),
                   transform=transform_matrix((0.9, 0.8, 0.6), (10, 30, 0)))
    scene.add_mesh(primitive("sphere", radius=0.4), material=rawk.Material(),
                   transform=transform_matrix((-0.9, -0.2, -0.9)))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material(),
                   transform=transform_matrix((0, -1.0, 0)))
    scene.add_light(rawk.PointLight(position=(0, 0, 0), radius=3.0, shadows=True))
    return scene


@pytest.mark.parametrize("bits", [16, 32])
def test_three_paths_render_the_same_faces(gl_ctx, bits):
    scene = straddling_scene()
    result = {}
    for path in ("gs", "vs", "sixpass"):
        settings = rawk.Settings(**{"shadow.path": path, "shadow.bits": bits, "shadow.resolution": 64})
        with rawk.Renderer(32, 32, settings=settings, ctx=gl_ctx) as r:
            r.render(scene)
            result[path] = faces(r)
        assert gl_ctx.error == "GL_NO_ERROR"
    covered = result["gs"] < 1.0
    assert covered.reshape(6, -1).any(axis=1).all()          # every face sees an occluder
    assert covered.mean() > 0.3
    quantum = 1 / 65535 if bits == 16 else 1e-6
    for path in ("vs", "sixpass"):
        diff = np.abs(result[path] - result["gs"])
        # The same triangles rasterised the same way; a texel on an edge may go either way.
        assert (diff <= quantum).mean() > 0.999, path
    # The stored value is distance over extent: the plane one unit below on the -Y face's centre.
    r = result["gs"].shape[1]
    assert abs(result["gs"][3, r // 2, r // 2] - 1.0 / 3.0) < 2 / r


def sphere_shadow_scene(light):
    scene = rawk.Scene(camera=rawk.Camera(near=0.05, far=50.0, **TOP))
    scene.add_mesh(primitive("plane", size=[16, 16]), material=rawk.Material(albedo=(1, 1, 1)))
    scene.add_mesh(primitive("sphere", radius=0.5, segments=64), material=rawk.Material(albedo=(1, 1, 1)),
                   transform=transform_matrix((0.4, 1.2, -0.3)))
    scene.add_light(light)
    return scene


def exact_sphere_shadow(light_pos, centre, radius, w, h):
    """Distance from the sphere centre to the segment plane-point -> light, per pixel."""
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    q, _ = plane_hits(TOP["position"], rays)
    light_pos, centre = np.asarray(light_pos), np.asarray(centre)
    seg = light_pos - q
    t = np.clip(((centre - q) * seg).sum(-1) / (seg * seg).sum(-1), 0, 1)
    closest = q + t[..., None] * seg
    return np.linalg.norm(closest - centre, axis=-1)


@pytest.mark.parametrize("path,bits", [("gs", 16), ("gs", 32), ("vs", 16), ("vs", 32)])
@pytest.mark.parametrize("kind", ["point", "ellipsoid"])
def test_sphere_casts_the_exact_shadow(render, path, bits, kind):
    if kind == "point":
        light = rawk.PointLight(position=(0.0, 2.6, 0.0), radius=6.0, intensity=2.0, shadows=True)
    else:
        light = rawk.EllipsoidLight(position=(0.0, 2.6, 0.0), radii=(6.0, 4.0, 5.0), rotation=(0, 25, 10),
                                    intensity=2.0, shadows=True)
    w = h = 96
    settings = {"shadow.path": path, "shadow.bits": bits, "shadow.resolution": 256,
                "light_buffer": "rgba32f"}
    shadowed = render(sphere_shadow_scene(light), w, h, **settings)
    light.shadows = False
    lit = render(sphere_shadow_scene(light), w, h, **settings)
    d = exact_sphere_shadow(light.position, (0.4, 1.2, -0.3), 0.5, w, h)
    on_plane = np.isfinite(shadowed.depth) & (np.abs(shadowed.depth - 7.0) < 0.5)   # not the sphere
    band = 0.06          # a few texels at the sphere (256^2 faces, 2.3 m away) + tessellation
    umbra = on_plane & (d < 0.5 - band) & (lit.hdr[..., 0] > 0.05)
    outside = on_plane & (d > 0.5 + band) & (lit.hdr[..., 0] > 0.05)
    assert umbra.sum() > 100 and outside.sum() > 1000
    assert shadowed.hdr[umbra].max() < 1e-3
    np.testing.assert_allclose(shadowed.hdr[outside], lit.hdr[outside], rtol=0.02, atol=1e-4)
    assert np.isfinite(shadowed.hdr).all()


def test_static_scene_renders_maps_once_and_a_moved_object_exactly_its_lights(gl_ctx):
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 12, 12), target=(0, 0, 0), fov_y=60))
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material())
    lights = [scene.add_light(rawk.PointLight(position=(x, 1.5, 0.0), radius=2.5, shadows=True))
              for x in (-6.0, 0.0, 6.0)]
    ball = scene.add_mesh(primitive("sphere", radius=0.3), material=rawk.Material(), dynamic=True,
                          transform=transform_matrix((-6.0, 0.5, 0.0)))
    with rawk.Renderer(48, 48, ctx=gl_ctx) as r:
        assert r.render(scene).stats["shadow_maps_rendered"] == 3
        assert r.render(scene).stats["shadow_maps_rendered"] == 0
        # Into the middle light's volume, out of the left one's: exactly those two.
        ball.transform = transform_matrix((0.0, 0.5, 0.5))
        stage = shadow_stage(r)
        before = {sl.light_id: sl.signature for sl in stage.pool.slots}
        assert r.render(scene).stats["shadow_maps_rendered"] == 2
        after = {sl.light_id: sl.signature for sl in stage.pool.slots}
        changed = {lid for lid in after if after[lid] != before.get(lid)}
        assert changed == {id(lights[0]), id(lights[1])}
        lights[2].intensity = 2.0                        # a changed light re-renders its own map
        assert r.render(scene).stats["shadow_maps_rendered"] == 1
        assert r.render(scene).stats["shadow_maps_rendered"] == 0


def test_updates_per_frame_defers_only_existing_maps(gl_ctx):
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 12, 12), target=(0, 0, 0), fov_y=60))
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material())
    lights = [scene.add_light(rawk.PointLight(position=(x, 1.5, 0.0), radius=2.5, shadows=True))
              for x in (-6.0, -2.0, 2.0, 6.0)]
    settings = rawk.Settings(**{"shadow.updates_per_frame": 1})
    with rawk.Renderer(32, 32, settings=settings, ctx=gl_ctx) as r:
        assert r.render(scene).stats["shadow_maps_rendered"] == 4    # first frame: all of them
        for light in lights:
            light.intensity = 1.5
        counts = [r.render(scene).stats["shadow_maps_rendered"] for _ in range(5)]
    assert counts == [1, 1, 1, 1, 0]


def many_shadowed_lights(n=200, seed=3):
    rng = np.random.default_rng(seed)
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 14, 10), target=(0, 0, 0), fov_y=70))
    scene.add_mesh(primitive("plane", size=[24, 24]), material=rawk.Material(albedo=(0.8, 0.8, 0.8)))
    for _ in range(12):
        scene.add_mesh(primitive("box", extents=[0.6, 1.0, 0.6]), material=rawk.Material(),
                       transform=transform_matrix((*rng.uniform(-8, 8, 1), 0.5, *rng.uniform(-8, 8, 1))))
    for _ in range(n):
        x, z = rng.uniform(-9, 9, 2)
        scene.add_light(rawk.PointLight(position=(x, rng.uniform(0.8, 2.0), z), radius=float(rng.uniform(1.5, 3)),
                                        color=tuple(rng.uniform(0.2, 1, 3)), intensity=0.4, shadows=True))
    return scene


def test_shadow_budget_is_never_exceeded_and_changes_nothing(gl_ctx):
    scene = many_shadowed_lights()
    base = {"shadow.resolution": 128, "light_buffer": "rgba32f"}
    with rawk.Renderer(64, 48, settings=rawk.Settings(**base, **{"shadow.cache_mb": 200}), ctx=gl_ctx) as r:
        big = r.render(scene)
    with rawk.Renderer(64, 48, settings=rawk.Settings(**base, **{"shadow.cache_mb": 20}), ctx=gl_ctx) as r:
        small = [r.render(scene) for _ in range(2)]
    assert big.stats["shadow_batches"] == 1
    for frame in small:
        assert frame.stats["shadow_cache_bytes"] <= 20 * 2**20
        assert frame.stats["shadow_batches"] > 1
        assert frame.stats["shadow_maps_rendered"] >= 200 - frame.stats["shadow_cache_resident"]
        np.testing.assert_allclose(frame.hdr, big.hdr, atol=1e-5)


@pytest.mark.parametrize("bits", [16, 32])
@pytest.mark.parametrize("k", [1.0, 500.0])
def test_esm_extremes_are_finite_and_a_receiver_on_its_occluder_is_lit(render, bits, k):
    light = rawk.PointLight(position=(0.0, 2.6, 0.0), radius=6.0, intensity=2.0, shadows=True)
    frame = render(sphere_shadow_scene(light), 48, 48, **{"shadow.esm_k": k, "shadow.bits": bits,
                                                          "light_buffer": "rgba32f"})
    assert np.isfinite(frame.hdr).all() and np.isfinite(frame.color).all()
    # The sphere's lit cap and the plane far from the sphere lie on their own occluders.
    light.shadows = False
    lit = render(sphere_shadow_scene(light), 48, 48, light_buffer="rgba32f")
    cap = frame.depth < 7.0 - 1.2 - 0.45       # the top of the sphere, facing the light
    assert cap.sum() >= 4
    np.testing.assert_allclose(frame.hdr[cap], lit.hdr[cap], rtol=0.05)
    np.testing.assert_allclose(frame.hdr[2:8, 2:8], lit.hdr[2:8, 2:8], rtol=0.02)


def test_no_shadowed_light_allocates_no_shadow_maps(render):
    scene = sphere_shadow_scene(rawk.PointLight(position=(0, 2.6, 0), radius=6))
    stats = render(scene, 16, 16).stats
    assert "shadows" not in stats["stages"] and "shadow_cache_bytes" not in stats


def test_a_budget_below_one_map_still_holds_one(render):
    """shadow.resolution's whole range works with the default budget: the pool holds one
    cube even where shadow.cache_mb is smaller (here 1 MiB for a 6 MiB cube)."""
    scene = sphere_shadow_scene(rawk.PointLight(position=(0, 2.6, 0), radius=6, shadows=True))
    small = render(scene, 16, 16, **{"shadow.cache_mb": 1, "shadow.resolution": 512, "shadow.bits": 32})
    assert small.stats["shadow_cache_bytes"] == 6 * 512 * 512 * 4
    roomy = render(scene, 16, 16, **{"shadow.resolution": 512, "shadow.bits": 32})
    np.testing.assert_array_equal(small.hdr, roomy.hdr)