"""Spot and directional (sun) lights: the spot's cone against its closed form on every light
path, its screen box against its sphere's, its cube shadow map (only the faces the cone
reaches) against the reference; the sun's N·L, its cascaded shadow maps' umbra against the
occluder's orthographic projection in every cascade, their texel snapping and cache; scene
files and their errors."""
from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from conftest import pixel_rays, plane_hits

import rawk
from rawk import scene_format
from rawk.errors import SceneError
from rawk.meshes import primitive
from rawk.reference import render_reference
from rawk.scene import transform_matrix
from rawk.stages import shadows as shadow_stage
from rawk.stages.lighting import light_fragments
from rawk.cones import ALL_FACES

TOP = dict(position=(0.0, 7.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
WHITE = dict(albedo=(1.0, 1.0, 1.0), specular=0.0)
EXACT = {"light_buffer": "rgba32f", "specular": "rgb", "aa": "none", "bloom.strength": 0.0}
PATHS = [{"light_bounds": "gs"}, {"light_bounds": "fullscreen"}, {"light_bounds": "tiled"},
         {"light_bounds": "compute"}, {"pipeline": "forward"}]


@pytest.fixture(autouse=True)
def _cache_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))   # shadow.path=auto calibration


def settings(**keys):
    return rawk.Settings(**{**EXACT, **keys})


def plane_scene(camera=TOP, size=16.0, near=0.05, far=50.0):
    scene = rawk.Scene(camera=rawk.Camera(near=near, far=far, **camera))
    scene.add_mesh(primitive("plane", size=[size, size]), material=rawk.Material(**WHITE))
    return scene


def smoothstep(a, b, x):
    with np.errstate(divide="ignore", invalid="ignore"):   # a == b: a step
        s = np.clip((x - a) / (b - a), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def spot_closed_form(spot, w, h, camera=TOP):
    """Per pixel of the plane y = 0 (N = +y, albedo 1, no specular): the radiance of the
    spot's model, cos θ from its axis, and the radiance without the cone factor."""
    rays = pixel_rays(camera["position"], camera["target"], camera["up"], camera["fov_y"], w, h)
    q, _ = plane_hits(camera["position"], rays)
    offset = q - np.asarray(spot.position)
    dist = np.linalg.norm(offset, axis=-1)
    cos = offset @ np.asarray(spot.direction) / dist
    d = dist / spot.radius
    att = np.clip(1.0 - d * d, 0.0, 1.0) ** 2
    inner, outer = np.cos(np.radians([spot.inner_angle, spot.outer_angle]))
    n_dot_l = np.maximum(-offset[..., 1] / dist, 0.0)
    base = (att * n_dot_l * spot.intensity)[..., None] * np.asarray(spot.color)
    return base * smoothstep(outer, inner, cos)[..., None], cos, base


# -- spot lights -------------------------------------------------------------------------
SPOT = dict(position=(0.4, 3.0, -0.3), direction=(0.3, -1.0, 0.2), inner_angle=20.0,
            outer_angle=35.0, radius=6.0, color=(1.0, 0.8, 0.6), intensity=2.0)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: next(iter(p.values())))
def test_spot_over_a_plane_is_its_closed_form(render, path):
    spot = rawk.SpotLight(**SPOT)
    scene = plane_scene()
    scene.add_light(spot)
    w = h = 64
    frame = render(scene, w, h, **{**EXACT, **path})
    exact, cos, base = spot_closed_form(spot, w, h)
    inner, outer = np.cos(np.radians([spot.inner_angle, spot.outer_angle]))
    outside = cos < outer - 1e-4                     # past the outer cone: no light at all
    edge = (cos > outer + 1e-3) & (cos < inner - 1e-3)
    core = cos > inner + 1e-4
    assert outside.sum() > 500 and edge.sum() > 300 and core.sum() > 200
    assert frame.hdr[outside].max() == 0.0
    # The falloff inside and the smoothstep across the edge, to fp32 (light buffer rgba32f).
    np.testing.assert_allclose(frame.hdr[core], exact[core], rtol=1e-3, atol=1e-5)
    np.testing.assert_allclose(frame.hdr[edge], exact[edge], rtol=2e-3, atol=2e-5)
    # Over the point light's falloff, the edge is the smoothstep of cos θ itself.
    profile = frame.hdr[edge][:, 0] / base[edge][:, 0]
    np.testing.assert_allclose(profile, smoothstep(outer, inner, cos[edge]), atol=2e-3)


