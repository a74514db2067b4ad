"""The CPU reference renderer (rawk.reference) against closed-form answers, and the GPU
against it."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import attenuation, light_sums, pixel_rays, plane_hits

import rawk
import rawk.reference
from rawk.meshes import Geometry, primitive
from rawk.reference import render_reference
from rawk.scene import euler_matrix, transform_matrix

TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
ANGLED = dict(position=(0.0, 3.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=50.0)
BELOW = dict(position=(0.0, -4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)


def plane_scene(camera, material=None, ambient=(0, 0, 0), size=40.0, far=100.0):
    scene = rawk.Scene(camera=rawk.Camera(near=0.05, far=far, **camera), ambient=ambient)
    scene.add_mesh(primitive("plane", size=[size, size]), material=material or rawk.Material())
    return scene


def closed_form(camera, w, h, lights, albedo, specular=(0, 0, 0), power=16.0, ambient=(0, 0, 0),
                normal=(0.0, 1.0, 0.0)):
    """The exact model on the plane y = 0 with shading normal `normal` (nan off the plane)."""
    rays = pixel_rays(camera["position"], camera["target"], camera["up"], camera["fov_y"], w, h)
    p, _ = plane_hits(camera["position"], rays)
    diffuse, spec_rgb, _ = light_sums(p, normal, camera["position"], lights, power)
    light_sum = diffuse * np.asarray(albedo) + spec_rgb * np.asarray(specular)
    return np.asarray(ambient) * np.asarray(albedo) + light_sum


def random_lights(n, seed, radius=(0.2, 0.8), spread=3.0):
    rng = np.random.default_rng(seed)
    lights = []
    for _ in range(n):
        common = dict(position=tuple(rng.uniform([-spread, 0.05, -spread], [spread, 1.5, spread])),
                      color=tuple(rng.uniform(0.1, 1, 3)), intensity=float(rng.uniform(0.2, 1)))
        if rng.uniform() < 0.5:
            lights.append(rawk.PointLight(radius=float(rng.uniform(*radius)), **common))
        else:
            lights.append(rawk.EllipsoidLight(radii=tuple(rng.uniform(*radius, 3)),
                                              rotation=tuple(rng.uniform(-90, 90, 3)), **common))
    return lights


GLOSSY_LIGHTS = [
    dict(position=(-0.6, 0.8, 0.0), color=(1.0, 0.1, 0.05), intensity=1.5, radius=3.0),
    dict(position=(0.7, 1.2, 0.3), color=(0.1, 0.2, 1.0), intensity=1.5, radius=3.0),
]


@pytest.mark.parametrize("glossy", [False, True], ids=["diffuse", "glossy"])
def test_point_lights_over_a_plane_match_the_closed_form(glossy):
    if glossy:   # two colours and an RGB specular: only the exact model gets the hue right
        camera, albedo, specular, power = ANGLED, (0.3, 0.3, 0.3), (0.9, 0.5, 0.2), 24.0
        lights = [rawk.PointLight(**spec) for spec in GLOSSY_LIGHTS]
    else:
        camera, albedo, specular, power = TOP, (0.6, 0.5, 0.4), (0, 0, 0), 16.0
        lights = [rawk.PointLight(position=(0.3, 1.5, -0.2), color=(1.0, 0.9, 0.8), intensity=2.0,
                                  radius=3.0)]
    scene = plane_scene(camera, rawk.Material(albedo=albedo, specular=specular, specular_power=power))
    for light in lights:
        scene.add_light(light)
    frame = render_reference(scene, 48, 40)
    exact = closed_form(camera, 48, 40, lights, albedo, specular, power)
    on_plane = np.isfinite(exact).all(axis=-1)
    lit = on_plane & (exact > 1e-4).all(axis=-1)
    assert lit.sum() > 300
    np.testing.assert_allclose(frame.hdr[lit], exact[lit], rtol=1e-3)
    np.testing.assert_allclose(frame.hdr[on_plane], exact[on_plane], rtol=1e-3, atol=1e-7)
    assert (frame.hdr[~on_plane] == 0).all() and np.isinf(frame.depth[~on_plane]).all()


def test_rotated_ellipsoid_footprint_is_zero_outside_its_ellipse():
    light = rawk.EllipsoidLight(position=(0.2, 0.3, -0.1), radii=(2.0, 0.6, 0.7), rotation=(0, 30, 0))
    scene = plane_scene(TOP, rawk.Material(albedo=(1, 1, 1)))
    scene.add_light(light)
    frame = render_reference(scene, 64, 64)
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], 64, 64)
    p, _ = plane_hits(TOP["position"], rays)
    _, d = attenuation(p, light.position, light.radii, euler_matrix((0, 30, 0)))
    outside, inside = d >= 1.0, d < 0.999
    assert inside.sum() > 200 and outside.sum() > 200
    assert (frame.hdr[outside] == 0).all()
    assert (frame.hdr[inside] > 0).all()
    np.testing.assert_allclose(frame.hdr, closed_form(TOP, 64, 64, [light], (1, 1, 1)),
                               rtol=1e-3, atol=1e-9)


def test_zero_lights_give_ambient_times_albedo():
    scene = plane_scene(ANGLED, rawk.Material(albedo=(0.5, 0.25, 0.125)), ambient=(0.2, 0.4, 0.8),
                        size=6.0)
    scene.background = (0.3, 0.0, 1.5)
    frame = render_reference(scene, 32, 32)
    on_plane = np.isfinite(frame.depth)
    assert 100 < on_plane.sum() < 32 * 32 - 100
    np.testing.assert_allclose(frame.hdr[on_plane], 0.1, rtol=1e-6)   # (0.2, 0.4, 0.8) · albedo
    np.testing.assert_allclose(frame.hdr[~on_plane] - [0.3, 0.0, 1.5], 0.0, atol=1e-7)
    assert frame.stats["stages"] == ["reference"] and frame.stats["cpu_ms"] > 0


def test_color_is_exposed_tonemapped_srgb_of_hdr():
    scene = plane_scene(ANGLED, rawk.Material(albedo=(0.9, 0.5, 0.1)), ambient=(0.3, 0.3, 0.3),
                        size=4.0)
    scene.background = (0.02, 0.2, 2.0)
    scene.settings = {"tonemap": "aces", "exposure": 3.0}
    # Explicit settings override the scene's; the scene's override the preset.
    frame = render_reference(scene, 24, 24, settings=rawk.Settings(tonemap="reinhard"))
    x = frame.hdr.astype(np.float64) * 3.0
    x = x / (1 + x)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    assert np.abs(frame.color - srgb * 255).max() <= 0.501   # rounded; hdr is float32


def segment_hits_sphere(p, c, centre, radius):
    """Whether the segments p → c (rows) pass through the ball: |p + s(c − p) − centre| < radius
    for some s in (0, 1)."""
    d = c - p
    f = p - centre
    a, b, k = (d * d).sum(-1), 2 * (f * d).sum(-1), (f * f).sum(-1) - radius ** 2
    disc = b * b - 4 * a * k
    root = np.sqrt(np.maximum(disc, 0))
    s0, s1 = (-b - root) / (2 * a), (-b + root) / (2 * a)
    return (disc > 0) & (s1 > 0) & (s0 < 1)


def test_shadow_of_a_sphere_is_its_exact_geometric_shadow():
    w = h = 64
    centre, radius = np.array([0.0, 0.7, 0.0]), 0.5
    light_pos = np.array([1.2, 2.5, 0.5])
    scene = plane_scene(TOP, rawk.Material(albedo=(0.8, 0.8, 0.8)))
    scene.add_mesh(primitive("sphere", radius=radius), transform=transform_matrix(centre))
    light = scene.add_light(rawk.PointLight(position=tuple(light_pos), radius=8.0, shadows=True))
    frame = render_reference(scene, w, h)

    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    p, t = plane_hits(TOP["position"], rays)
    eye = np.asarray(TOP["position"], float)
    seen = ~segment_hits_sphere(np.broadcast_to(eye, p.shape), p, centre, radius * 1.0001)
    np.testing.assert_allclose(frame.depth[seen], t[seen], rtol=1e-6)
    # The 40-segment sphere's vertices lie on the sphere and its faces within 0.7 % inside it
    # (a 9° x 9° facet): its shadow lies between those of these two spheres.
    light_at = np.broadcast_to(light_pos, p.shape)
    inner = segment_hits_sphere(p, light_at, centre, 0.99 * radius) & seen
    outer = segment_hits_sphere(p, light_at, centre, 1.0001 * radius) & seen
    assert inner.sum() > 150 and (seen & ~outer).sum() > 1500
    assert (frame.hdr[inner] == 0).all()
    assert (frame.hdr[seen & ~outer] > 0).all()
    # The pixels left undecided lie within one pixel of the exact shadow's edge.
    exact = segment_hits_sphere(p, light_at, centre, radius)
    edge = np.zeros_like(exact)
    for axis in (0, 1):
        step = exact != np.roll(exact, 1, axis=axis)
        edge |= step | np.roll(step, -1, axis=axis)
    band = outer & ~inner
    assert (band <= edge).all() and band.sum() < 0.25 * outer.sum()

    light.shadows = False
    assert (render_reference(scene, w, h).hdr[inner] > 0).all()


def test_linear_depth_of_a_tilted_plane_clipped_at_near_and_far():
    rotation, offset = (25.0, 0.0, 15.0), np.array([0.0, 0.2, 0.0])
    near, far = 4.3, 6.0     # the plane's depths run from 3.8 to 7.8: both planes cut it
    scene = rawk.Scene(camera=rawk.Camera(near=near, far=far, **ANGLED))
    scene.add_mesh(primitive("plane", size=[6.0, 6.0]), transform=transform_matrix(offset, rotation))
    frame = render_reference(scene, 40, 30)

    rays = pixel_rays(ANGLED["position"], ANGLED["target"], ANGLED["up"], ANGLED["fov_y"], 40, 30)
    r = euler_matrix(rotation)
    eye = np.asarray(ANGLED["position"], float)
    # rays have unit length along the view axis, so the plane's ray parameter is the view depth.
    t = ((offset - eye) @ r[:, 1]) / (rays @ r[:, 1])
    local = (eye + t[..., None] * rays - offset) @ r        # rows: Rᵀ (p − offset)
    extent = np.maximum(np.abs(local[..., 0]), np.abs(local[..., 2]))
    shown = (extent < 2.99) & (t > near * (1 + 1e-6)) & (t < far * (1 - 1e-6))
    clipped = (extent < 2.99) & ((t < near * (1 - 1e-6)) | (t > far * (1 + 1e-6)))
    assert shown.sum() > 200 and (clipped & (t < near)).sum() > 20 and (clipped & (t > far)).sum() > 20
    np.testing.assert_allclose(frame.depth[shown], t[shown], rtol=1e-6)
    assert np.isinf(frame.depth[clipped | (extent > 3.01)]).all()


def test_a_plane_seen_from_below_is_shaded_on_its_lower_side():
    albedo, specular, power = (0.5, 0.6, 0.7), (0.4, 0.4, 0.4), 12.0
    scene = plane_scene(BELOW, rawk.Material(albedo=albedo, specular=specular, specular_power=power))
    below = rawk.PointLight(position=(0.3, -1.5, -0.2), color=(1.0, 0.8, 0.6), radius=3.0)
    scene.add_light(below)
    # A light above the plane reaches it, but on the side the camera does not see.
    scene.add_light(rawk.PointLight(position=(0.0, 0.5, 0.0), intensity=5.0, radius=3.0))
    frame = render_reference(scene, 40, 40)
    exact = closed_form(BELOW, 40, 40, [below], albedo, specular, power, normal=(0.0, -1.0, 0.0))
    assert (exact > 1e-3).sum() > 300
    np.testing.assert_allclose(frame.hdr, exact, rtol=1e-3, atol=1e-9)


def test_texture_and_vertex_colours_multiply_the_albedo():
    # A 2 x 2 m quad in y = 0 with u = (x + 1)/2, v = (1 − z)/2 (v = 1 at the image's top as
    # seen from TOP), red vertex colour rising with x, and a texture whose top half is one
    # colour and bottom half another (8 rows, so v in [1/16, 7/16] samples only the bottom).
    corners = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], float)
    uv = np.stack([(corners[:, 0] + 1) / 2, (1 - corners[:, 2]) / 2], axis=1)
    colours = np.stack([(corners[:, 0] + 1) / 2, np.ones(4), np.ones(4)], axis=1)
    quad = Geometry.from_arrays(corners, [[0, 1, 2], [0, 2, 3]], texcoords=uv, colors=colours)
    texture = np.zeros((8, 8, 4), np.uint8)
    texture[:4], texture[4:] = (200, 40, 90, 255), (30, 120, 250, 255)
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(1, 1, 1))
    scene.add_mesh(quad, material=rawk.Material(albedo=(0.5, 0.8, 1.0), texture=texture))
    frame = render_reference(scene, 48, 48)

    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], 48, 48)
    p, _ = plane_hits(TOP["position"], rays)
    v = (1 - p[..., 2]) / 2

    def decode(c):
        c = np.asarray(c) / 255
        return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)

    red = (p[..., 0] + 1) / 2
    tint = np.stack([red, np.ones_like(red), np.ones_like(red)], axis=-1) * (0.5, 0.8, 1.0)
    inside = np.abs(p[..., 0]) < 0.98
    for rows, texel in (((v > 1 / 16) & (v < 7 / 16), (30, 120, 250)),
                        ((v > 9 / 16) & (v < 15 / 16), (200, 40, 90))):
        sel = rows & inside
        assert sel.sum() > 100
        np.testing.assert_allclose(frame.hdr[sel], tint[sel] * decode(texel), rtol=1e-5)


def test_ten_thousand_lights_match_the_closed_form():
    lights = random_lights(10_000, seed=3)
    for light in lights:
        light.intensity *= 0.03   # keep the sum near 1
    scene = plane_scene(TOP, rawk.Material(albedo=(1, 1, 1)))
    for light in lights:
        scene.add_light(light)
    frame = render_reference(scene, 32, 32)
    exact = closed_form(TOP, 32, 32, lights, (1, 1, 1))
    assert exact.max() > 0.05
    np.testing.assert_allclose(frame.hdr, exact, rtol=1e-3, atol=1e-9)


class _AllTriangles:
    """An r-tree stand-in for trimesh's ray_triangle_id: every triangle is a candidate."""

    def __init__(self, mesh):
        self.bounds, self.count = mesh.bounds.ravel(), len(mesh.faces)

    def intersection(self, _box):
        return range(self.count)


