"""Small GL renders on llvmpipe against closed-form answers of the shading model."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import attenuation, light_sums, lum, pixel_rays, plane_hits

import rawk
from rawk.meshes import primitive
from rawk.scene import euler_matrix, transform_matrix
from rawk.stages import lighting
from rawk.stages.tiled import tile_masks

TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
ANGLED = dict(position=(0.0, 3.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov_y=50.0)


def plane_scene(camera, albedo=(0.6, 0.5, 0.4), specular=0.0, power=16.0, ambient=(0, 0, 0), size=40.0):
    scene = rawk.Scene(camera=rawk.Camera(near=0.05, far=100.0, **camera), ambient=ambient)
    scene.add_mesh(primitive("plane", size=[size, size]),
                   material=rawk.Material(albedo=albedo, specular=specular, specular_power=power))
    return scene


def exact_plane(camera, w, h, lights, albedo, specular=0.0, power=16.0, ambient=(0, 0, 0)):
    """The exact model on the plane y = 0 (N = +y): (radiance, diffuse sums, spec terms)."""
    rays = pixel_rays(camera["position"], camera["target"], camera["up"], camera["fov_y"], w, h)
    p, _ = plane_hits(camera["position"], rays)
    diffuse, spec_rgb, spec_lum = light_sums(p, (0.0, 1.0, 0.0), camera["position"], lights, power)
    albedo = np.asarray(albedo)
    base = np.asarray(ambient) * albedo + diffuse * albedo
    return base + spec_rgb * specular, diffuse, spec_rgb, spec_lum, base


def test_point_light_over_plane_diffuse(render):
    light = rawk.PointLight(position=(0.3, 1.5, -0.2), color=(1.0, 0.9, 0.8), intensity=2.0, radius=3.0)
    scene = plane_scene(TOP)
    scene.add_light(light)
    frame = render(scene, 48, 48)
    exact = exact_plane(TOP, 48, 48, [light], (0.6, 0.5, 0.4))[0]
    lit = exact > 1e-3
    rel = np.abs(frame.hdr[lit] - exact[lit]) / exact[lit]
    assert np.median(rel) < 0.015
    assert np.abs(frame.hdr - exact).max() < 5e-3     # fp16 light buffer and G-buffer
    assert (frame.hdr[~lit] < 2e-3).all()


def test_two_coloured_lights_on_glossy_plane(render):
    lights = [rawk.PointLight(position=(-0.6, 0.8, 0.0), color=(1.0, 0.1, 0.05), intensity=1.5, radius=3.0),
              rawk.PointLight(position=(0.7, 1.2, 0.3), color=(0.1, 0.2, 1.0), intensity=1.5, radius=3.0)]
    albedo, s, power = (0.3, 0.3, 0.3), 0.8, 24.0
    scene = plane_scene(ANGLED, albedo, specular=s, power=power)
    for light in lights:
        scene.add_light(light)
    w = h = 48
    exact, diffuse, _, spec_lum, base = exact_plane(ANGLED, w, h, lights, albedo, s, power)
    on_plane = np.isfinite(exact).all(axis=-1)
    rgb = render(scene, w, h, specular="rgb", light_buffer="rgba32f").hdr
    assert np.abs(rgb - np.nan_to_num(exact))[on_plane].max() < 2e-3
    # The chromaticity reconstruction of docs/scene-format.md, from the exact sums.
    chroma = diffuse / (lum(diffuse)[..., None] + 1e-4) * spec_lum[..., None]
    expected = base + chroma * s
    approx = render(scene, w, h, specular="luminance", light_buffer="rgba32f").hdr
    assert np.abs(approx - np.nan_to_num(expected))[on_plane].max() < 2e-3
    # ... and it is not the exact model where the two lights' colours mix.
    assert np.abs(approx - rgb)[on_plane].max() > 0.05


def test_rotated_ellipsoid_footprint(render):
    light = rawk.EllipsoidLight(position=(0.2, 0.3, -0.1), radii=(2.0, 0.6, 0.7), rotation=(0, 30, 0),
                                color=(1.0, 1.0, 1.0), intensity=1.0)
    scene = plane_scene(TOP, albedo=(1, 1, 1))
    scene.add_light(light)
    w = h = 64
    frame = render(scene, w, h, light_buffer="rgba32f")
    rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], w, h)
    p, _ = plane_hits(TOP["position"], rays)
    _, d = attenuation(p, light.position, light.radii, euler_matrix((0, 30, 0)))
    outside, inside = d > 1.0, d < 0.95
    assert inside.sum() > 200 and outside.sum() > 200
    assert (frame.hdr[outside] == 0).all()
    assert (frame.hdr[inside] > 0).all()
    exact = exact_plane(TOP, w, h, [light], (1, 1, 1))[0]
    assert np.abs(frame.hdr - exact).max() < 1e-3
    # The footprint is the rotated ellipse: its long axis runs along R (1, 0, 0) = (cos30, 0, -sin30).
    ys, xs = np.nonzero(frame.hdr[..., 0] > 0)
    cov = np.cov(np.stack([xs, -ys]))
    axis = np.linalg.eigh(cov)[1][:, -1]
    assert abs(abs(axis @ [np.cos(np.radians(30)), np.sin(np.radians(30))]) - 1) < 0.02


def test_zero_lights_is_ambient_times_albedo(render):
    scene = plane_scene(ANGLED, albedo=(0.5, 0.25, 0.125), ambient=(0.2, 0.4, 0.8))
    frame = render(scene, 32, 32)
    assert "lighting" not in frame.stats["stages"]
    on_plane = np.isfinite(frame.depth)
    assert on_plane.sum() > 100
    np.testing.assert_allclose(frame.hdr[on_plane], np.broadcast_to([0.1, 0.1, 0.1], (on_plane.sum(), 3)),
                               rtol=1e-3)
    assert (frame.hdr[~on_plane] == 0).all()       # background default [0, 0, 0]


def random_lights(n, seed, radius=(0.5, 2.0), spread=3.0):
    rng = np.random.default_rng(seed)
    lights = []
    for _ in range(n):
        if rng.uniform() < 0.5:
            lights.append(rawk.PointLight(position=tuple(rng.uniform([-spread, 0.05, -spread], [spread, 1.5, spread])),
                                          color=tuple(rng.uniform(0.1, 1, 3)), intensity=float(rng.uniform(0.2, 1)),
                                          radius=float(rng.uniform(*radius))))
        else:
            lights.append(rawk.EllipsoidLight(position=tuple(rng.uniform([-spread, 0.05, -spread], [spread, 1.5, spread])),
                                              radii=tuple(rng.uniform(radius[0], radius[1], 3)),
                                              rotation=tuple(rng.uniform(-90, 90, 3)),
                                              color=tuple(rng.uniform(0.1, 1, 3)), intensity=float(rng.uniform(0.2, 1))))
    return lights


def bounded_scene():
    scene = plane_scene(ANGLED, specular=0.5, power=32)
    scene.add_mesh(primitive("sphere", radius=0.6), material=rawk.Material(albedo=(0.7, 0.7, 0.7)),
                   transform=np.array([[1, 0, 0, 0], [0, 1, 0, 0.6], [0, 0, 1, 0], [0, 0, 0, 1.0]]))
    for light in random_lights(60, seed=1):
        scene.add_light(light)
    # A light around the camera: its bounds must fall back to the whole screen.
    scene.add_light(rawk.PointLight(position=(0.0, 3.0, 5.0), radius=6.0, intensity=0.3))
    return scene


def test_gs_bounds_equal_fullscreen(render):
    scene = bounded_scene()
    gs = render(scene, 64, 48, light_bounds="gs", light_buffer="rgba32f")
    full = render(scene, 64, 48, light_bounds="fullscreen", light_buffer="rgba32f")
    assert gs.hdr.max() > 0.1
    assert np.abs(gs.hdr - full.hdr).max() < 1e-3


@pytest.mark.parametrize("specular", ["luminance", "rgb"])
@pytest.mark.parametrize("tile,block", [(16, None), (5, 32), (64, None)])
def test_tiled_light_pass_equals_the_per_light_boxes(render, monkeypatch, specular, tile, block):
    """Tiles of 5 px leave partial tiles at the edges; a 32-light block makes the 61 lights
    three passes that blend; one light is shadowed (drawn by its box after the tiled pass)."""
    if block is not None:
        monkeypatch.setattr(lighting, "block_lights", lambda ctx: block)
    scene = bounded_scene()
    scene.add_light(rawk.PointLight(position=(0.5, 1.5, 0.2), radius=3.0, intensity=0.5, shadows=True))
    keys = dict(light_buffer="rgba32f", specular=specular)
    gs = render(scene, 64, 48, light_bounds="gs", **keys)
    tiled = render(scene, 64, 48, light_bounds="tiled", light_tile=tile, **keys)
    assert tiled.stats["light_tile_pairs"] > 0 and "light_tile_pairs" not in gs.stats
    assert gs.hdr.max() > 0.1
    np.testing.assert_allclose(tiled.hdr, gs.hdr, rtol=1e-4, atol=1e-6)


def test_tile_masks_list_exactly_the_tiles_a_box_touches():
    boxes = np.array([[0, 0, 0, 0], [3, 2, 20, 9], [0, 0, 39, 29], [5, 5, 6, 6]])
    visible = np.array([True, True, True, False])
    masks = tile_masks(boxes, visible, (40, 30), 8)
    assert masks.shape == (2, 4, 5)           # one word of bits, one of nonzero-word ranges
    bits = masks[0]
    assert bits[0, 0] == 0b111 and bits[0, 3] == 0b100 and bits[3, 4] == 0b100
    assert bits[1, 2] == 0b110 and bits[1, 3] == 0b100 and not (bits & 0b1000).any()
    np.testing.assert_array_equal(masks[1], np.full((4, 5), 1 << 16))   # words [0, 1) everywhere


@pytest.mark.parametrize("n,bounds", [(1000, "gs"), (10000, "gs"), (10000, "tiled")])
def test_many_lights_match_the_closed_form(render, n, bounds):
    lights = random_lights(n, seed=n, radius=(0.2, 0.8))
    scale = 300.0 / n     # keep the sum in a comfortable range for every n
    for light in lights:
        light.intensity = light.intensity * scale
    scene = plane_scene(TOP, albedo=(1, 1, 1))
    for light in lights:
        scene.add_light(light)
    frame = render(scene, 32, 32, light_buffer="rgba32f", light_bounds=bounds)
    assert frame.stats["lights"] == n
    exact = exact_plane(TOP, 32, 32, lights, (1, 1, 1))[0]
    assert np.isfinite(frame.hdr).all()
    assert exact.max() > 0.05
    assert np.abs(frame.hdr - exact).max() < 1e-3 * max(1.0, exact.max())


def test_plain_coloured_and_textured_parts_of_both_kinds_in_one_frame(gl_ctx):
    """Batches switch between G-buffer variants (texture and vertex colours on or off) and
    material ids; every part keeps its own albedo and id whatever order they are drawn in."""
    from rawk.meshes import Geometry
    from rawk.reference import render_reference
    from rawk.readback import read
    corners = np.array([[-0.4, 0, 0.4], [0.4, 0, 0.4], [0.4, 0, -0.4], [-0.4, 0, -0.4]])
    colours = np.array([[1, 0.2, 0.2], [0.2, 1, 0.2], [0.2, 0.2, 1], [1, 1, 1]])
    uv = np.stack([(corners[:, 0] + 0.4) / 0.8, (0.4 - corners[:, 2]) / 0.8], axis=1)
    coloured = Geometry.from_arrays(corners, [[0, 1, 2], [0, 2, 3]], colors=colours)
    textured = Geometry.from_arrays(corners, [[0, 1, 2], [0, 2, 3]], texcoords=uv)
    texture = np.full((4, 4, 4), (60, 200, 120, 255), np.uint8)
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(1, 1, 1))
    parts = [("opaque", primitive("plane", size=[0.8, 0.8]), None), ("skin", coloured, None),
             ("opaque", coloured, None), ("skin", textured, texture), ("skin", primitive("plane", size=[0.8, 0.8]), None),
             ("opaque", textured, texture)]
    for i, (kind, geometry, tex) in enumerate(parts):
        x, z = -1.0 + (i % 3), -0.5 + (i // 3)
        scene.add_mesh(geometry, transform=transform_matrix((x, 0, z)),
                       material=rawk.Material(albedo=(0.9, 0.6, 0.3), kind=kind, texture=tex))
    keys = {"sss.mode": "off", "aa": "none", "bloom.strength": 0.0, "light_buffer": "rgba32f"}
    with rawk.Renderer(96, 64, ctx=gl_ctx, settings=rawk.Settings(**keys)) as r:
        frame = r.render(scene)
        ids = read(r.pipeline, r.texture("gbuffer.albedo"), 4)[..., 3]
    exact = render_reference(scene, 96, 64).hdr
    hit = np.isfinite(frame.depth)
    assert hit.sum() > 600
    # Part interiors (away from edges, where the two rasterisations may differ by a pixel).
    core = hit & np.isfinite(render_reference(scene, 96, 64).depth)
    close = np.abs(frame.hdr - exact).max(axis=-1) < 2e-3
    assert close[core].mean() > 0.97
    for i, (kind, _, _) in enumerate(parts):
        x, z = -1.0 + (i % 3), -0.5 + (i // 3)
        rays = pixel_rays(TOP["position"], TOP["target"], TOP["up"], TOP["fov_y"], 96, 64)
        p, _ = plane_hits(TOP["position"], rays)
        inside = (np.abs(p[..., 0] - x) < 0.3) & (np.abs(p[..., 2] - z) < 0.3)
        assert inside.sum() > 40
        assert (ids[inside] == (1.0 if kind == "skin" else 0.0)).all()


def test_a_camera_moved_in_place_moves_the_next_frame(gl_ctx):
    """The renderer keeps the frame's view while the camera is unchanged; setting a field
    of the same Camera object must rebuild it."""
    scene = plane_scene(ANGLED, size=6.0)
    with rawk.Renderer(24, 16, ctx=gl_ctx) as r:
        first = r.render(scene).depth
        scene.camera.position = (0.0, 3.0, 4.0)
        moved = r.render(scene).depth
    with rawk.Renderer(24, 16, ctx=gl_ctx) as fresh:
        expected = fresh.render(scene).depth
    assert not np.array_equal(first, moved)
    np.testing.assert_array_equal(moved, expected)


def test_linear_depth(render):
    scene = plane_scene(ANGLED, size=6.0)
    frame = render(scene, 40, 30)
    rays = pixel_rays(ANGLED["position"], ANGLED["target"], ANGLED["up"], ANGLED["fov_y"], 40, 30)
    p, t = plane_hits(ANGLED["position"], rays)
    # rays have unit length along the view axis, so t is the view depth.
    inside = (np.abs(p[..., 0]) < 2.9) & (np.abs(p[..., 2]) < 2.9)
    outside = ~((np.abs(np.nan_to_num(p[..., 0], nan=9)) <= 3.05) & (np.abs(np.nan_to_num(p[..., 2], nan=9)) <= 3.05))
    assert inside.sum() > 100 and outside.sum() > 50
    np.testing.assert_allclose(frame.depth[inside], t[inside], rtol=1e-5)
    assert np.isinf(frame.depth[outside]).all()


def test_depth_readback_is_the_gbuffer_depth_with_misses_inf(gl_ctx):
    # Frame.depth comes from a pass of its own (misses -> inf on the GPU): bit-equal to the
    # G-buffer's depth where something was hit, at every size and by render and submit alike.
    scene = plane_scene(ANGLED, size=6.0)
    with rawk.Renderer(40, 30, ctx=gl_ctx) as r:
        for w, h in ((40, 30), (17, 9)):
            r.resize(w, h)
            frame = r.render(scene, outputs=("depth",))
            raw = np.empty((h, w), np.float32)
            r.pipeline.framebuffer((r.pipeline.textures["depth"],), None).read_into(
                raw, components=1, dtype="f4", alignment=1)
            hit = raw > 0
            assert frame.depth.shape == (h, w) and 0 < hit.sum() < w * h
            np.testing.assert_array_equal(frame.depth[hit], raw[hit])
            assert np.isposinf(frame.depth[~hit]).all()
            r.submit(scene, outputs=("depth",))
            np.testing.assert_array_equal(r.result().depth, frame.depth)


def test_a_frame_owes_nothing_to_the_one_before(gl_ctx):
    # The geometry pass clears only depth, albedo (its alpha is the material id) and the
    # z/stencil: a glossy, lit, skin-covered frame first must leave no trace in a frame
    # whose pixels are mostly background, against a renderer that never saw the first.
    cover = rawk.Scene(camera=rawk.Camera(near=0.05, far=100.0, **TOP))
    cover.add_mesh(primitive("plane", size=[40, 40]), material=rawk.Material(
        albedo=(0.9, 0.7, 0.6), specular=1.0, specular_power=64, kind="skin"))
    cover.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), intensity=3.0, radius=5.0))
    small = plane_scene(TOP, specular=0.5, size=1.0)
    small.add_mesh(primitive("plane", size=[0.5, 0.5]), transform=transform_matrix((0.8, 0.01, 0.0)),
                   material=rawk.Material(albedo=(0.8, 0.6, 0.5), kind="skin"))
    small.add_light(rawk.PointLight(position=(0.2, 1.0, 0.0), intensity=2.0, radius=3.0))
    for mask in ("stencil", "discard"):
        with rawk.Renderer(24, 24, ctx=gl_ctx) as used, rawk.Renderer(24, 24, ctx=gl_ctx) as fresh:
            used.pipeline.stages[[s.name for s in used.pipeline.stages].index("skin")].mask = mask
            used.render(cover)
            after, alone = used.render(small), fresh.render(small)
            assert np.isinf(alone.depth).sum() > 24 * 24 // 2
            for name in ("color", "hdr", "depth"):
                np.testing.assert_array_equal(getattr(after, name), getattr(alone, name), err_msg=f"{mask} {name}")


def test_display_is_srgb_of_hdr_with_linear_tonemap(render):
    scene = plane_scene(ANGLED, albedo=(0.9, 0.5, 0.1), ambient=(0.3, 0.3, 0.3), size=4.0)
    scene.background = (0.02, 0.2, 2.0)
    frame = render(scene, 24, 24, tonemap="linear")
    x = np.clip(frame.hdr, 0, 1)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    assert np.abs(frame.color.astype(float) - srgb * 255).max() <= 1.0
    np.testing.assert_allclose(frame.hdr[0, 0], [0.02, 0.2, 2.0], rtol=1e-3)   # background
    assert frame.color[0, 0, 2] == 255


def test_stats_name_every_stage_with_a_time(render):
    scene = plane_scene(ANGLED)
    scene.add_light(rawk.PointLight(position=(0, 1, 0), radius=2))
    stats = render(scene, 16, 16, aa="none", **{"bloom.strength": 0.0}).stats
    assert stats["stages"] == ["geometry", "lighting", "resolve+display"]
    assert set(stats["gpu_ms"]) == set(stats["stages"])
    assert all(v >= 0 for v in stats["gpu_ms"].values())
    assert stats["gpu_bytes"] > 16 * 16 * (8 * 3 + 4 + 4 + 8 + 8 + 4)


def light_fragments(gl_ctx, scene, w, h):
    with rawk.Renderer(w, h, settings=rawk.Settings(light_buffer="rgba32f"), ctx=gl_ctx) as r:
        return rawk.stages.lighting.light_fragments(r, scene)


def test_light_boxes_skip_surfaces_beyond_the_lights_reach(gl_ctx, render):
    # Seen from above, a small light high over the floor: its box covers floor pixels, but the
    # floor lies beyond the light's far side, so the depth test drops all of them unshaded.
    high = plane_scene(TOP)
    high.add_light(rawk.PointLight(position=(0.0, 3.0, 0.0), radius=0.5))
    assert light_fragments(gl_ctx, high, 48, 48).sum() == 0
    # Near the floor the light reaches it: every pixel it lights was shaded, once.
    low = plane_scene(TOP)
    low.add_light(rawk.PointLight(position=(0.2, 0.3, -0.4), radius=0.8))
    count = light_fragments(gl_ctx, low, 48, 48)
    lit = render(low, 48, 48, light_buffer="rgba32f").hdr.max(axis=-1) > 0
    assert lit.sum() > 50 and (count[lit] == 1).all() and set(np.unique(count)) <= {0.0, 1.0}


def test_hundreds_of_instances_keep_their_own_matrix_and_material(render):
    # 20 x 15 boxes of one mesh: one instanced draw, 300 instances' attributes from one
    # buffer (past its first growth). Under ambient light alone each box shows ambient * its albedo.
    camera = dict(position=(0.0, 10.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=40.0)
    scene = rawk.Scene(camera=rawk.Camera(**camera), ambient=(1.0, 1.0, 1.0))
    rng = np.random.default_rng(5)
    albedo = rng.uniform(0.1, 0.9, (15, 20, 3))
    box = primitive("box", extents=[0.2, 0.2, 0.2])
    for row in range(15):
        for col in range(20):
            x, z = (col - 9.5) * 0.33, (row - 7.0) * 0.33
            scene.add_mesh(box, material=rawk.Material(albedo=tuple(albedo[row, col])),
                           transform=transform_matrix((x, 0.0, z), rotation=(0, 15 * col, 0)))
    w = h = 160
    frame = render(scene, w, h, light_buffer="rgba32f", aa="none", bloom__strength=0.0)
    rays = pixel_rays(camera["position"], camera["target"], camera["up"], camera["fov_y"], w, h)
    hit_top = 9.9 / -rays[..., 1]                     # the boxes' tops at y = 0.1
    p = np.asarray(camera["position"]) + hit_top[..., None] * rays
    checked = 0
    for row in range(15):
        for col in range(20):
            x, z = (col - 9.5) * 0.33, (row - 7.0) * 0.33
            pix = np.unravel_index(np.argmin((p[..., 0] - x) ** 2 + (p[..., 2] - z) ** 2), (h, w))
            np.testing.assert_allclose(frame.hdr[pix], albedo[row, col], rtol=2e-3)
            assert abs(frame.depth[pix] - 9.9) < 1e-3
            checked += 1
    assert checked == 300


def test_opaque_batches_are_drawn_in_the_order_the_scene_first_uses_their_meshes():
    """Which of two coplanar parts the depth test keeps is decided by the draw order; it
    follows the scene (where each mesh is first used), not the meshes' id(), so a frame is
    the same in every process: swapping the scene's order swaps the batches."""
    from types import SimpleNamespace

    from rawk.gpu_scene import DrawItem, Opaque
    texture = SimpleNamespace(glo=1)
    a, b = SimpleNamespace(name="a"), SimpleNamespace(name="b")

    def item(mesh):
        return DrawItem(mesh, np.eye(4), (1, 1, 1), (0, 0, 0), 1.0, texture, "opaque", 1.0, None,
                        np.array([0.0, 0.0, 0.0, 1.0]))

    for scene_order in ([a, b, a], [b, a, b]):
        built = Opaque.build([item(m) for m in scene_order], {"opaque": 0})
        assert [batch.mesh.name for batch in built.batches] == [scene_order[0].name, scene_order[1].name]
        assert [batch.count for batch in built.batches] == [2, 1]