def test_a_spot_with_equal_angles_has_a_hard_edge(render):
    spot = rawk.SpotLight(**{**SPOT, "inner_angle": 30.0, "outer_angle": 30.0})
    scene = plane_scene()
    scene.add_light(spot)
    frame = render(scene, 48, 48, **EXACT)
    _, cos, _ = spot_closed_form(spot, 48, 48)
    edge = np.cos(np.radians(30.0))
    assert frame.hdr[cos < edge - 1e-4].max() == 0.0
    assert (frame.hdr[cos > edge + 1e-4][:, 0] > 0.0).all()


def spot_configurations():
    """(name, camera, near, spot): seen from outside its sphere; the eye inside the sphere
    but outside the cone; the cone crossing the near plane; an orthographic camera."""
    angled = dict(position=(0.0, 3.0, 6.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=60.0)
    return [
        ("outside", TOP, 0.05, rawk.SpotLight(**{**SPOT, "radius": 4.0})),
        ("eye in sphere", angled, 0.05, rawk.SpotLight((0.0, 2.0, 4.0), (0.2, -1.0, -0.6), 15.0, 25.0, 6.0)),
        ("across near", angled, 0.5, rawk.SpotLight((1.0, 3.0, 6.2), (0.5, -0.5, -1.0), 15.0, 25.0, 8.0)),
        ("orthographic", None, 0.05, rawk.SpotLight((1.0, 2.5, 0.5), (0.0, -1.0, 0.3), 10.0, 20.0, 5.0)),
    ]


@pytest.mark.parametrize("name,camera,near,spot", spot_configurations(), ids=lambda v: v if isinstance(v, str) else "")
def test_a_spots_box_is_within_its_spheres_and_drops_nothing_it_lights(gl_ctx, render, name, camera, near, spot):
    scene = plane_scene(TOP if camera is None else camera, size=30.0, near=near)
    if camera is None:
        scene.camera = rawk.Camera.orthographic(10.0, (0.0, 6.0, 0.0), (0.0, 0.0, 0.0),
                                                up=(0.0, 0.0, -1.0), near=near, far=50.0)
    scene.add_light(spot)
    sphere = plane_scene(TOP if camera is None else camera, size=30.0, near=near)
    sphere.camera = scene.camera
    sphere.add_light(rawk.PointLight(spot.position, radius=spot.radius))
    with rawk.Renderer(64, 48, settings=settings(), ctx=gl_ctx) as r:
        cone_count, sphere_count = light_fragments(r, scene), light_fragments(r, sphere)
    assert (cone_count <= sphere_count).all() and cone_count.sum() < sphere_count.sum(), name
    # The box drops no pixel the cone lights: the frame is the unbounded pass's.
    bounded = render(scene, 64, 48, **EXACT)
    full = render(scene, 64, 48, light_bounds="fullscreen", **EXACT)
    assert bounded.hdr.max() > 0.05
    np.testing.assert_allclose(bounded.hdr, full.hdr, rtol=0, atol=1e-6)
    # The tiled pass bins the spot by the same cone box: fewer tiles than its sphere's, and
    # still every pixel it lights.
    tiled = render(scene, 64, 48, light_bounds="tiled", light_tile=4, **EXACT)
    sphere_tiled = render(sphere, 64, 48, light_bounds="tiled", light_tile=4, **EXACT)
    assert 0 < tiled.stats["light_tile_pairs"] < sphere_tiled.stats["light_tile_pairs"], name
    np.testing.assert_allclose(tiled.hdr, full.hdr, rtol=1e-4, atol=1e-6)
    # The compute pass culls the spot by the sphere round its cone's sector, dropping nothing.
    compute = render(scene, 64, 48, light_bounds="compute", **EXACT)
    np.testing.assert_allclose(compute.hdr, full.hdr, rtol=1e-4, atol=1e-6)


def spot_shadow_scene(spot):
    scene = plane_scene()
    scene.add_mesh(primitive("sphere", radius=0.5, segments=64), material=rawk.Material(**WHITE),
                   transform=transform_matrix((0.4, 1.2, -0.3)))
    scene.add_light(spot)
    return scene


def exact_sphere_shadow(light_pos, centre, w, h):
    """Per pixel of the plane: distance from the sphere's centre to the segment to the light."""
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    q, _ = plane_hits(TOP["position"], rays)
    seg = np.asarray(light_pos) - q
    t = np.clip(((np.asarray(centre) - q) * seg).sum(-1) / (seg * seg).sum(-1), 0, 1)
    return np.linalg.norm(q + t[..., None] * seg - np.asarray(centre), axis=-1)


@pytest.mark.parametrize("path", ["gs", "vs", "sixpass"])
def test_spot_shadows_are_the_references_from_the_faces_its_cone_reaches(render, monkeypatch, path):
    spot = rawk.SpotLight((0.0, 2.6, 0.0), (0.1, -1.0, 0.05), 25.0, 40.0, 6.0, intensity=2.0, shadows=True)
    w = h = 96
    keys = {**EXACT, "shadow.path": path, "shadow.resolution": 256}
    shadowed = render(spot_shadow_scene(spot), w, h, **keys)
    assert shadowed.stats["shadow_faces_rendered"] == 2        # -Y and +X of six
    # Drawing all six faces changes nothing: the others are never looked up.
    monkeypatch.setattr(shadow_stage, "lit_faces", lambda light, s: ALL_FACES)
    six = render(spot_shadow_scene(spot), w, h, **keys)
    assert six.stats["shadow_faces_rendered"] == 6 and np.array_equal(six.hdr, shadowed.hdr)
    # The umbra is the exact one (ray casts to the apex), as for a point light's cube map.
    spot.shadows = False
    lit = render(spot_shadow_scene(spot), w, h, **keys)
    d = exact_sphere_shadow(spot.position, (0.4, 1.2, -0.3), w, h)
    on_plane = np.abs(shadowed.depth - 7.0) < 0.5
    band = 0.06
    umbra = on_plane & (d < 0.5 - band) & (lit.hdr[..., 0] > 0.05)
    outside = on_plane & (d > 0.5 + band) & (lit.hdr[..., 0] > 0.05)
    assert umbra.sum() > 100 and outside.sum() > 1000
    assert shadowed.hdr[umbra].max() < 1e-3
    np.testing.assert_allclose(shadowed.hdr[outside], lit.hdr[outside], rtol=0.02, atol=1e-4)
    # Against the reference, pixel for pixel: all but the penumbra's few.
    spot.shadows = True
    ref = render_reference(spot_shadow_scene(spot), w, h).hdr
    wrong = np.abs(shadowed.hdr - ref).max(axis=-1) > 0.02
    assert wrong.mean() < 0.005


def test_a_spots_map_is_drawn_once_and_only_with_the_occluders_in_its_cone(gl_ctx):
    spot = rawk.SpotLight((0.0, 2.6, 0.0), (0.0, -1.0, 0.0), 20.0, 30.0, 6.0, shadows=True)
    scene = spot_shadow_scene(spot)
    behind = scene.add_mesh(primitive("sphere", radius=0.3), material=rawk.Material(),
                            transform=transform_matrix((0.0, 3.5, 0.0)))   # in its sphere, behind the apex
    with rawk.Renderer(32, 32, settings=settings(), ctx=gl_ctx) as r:
        assert r.render(scene).stats["shadow_maps_rendered"] == 1
        assert r.render(scene).stats["shadow_maps_rendered"] == 0
        behind.transform = transform_matrix((0.2, 3.6, 0.0))           # outside the cone: no re-render
        assert r.render(scene).stats["shadow_maps_rendered"] == 0
        spot.outer_angle = 31.0
        assert r.render(scene).stats["shadow_maps_rendered"] == 1


# -- directional lights ------------------------------------------------------------------
SUN = np.array([0.5, -1.0, 0.35]) / np.linalg.norm([0.5, -1.0, 0.35])
LOW = dict(position=(0.0, 4.0, 4.0), target=(0.0, 0.0, -4.0), up=(0.0, 1.0, 0.0), fov_y=60.0)


def sun_scene(shadows, spheres=()):
    scene = rawk.Scene(camera=rawk.Camera(near=1.0, far=60.0, **LOW))
    scene.add_mesh(primitive("plane", size=[80, 80]), material=rawk.Material(**WHITE),
                   transform=transform_matrix((0.0, 0.0, -20.0)))
    for centre, radius in spheres:
        scene.add_mesh(primitive("sphere", radius=radius, segments=48), material=rawk.Material(**WHITE),
                       transform=transform_matrix(centre))
    scene.add_light(rawk.DirectionalLight(direction=SUN, intensity=1.0, shadows=shadows))
    return scene


def occluders_in_each_cascade(ends, near):
    """One sphere a cascade, its shadow's centre on the plane at a view depth inside the
    cascade's slice (where the plane is in view), its size growing with the depth."""
    fwd = np.asarray(LOW["target"]) - LOW["position"]
    fwd /= np.linalg.norm(fwd)
    pos = np.asarray(LOW["position"])
    spheres = []
    for a, b in zip((near,) + tuple(ends[:-1]), ends):
        depth = np.sqrt(max(a, 4.6) * b)             # the plane is in view from depth ~4.2 on
        x = 0.2 * depth
        ground = np.array([x, 0.0, pos[2] + (depth - fwd[0] * (x - pos[0]) + fwd[1] * pos[1]) / fwd[2]])
        radius = 0.1 * depth
        spheres.append((tuple(ground - SUN * (2.5 * radius + 0.2)), radius))
    return spheres


def sun_umbra_distance(spheres, w, h):
    """Per pixel of the plane: how far inside (< 0) or outside the nearest sphere's
    orthographic projection along the light it lies."""
    rays = pixel_rays(LOW["position"], LOW["target"], LOW["up"], LOW["fov_y"], w, h)
    q, _ = plane_hits(LOW["position"], rays)
    out = np.full(q.shape[:-1], np.inf)
    for centre, radius in spheres:
        v = np.asarray(centre) - q
        along = v @ -SUN
        perp = np.linalg.norm(v + along[..., None] * SUN, axis=-1)
        out = np.minimum(out, np.where(along > 0, perp - radius, np.inf))
    return out


@pytest.mark.parametrize("keys", [{}, {"light_bounds": "tiled"}, {"pipeline": "forward"}, {"shadow.bits": 32}],
                         ids=["gs", "tiled", "forward", "32 bits"])
def test_sun_umbra_is_the_orthographic_projection_in_every_cascade(gl_ctx, keys):
    w, h = 192, 128
    s = settings(**{"sun.cascades": 4, "sun.resolution": 1024, **keys})
    with rawk.Renderer(w, h, settings=s, ctx=gl_ctx) as r:
        r.draw(sun_scene(True), keep=("sun_shadows",))
        ends = r.value("sun_shadows").ends
        spheres = occluders_in_each_cascade(ends, 1.0)
        shadowed = r.render(sun_scene(True, spheres))
        maps = r.value("sun_shadows")
        lit = r.render(sun_scene(False, spheres))
    assert maps.ends == ends and len(maps.texels) == 4
    # Unshadowed, the plane is N·L of the sun exactly.
    n_dot_l = -SUN[1]
    on_plane = np.isfinite(lit.depth) & (np.abs(lit.hdr[..., 0] - n_dot_l) < 1e-4)
    assert on_plane.mean() > 0.6
    d = sun_umbra_distance(spheres, w, h)
    cascade = np.searchsorted(np.asarray(ends), lit.depth)
    for c, texel in enumerate(maps.texels):
        band = 2.0 * texel                            # the filter's reach and a texel of edge
        umbra = on_plane & (cascade == c) & (d < -band)
        outside = on_plane & (cascade == c) & (d > band)
        assert umbra.sum() >= 15 and outside.sum() > 1000, c
        assert shadowed.hdr[umbra].max() < 1e-3, c
        np.testing.assert_allclose(shadowed.hdr[outside], lit.hdr[outside], rtol=0.02, err_msg=str(c))


def test_cascades_move_by_whole_texels_with_the_camera(gl_ctx):
    # A far plane nearer than the scene's far side: the splits (and so the cascades' sizes)
    # stay where they are however the camera moves.
    scene = sun_scene(True, [((0.0, 1.0, -3.0), 0.5)])
    scene.camera.far = 30.0
    with rawk.Renderer(48, 32, settings=settings(**{"sun.resolution": 256}), ctx=gl_ctx) as r:
        r.draw(scene, keep=("sun_shadows",))
        first = r.value("sun_shadows")
        light = id(scene.lights[0])
        moves = [((0.013, 0.0, -0.021), 0.0), ((0.31, 0.07, 0.4), 0.0), ((0.0, 0.0, 0.0), 3.0),
                 ((-0.2, 0.05, 0.11), -7.5)]
        for shift, yaw in moves:
            cam = scene.camera
            position = np.asarray(LOW["position"]) + shift
            turn = np.radians(yaw)
            look = np.asarray(LOW["target"]) - LOW["position"]
            look = np.array([look[0] * np.cos(turn) + look[2] * np.sin(turn), look[1],
                             -look[0] * np.sin(turn) + look[2] * np.cos(turn)])
            cam.update(position=position, target=position + look)
            r.draw(scene, keep=("sun_shadows",))
            moved = r.value("sun_shadows")
            assert moved.ends == first.ends and moved.texels == first.texels
            for c, texel in enumerate(first.texels):
                # World -> texel coordinates differ by whole texels: the texel grid is fixed.
                a, b = first.matrices[light][c], moved.matrices[light][c]
                np.testing.assert_allclose(a[:2, :3], b[:2, :3], atol=1e-12)
                steps = (a[:2, 3] - b[:2, 3]) / 2.0 * 256
                np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)