class _TrimeshIntersector:
    """A trimesh intersector with embreex's interface, from trimesh's own ray-triangle code."""

    def __init__(self, mesh):
        self.mesh = mesh

    def intersects_first(self, origins, dirs):
        tri, ray, _ = trimesh.ray.ray_triangle.ray_triangle_id(
            self.mesh.triangles, origins, dirs, tree=_AllTriangles(self.mesh), multiple_hits=False)
        first = np.full(len(origins), -1)
        first[ray] = tri
        return first


def test_a_trimesh_intersector_gives_the_same_frame(monkeypatch):
    """The path taken when embreex is importable, driven by trimesh's numpy ray code."""
    scene = plane_scene(TOP, rawk.Material(albedo=(0.8, 0.8, 0.8)), ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("sphere", radius=0.5, segments=16),
                   transform=transform_matrix((0, 0.7, 0)))
    scene.add_light(rawk.PointLight(position=(1.2, 2.5, 0.5), radius=8.0, shadows=True))
    own = render_reference(scene, 24, 24)
    monkeypatch.setattr(rawk.reference, "_EmbreeIntersector", _TrimeshIntersector)
    other = render_reference(scene, 24, 24)
    assert (own.stats["ray_caster"], other.stats["ray_caster"]) == ("numpy", "embree")
    shadowed = own.hdr[..., 0] < 0.06
    assert shadowed.sum() > 10
    np.testing.assert_allclose(other.hdr, own.hdr, rtol=1e-6)
    np.testing.assert_array_equal(other.depth, own.depth)


def test_gpu_with_rgb_specular_agrees_with_the_reference(render):
    floor = rawk.Material(albedo=(0.5, 0.45, 0.4), specular=0.3, specular_power=8.0)
    scene = plane_scene(ANGLED, floor, ambient=(0.02, 0.02, 0.02), size=8.0)
    ball = rawk.Material(albedo=(0.7, 0.3, 0.2), specular=(0.5, 0.4, 0.3), specular_power=6.0)
    scene.add_mesh(primitive("sphere", radius=0.6), transform=transform_matrix((0.3, 0.6, 0.0)),
                   material=ball)
    for spec in GLOSSY_LIGHTS:
        scene.add_light(rawk.PointLight(**spec))
    scene.add_light(rawk.EllipsoidLight(position=(0.5, 1.6, 1.2), radii=(2.5, 1.8, 2.0),
                                        rotation=(20, 40, 0), color=(0.9, 1.0, 0.6), intensity=0.8))
    gpu = render(scene, 64, 48, specular="rgb", light_buffer="rgba32f")
    ref = render_reference(scene, 64, 48)
    assert ref.hdr.max() > 0.3
    np.testing.assert_array_equal(np.isfinite(gpu.depth), np.isfinite(ref.depth))
    # The rasteriser snaps vertices to a sub-pixel grid, so a pixel centre within that of a
    # silhouette edge may see the surface behind: compare pixels that see the same surface.
    same = np.isclose(gpu.depth, ref.depth, rtol=1e-4, atol=0)     # inf == inf included
    assert same.sum() >= same.size - 3
    assert np.abs(gpu.hdr - ref.hdr)[same].max() < 3e-3