def test_sun_cascades_are_drawn_again_only_when_their_box_or_occluders_change(gl_ctx):
    scene = sun_scene(True, [((0.0, 1.0, -3.0), 0.5)])
    ball = scene.meshes[1]
    with rawk.Renderer(48, 32, settings=settings(**{"sun.cascades": 3, "sun.resolution": 128}), ctx=gl_ctx) as r:
        first = r.render(scene)
        assert first.stats["sun_cascades_rendered"] == 3 and "sun_shadows" in first.stats["gpu_ms"]
        assert r.render(scene).stats["sun_cascades_rendered"] == 0
        ball.transform = transform_matrix((0.0, 1.0, -3.1))
        assert 1 <= r.render(scene).stats["sun_cascades_rendered"] <= 3


def test_spots_and_suns_match_the_reference_with_specular(render):
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 3.0, 5.0), target=(0.0, 0.0, 0.0), fov_y=50.0,
                                          near=0.1, far=40.0), ambient=(0.02, 0.02, 0.02))
    scene.add_mesh(primitive("plane", size=[12, 12]),
                   material=rawk.Material(albedo=(0.6, 0.5, 0.4), specular=0.5, specular_power=24.0))
    scene.add_mesh(primitive("sphere", radius=0.6), material=rawk.Material(albedo=(0.3, 0.6, 0.3), specular=0.3),
                   transform=transform_matrix((0.0, 0.6, 0.0)))
    scene.add_light(rawk.SpotLight((1.5, 2.5, 1.0), (-0.5, -1.0, -0.4), 15.0, 30.0, 6.0, color=(1.0, 0.6, 0.3)))
    scene.add_light(rawk.DirectionalLight((-0.3, -1.0, -0.5), color=(0.3, 0.5, 1.0), intensity=0.7))
    ref = render_reference(scene, 48, 32).hdr
    for path in PATHS:
        frame = render(scene, 48, 32, **{**EXACT, **path})
        assert np.abs(frame.hdr - ref).max() < 2e-3, path


def test_shadowed_spots_and_suns_light_alike_on_every_path(render):
    spot = rawk.SpotLight((0.0, 2.6, 0.0), (0.1, -1.0, 0.05), 25.0, 40.0, 6.0, intensity=2.0, shadows=True)
    scene = spot_shadow_scene(spot)
    scene.add_light(rawk.DirectionalLight((0.3, -1.0, 0.2), intensity=0.5, shadows=True))
    keys = {**EXACT, "shadow.resolution": 256, "sun.resolution": 512}
    gs = render(scene, 64, 64, **keys)
    assert gs.stats["sun_cascades_rendered"] == 3 and gs.stats["sun_lights"] == 1
    for path in PATHS[1:4]:       # the same model and lookups, summed in another order
        np.testing.assert_allclose(render(scene, 64, 64, **{**keys, **path}).hdr, gs.hdr, atol=2e-5)
    # Forward shading interpolates positions and normals the G-buffer rounds: shadow edges move.
    forward = render(scene, 64, 64, **{**keys, "pipeline": "forward"})
    assert (np.abs(forward.hdr - gs.hdr).max(axis=-1) > 0.02).mean() < 0.01


# -- scene files ---------------------------------------------------------------------------
LIGHTS_DOC = {"rawk_scene": 1,
              "camera": {"position": [0, 7, 0], "target": [0, 0, 0], "up": [0, 0, -1]},
              "meshes": [{"primitive": "plane", "size": [16, 16]}],
              "lights": [{"type": "spot", "position": [0.4, 3, -0.3], "direction": [0.6, -2, 0.4],
                          "inner_angle": 20, "outer_angle": 35, "radius": 6, "intensity": 2,
                          "shadows": True},
                         {"type": "directional", "direction": [0, -3, -4], "color": [1, 0.9, 0.8]}]}