def _skin_step_scene(width=0.3):
    """Two skin planes side by side, white and dark, under one broad light: the diffuse
    term steps at x = 0, and scattering must soften the step."""
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0),
                                          up=(0.0, 0.0, -1.0), fov_y=60.0), settings={"sss.width": width})
    for x, albedo in ((-1.5, (0.9, 0.9, 0.9)), (1.5, (0.05, 0.05, 0.05))):
        scene.add_mesh(primitive("plane", size=[3.0, 6.0]), transform=transform_matrix((x, 0.0, 0.0)),
                       material=rawk.Material(albedo=albedo, kind="skin"))
    scene.add_light(rawk.PointLight(position=(0.0, 3.0, 0.0), radius=20.0, intensity=1.0))
    return scene


def test_reference_scatters_skin_and_keeps_energy():
    scene = _skin_step_scene()
    ref = render_reference(scene, 48, 48).hdr
    for mesh in scene.meshes:
        mesh.material = rawk.Material(albedo=mesh.material.albedo, kind="opaque")
    opaque = render_reference(scene, 48, 48).hdr
    step = slice(20, 28)
    # Red scatters farthest: across the step it carries more light into the dark side.
    dark = (slice(None), slice(25, 27))
    gain = ref[dark] - opaque[dark]
    assert (gain[..., 0] > 0).all() and gain[..., 0].mean() > 2 * gain[..., 2].mean()
    # Away from the step nothing changes: a uniformly lit area keeps its energy.
    # (a smooth falloff changes by its curvature only: 1e-4)
    np.testing.assert_allclose(ref[4:-4, 4:12], opaque[4:-4, 4:12], rtol=2e-4)   # the image border
    # cuts the kernel (screen space), so border rows are left out
    np.testing.assert_allclose(ref[4:-4, 38:-4], opaque[4:-4, 38:-4], rtol=2e-4)
    assert np.abs(ref[:, step] - opaque[:, step]).max() > 0.01


def test_gpu_separable_sss_approaches_the_reference(render):
    scene = _skin_step_scene()
    ref = render_reference(scene, 48, 48).hdr
    err = {m: np.sqrt(np.mean((render(scene, 48, 48, light_buffer="rgba32f", **{"sss.mode": m,
                               "sss.samples": 25}).hdr - ref)[:, 16:32] ** 2))
           for m in ("off", "separable", "jittered")}
    assert err["separable"] < 0.5 * err["off"], err
    assert err["jittered"] < err["off"], err