def test_scene_files_hold_spot_and_directional_lights(tmp_path, render):
    assert jsonschema.Draft202012Validator(json.loads(
        (scene_format.SCHEMA_DIR / "scene.schema.json").read_text())).is_valid(LIGHTS_DOC)
    path = tmp_path / "lights.json"
    path.write_text(json.dumps(LIGHTS_DOC))
    scene = rawk.Scene.load(path)
    spot, sun = scene.lights
    assert isinstance(spot, rawk.SpotLight) and isinstance(sun, rawk.DirectionalLight)
    np.testing.assert_allclose(spot.direction, np.array([0.6, -2, 0.4]) / np.linalg.norm([0.6, -2, 0.4]))
    assert sun.direction == (0.0, -0.6, -0.8) and not sun.shadows and spot.shadows
    assert (spot.inner_angle, spot.outer_angle, spot.radius) == (20.0, 35.0, 6.0)
    assert scene.directional_lights() == (sun,) and scene.shadow_casting_lights() == (spot,)
    # The same scene built in code renders the same frame.
    built = rawk.Scene(camera=rawk.Camera((0, 7, 0), (0, 0, 0), up=(0, 0, -1)))
    built.add_mesh(primitive("plane", size=[16, 16]))
    built.add_light(rawk.SpotLight((0.4, 3, -0.3), (0.6, -2, 0.4), 20, 35, 6, intensity=2, shadows=True))
    built.add_light(rawk.DirectionalLight((0, -3, -4), color=(1, 0.9, 0.8)))
    assert np.array_equal(render(scene, 32, 32).hdr, render(built, 32, 32).hdr)


def broken_light(**changes):
    doc = json.loads(json.dumps(LIGHTS_DOC))
    index = changes.pop("index", 0)
    for key, value in changes.items():
        if value is None:
            doc["lights"][index].pop(key)
        else:
            doc["lights"][index][key] = value
    return doc


# What relates two values (inner_angle <= outer_angle) only the loader checks, not the schema.
RELATIONS = {"$.lights[0].inner_angle: expected at most outer_angle (35), got 40"}


@pytest.mark.parametrize("doc,expected", [
    (broken_light(direction=[0, 0, 0]), "$.lights[0].direction: expected a non-zero direction, got [0, 0, 0]"),
    (broken_light(inner_angle=40), "$.lights[0].inner_angle: expected at most outer_angle (35), got 40"),
    (broken_light(outer_angle=90), "$.lights[0].outer_angle: expected a number in (0, 90), got 90"),
    (broken_light(inner_angle=0), "$.lights[0].inner_angle: expected a number in (0, 90), got 0"),
    (broken_light(direction=None), "$.lights[0]: missing required key 'direction'"),
    (broken_light(index=1, position=[0, 1, 0]), "$.lights[1].position: unknown key"),
    (broken_light(index=1, direction=[0, 0, 0.0]), "$.lights[1].direction: expected a non-zero direction"),
    (broken_light(index=1, direction=[1, 2]), "$.lights[1].direction: expected a list of 3 numbers"),
    (broken_light(index=1, radius=2), "$.lights[1].radius: unknown key"),
])
def test_light_errors_name_the_json_path(tmp_path, doc, expected):
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(SceneError) as info:
        rawk.Scene.load(path)
    assert str(info.value).startswith(f"{path}: {expected}"), str(info.value)
    assert expected in RELATIONS or not jsonschema.Draft202012Validator(json.loads(
        (scene_format.SCHEMA_DIR / "scene.schema.json").read_text())).is_valid(doc)


def test_light_objects_check_their_fields():
    spot = rawk.SpotLight((0, 1, 0), (0, -2, 0))
    assert spot.direction == (0.0, -1.0, 0.0) and spot.radii == (1.0, 1.0, 1.0)
    np.testing.assert_allclose(spot.rotation_matrix()[:, 2], spot.direction)
    np.testing.assert_allclose(spot.rotation_matrix().T @ spot.rotation_matrix(), np.eye(3), atol=1e-15)
    with pytest.raises(SceneError, match="SpotLight.inner_angle: expected at most outer_angle"):
        spot.inner_angle = 45.0
    with pytest.raises(SceneError, match="DirectionalLight.direction: expected a non-zero direction"):
        rawk.DirectionalLight((0, 0, 0))
    sun = rawk.DirectionalLight((3e38, 0, -3e38))       # no square overflows
    np.testing.assert_allclose(sun.direction, (2 ** -0.5, 0.0, -(2 ** -0.5)))
    scene = rawk.Scene()
    assert scene.add_light(sun) is sun and scene.directional_lights() == (sun,)
    sun.intensity = 0.0
    assert scene.directional_lights() == ()


def test_bench_sweeps_the_sun_settings_and_they_count_with_a_shadowed_sun(gl_ctx):
    from rawk import bench
    sun_keys = {"sun.cascades", "sun.split", "sun.resolution", "sun.bias"}
    swept = [c for c in bench.configurations() if sun_keys & set(c)]
    assert {k for c in swept for k in c} - {"preset"} == sun_keys and len(swept) >= 8
    for shadows in (True, False):
        scene = sun_scene(shadows, [((0.0, 1.0, -3.0), 0.5)])
        with rawk.Renderer(32, 24, settings=rawk.Settings(preset="balanced"), ctx=gl_ctx) as r:
            base = bench.dependence(r, scene)
            idle = {bench.label(c) for c in swept if bench.no_effect(r, scene, base, c)}
        if shadows:
            assert "sun_shadows" in base.stages and sun_keys <= base.reads and not idle
        else:
            assert "sun_shadows" not in base.stages and idle == {bench.label(c) for c in swept}
