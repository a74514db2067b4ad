"""The dataset outputs (normal, albedo, instance, semantic) against closed forms and the ray
cast of the CPU reference; depth and id PNG files; only what is asked for is drawn."""
from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

import rawk
from rawk.meshes import Geometry, primitive
from rawk.outputs import depth_png, for_file, id_png
from rawk.reference import render_reference
from rawk.renderer import ALL_OUTPUTS
from rawk.scene import Camera, Material, Scene, euler_matrix, transform_matrix
from conftest import pixel_rays

W, H = 64, 48
DATASET = ("depth", "normal", "albedo", "instance", "semantic")


def srgb_decode(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def checker(n=4) -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.integers(0, 256, (n, n, 3), dtype=np.uint8)


def busy_scene(camera=None) -> Scene:
    """Overlapping meshes with custom ids and labels, a rotated and a mirrored one, a
    textured floor, vertex colours, and a glass pane in front of everything."""
    camera = camera or Camera((0.6, 2.2, 5.5), (0, 0.5, 0), fov_y=45, near=0.5, far=30)
    scene = Scene(camera=camera, ambient=(0.1, 0.1, 0.1))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=Material(texture=checker()),
                   id=40, label="floor")
    scene.add_mesh(primitive("sphere", radius=0.8, segments=48),
                   material=Material(albedo=(0.9, 0.2, 0.1)), id=3, label="ball",
                   transform=transform_matrix((-0.7, 0.8, 0)))
    scene.add_mesh(primitive("box", extents=[1, 1.4, 0.8]), material=Material(albedo=(0.1, 0.5, 0.9)),
                   id=11, label="crate", transform=transform_matrix((0.8, 0.7, -0.3), (20, 35, -10)))
    mirrored = transform_matrix((0.2, 0.3, 1.2), (0, 15, 0), scale=(-0.5, 0.5, 0.5))
    scene.add_mesh(primitive("box"), material=Material(albedo=(0.3, 0.8, 0.2)), id=12,
                   label="crate", transform=mirrored)
    tri = Geometry.from_arrays(np.array([[-2.5, 0.05, 2], [-1, 0.05, 2], [-2, 1.5, 1.5]], float),
                               [[0, 1, 2]], colors=np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], float))
    scene.add_mesh(tri, id=5)           # unlabelled: label id 0
    scene.add_light(rawk.PointLight((1, 3, 3), radius=10, intensity=1.5))
    return scene


def interior(labels: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood shows one value: inside a silhouette, not on its edge."""
    pad = np.pad(labels, 1, mode="edge")
    same = np.ones(labels.shape, bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            same &= pad[dy:dy + labels.shape[0], dx:dx + labels.shape[1]] == labels
    return same


@pytest.mark.parametrize("aa", ["none", "fxaa", "mlaa"])
def test_instance_masks_equal_the_ray_cast(render, gl_ctx, aa):
    scene = busy_scene()
    with rawk.Renderer(W, H, ctx=gl_ctx, settings=rawk.Settings(aa=aa)) as r:
        gpu = r.render(scene, outputs=("instance", "semantic"))
    ref = render_reference(scene, W, H)
    assert gpu.instance.dtype == np.int32
    # Exact integers only: every value an id of the scene or -1, never a blend of two.
    assert set(np.unique(gpu.instance)) <= {-1, 3, 5, 11, 12, 40}
    assert {3, 5, 11, 12, 40} <= set(np.unique(ref.instance))
    inside = interior(ref.instance)
    assert inside.mean() > 0.6
    np.testing.assert_array_equal(gpu.instance[inside], ref.instance[inside])
    # On silhouette edges rasterisation and the ray cast may pick different sides.
    assert (gpu.instance != ref.instance).mean() < 0.03
    labels = gpu.meta["labels"]
    assert labels == {"": 0, "ball": 1, "crate": 2, "floor": 3}
    np.testing.assert_array_equal(gpu.semantic[inside], ref.semantic[inside])
    by_id = {m["id"]: labels[m["label"]] for m in gpu.meta["instances"]}
    expected = np.vectorize(lambda i: by_id.get(int(i), -1))(gpu.instance)
    np.testing.assert_array_equal(gpu.semantic, expected)


def test_blended_objects_do_not_change_the_g_buffer_outputs(gl_ctx):
    scene = busy_scene()
    with rawk.Renderer(W, H, ctx=gl_ctx) as r:
        before = r.render(scene, outputs=DATASET)
        glass = scene.add_mesh(primitive("plane", size=[6, 6]), id=99, transform=transform_matrix(
            (0, 1, 2.5), (80, 0, 0)), material=Material(kind="transparent", opacity=0.5))
        after = r.render(scene, outputs=DATASET + ("hdr",))
        scene.remove(glass)
        without = r.render(scene, outputs=("hdr",)).hdr
    # The pane covers most of the image: it shows in the colour, not in the G-buffer outputs.
    assert (np.abs(after.hdr - without).max(axis=2) > 1e-3).mean() > 0.5
    for name in ("instance", "semantic", "normal", "albedo"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name))


def analytic_points(camera, depth):
    rays = pixel_rays(camera.position, camera.target, camera.up, camera.fov_y, W, H)
    return np.asarray(camera.position) + rays * depth[..., None]


def test_sphere_normals_are_analytic(render):
    camera = Camera((0.3, 0.5, 4), (0, 0, 0), fov_y=40, near=0.5, far=20)
    centre = np.array([0.1, -0.05, 0.2])
    scene = Scene(camera=camera)
    scene.add_mesh(primitive("sphere", radius=1, segments=64), material=Material(),
                   transform=transform_matrix(centre))
    with rawk.Renderer(W, H, settings=rawk.Settings()) as r:
        frame = r.render(scene, outputs=("normal", "depth"))
    hit = np.isfinite(frame.depth)
    assert hit.mean() > 0.3
    p = analytic_points(camera, frame.depth)[hit]
    n = (p - centre) / np.linalg.norm(p - centre, axis=1, keepdims=True)
    assert np.abs(frame.normal[hit] - n).max() < 1e-3
    assert frame.normal.dtype == np.float32
    np.testing.assert_array_equal(frame.normal[~hit], 0.0)


def test_rotated_box_normals_are_analytic(gl_ctx):
    """Each pixel of the box shows one face: its normal is that face's rotated axis."""
    rotation = (25.0, 40.0, -15.0)
    camera = Camera((1.0, 1.5, 4), (0, 0, 0), fov_y=40, near=0.5, far=20)
    scene = Scene(camera=camera)
    scene.add_mesh(primitive("box", extents=[1.5, 1.2, 1.0]), material=Material(),
                   transform=transform_matrix((0, 0, 0), rotation))
    with rawk.Renderer(W, H, ctx=gl_ctx) as r:
        frame = r.render(scene, outputs=("normal", "instance"))
    axes = euler_matrix(rotation)
    faces = np.concatenate([axes.T, -axes.T])           # the six outward face normals
    hit = frame.instance >= 0
    assert hit.mean() > 0.15
    n = frame.normal[hit]
    nearest = faces[np.argmax(n @ faces.T, axis=1)]
    assert np.abs(n - nearest).max() < 1e-3
    assert len({tuple(f) for f in nearest}) == 3        # three faces seen


def test_albedo_equals_materials_and_textures(gl_ctx):
    """Orthographic, straight down on a 2x2 textured plane that fills the image: pixel (u, v)
    sees texture coordinate ((u + 0.5) / W, 1 - (v + 0.5) / H), so the albedo is the
    bilinear filter of the sRGB-decoded texels (GL filters sRGB after decoding) times the
    material colour; a plain sphere on top shows its material's albedo exactly."""
    size = 32
    tex = checker(4)
    tint = (0.9, 0.7, 0.5)
    camera = Camera.orthographic(2.0, position=(0, 5, 0), target=(0, 0, 0), up=(0, 0, -1), far=10)
    scene = Scene(camera=camera)
    scene.add_mesh(primitive("plane", size=[2, 2]), material=Material(albedo=tint, texture=tex))
    scene.add_mesh(primitive("sphere", radius=0.2), material=Material(albedo=(0.25, 0.5, 0.75)),
                   transform=transform_matrix((0.5, 0.5, 0.5)))
    with rawk.Renderer(size, size, ctx=gl_ctx) as r:
        frame = r.render(scene, outputs=("albedo", "instance"))
    texels = srgb_decode(tex / 255.0)
    u = (np.arange(size) + 0.5) / size
    x = u * 4 - 0.5                                      # texel-centre coordinates
    i0 = np.floor(x).astype(int)
    f = x - i0
    def lerp_axis(a, axis):
        lo, hi = np.take(a, i0 % 4, axis=axis), np.take(a, (i0 + 1) % 4, axis=axis)
        w = f.reshape([-1 if k == axis else 1 for k in range(a.ndim)])
        return lo * (1 - w) + hi * w
    # Image row v looks at texture row v (texture rows run top-first, v = 1 at the far edge,
    # which is the top of this image).
    expected = lerp_axis(lerp_axis(texels, 0), 1) * tint
    floor = frame.instance == 0
    assert floor.mean() > 0.8
    # GL leaves the precision of the filter's weights to the implementation: with 8
    # fractional bits (NVIDIA; Direct3D's minimum) each axis's weight may be 2^-8 off, times
    # the step between the texels it blends; the albedo target itself rounds to 1e-3.
    steps = np.abs(np.diff(texels, axis=0, append=texels[:1])).max() + np.abs(
        np.diff(texels, axis=1, append=texels[:, :1])).max()
    assert np.abs(frame.albedo[floor] - expected[floor]).max() < 2.0**-8 * steps * max(tint) + 1e-3
    ball = frame.instance == 1
    assert ball.sum() > 10
    assert np.abs(frame.albedo[ball] - (0.25, 0.5, 0.75)).max() < 1e-3


def test_reference_agrees_with_the_gpu_on_every_output(gl_ctx):
    scene = busy_scene()
    with rawk.Renderer(W, H, ctx=gl_ctx, settings=rawk.Settings(aa="none")) as r:
        gpu = r.render(scene, outputs=ALL_OUTPUTS)
    ref = render_reference(scene, W, H)
    inside = interior(ref.instance) & interior(gpu.instance)
    hit = inside & (ref.instance >= 0)
    assert hit.mean() > 0.4
    np.testing.assert_array_equal(gpu.instance[inside], ref.instance[inside])
    np.testing.assert_array_equal(gpu.semantic[inside], ref.semantic[inside])
    assert np.abs(gpu.normal[hit] - ref.normal[hit]).max() < 1e-3
    # Textured pixels: GL's mipmapped filter against the reference's bilinear one.
    assert np.percentile(np.abs(gpu.albedo[hit] - ref.albedo[hit]), 99) < 2e-2
    plain = hit & np.isin(ref.instance, [3, 11, 12])
    assert np.abs(gpu.albedo[plain] - ref.albedo[plain]).max() < 1e-3
    np.testing.assert_allclose(gpu.depth[hit], ref.depth[hit], rtol=1e-4)
    for frame in (gpu, ref):
        miss = frame.instance < 0
        assert (frame.normal[miss] == 0).all() and (frame.albedo[miss] == 0).all()
        assert (frame.semantic[miss] == -1).all()
    assert gpu.meta == ref.meta


def test_only_what_is_asked_for_is_drawn(gl_ctx):
    scene = busy_scene()
    with rawk.Renderer(W, H, ctx=gl_ctx) as r:
        plain = r.render(scene, outputs=("color",))
        ids = r.render(scene, outputs=("semantic",))
        again = r.render(scene, outputs=("color", "normal"))
    assert "gbuffer.instance" not in plain.stats["targets"]
    assert "gbuffer.instance" in ids.stats["targets"]
    assert "gbuffer.instance" not in again.stats["targets"]       # freed again
    assert ids.instance is None and ids.color is None and ids.semantic is not None
    np.testing.assert_array_equal(again.color, plain.color)
    assert plain.normal is None and plain.instance is None


def test_g_buffer_outputs_need_the_prepass(gl_ctx):
    with rawk.Renderer(W, H, ctx=gl_ctx, settings=rawk.Settings(pipeline="forward")) as r:
        with pytest.raises(rawk.SettingsError, match="normal.*G-buffer.*pipeline=prepass"):
            r.render(busy_scene(), outputs=("color", "normal"))


def test_duplicate_ids_are_refused():
    scene = busy_scene()
    with pytest.raises(rawk.SceneError, match="id 3 is already"):
        scene.add_mesh(primitive("box"), id=3)
    scene.meshes[0].id = 3
    with pytest.raises(rawk.SceneError, match="share id 3"):
        scene.check_ids()
    with pytest.raises(rawk.SceneError, match=r"\$.meshes\[1\].id.*id of \$.meshes\[0\]"):
        Scene.from_dict({"rawk_scene": 1, "meshes": [{"primitive": "box"},
                                                     {"primitive": "box", "id": 0}]})
    with pytest.raises(rawk.SceneError, match=r"\$.meshes\[0\].id: expected an integer"):
        Scene.from_dict({"rawk_scene": 1, "meshes": [{"primitive": "box", "id": -2}]})


def test_scene_file_ids_and_labels():
    scene = Scene.from_dict({"rawk_scene": 1, "meshes": [
        {"primitive": "box", "label": "crate"}, {"primitive": "sphere", "id": 7, "label": "ball"},
        {"primitive": "box"}]})
    assert [(m.id, m.label) for m in scene.meshes] == [(0, "crate"), (7, "ball"), (2, "")]
    assert scene.instance_table()["labels"] == {"": 0, "ball": 1, "crate": 2}


def test_depth_png_is_millimetres():
    depth = np.array([[0.0015, 1.2344, np.inf], [65.535, 65.5356, 70.0]], np.float32)
    np.testing.assert_array_equal(depth_png(depth), [[2, 1234, 0], [65535, 0, 0]])
    png = Image.open(io.BytesIO(rawk.outputs.encode(rawk.outputs.Path("d.png"), depth_png(depth))))
    np.testing.assert_array_equal(np.asarray(png), depth_png(depth))


def test_id_png_round_trips_exactly():
    ids = np.array([[-1, 0, 1], [255, 256, 32767]], np.int32)
    data = rawk.outputs.encode(rawk.outputs.Path("i.png"), id_png(ids, "i.png"))
    back = np.asarray(Image.open(io.BytesIO(data))).astype(np.uint16).view(np.int16)
    np.testing.assert_array_equal(back, ids)
    with pytest.raises(rawk.RawkError, match="40000.*16-bit PNG"):
        id_png(np.array([[40000]], np.int32), "i.png")
    with pytest.raises(rawk.RawkError, match="normal can be written as .npy or .exr"):
        for_file("normal", rawk.outputs.Path("n.png"), np.zeros((1, 1, 3), np.float32))


def test_frame_shows_itself_in_jupyter(render):
    frame = render(busy_scene(), W, H)
    png = Image.open(io.BytesIO(frame._repr_png_()))
    np.testing.assert_array_equal(np.asarray(png), frame.color)
    assert rawk.renderer.Frame(None, None, None)._repr_png_() is None


def test_large_ids_are_exact(gl_ctx):
    """Ids past float32's integers (2^24 + 1) and up to int32's largest come back exactly:
    the id travels as an integer attribute into an integer target."""
    scene = Scene(camera=Camera((0, 0, 5), (0, 0, 0), fov_y=40))
    big = (2**24 + 1, 2**31 - 1)
    for x, i in zip((-0.8, 0.8), big):
        scene.add_mesh(primitive("sphere", radius=0.6), id=i, transform=transform_matrix((x, 0, 0)))
    with rawk.Renderer(W, H, ctx=gl_ctx) as r:
        frame = r.render(scene, outputs=("instance",))
    assert set(np.unique(frame.instance)) == {-1, *big}
    assert (frame.instance[:, : W // 2] != big[1]).all() and (frame.instance[:, W // 2:] != big[0]).all()


@pytest.mark.parametrize("offset", [0, rawk.frame.LOOKUP_IDS], ids=["table", "sorted search"])
def test_semantic_is_each_instances_label_and_an_unknown_id_is_an_error(offset):
    """Both ways of mapping instance ids to label ids (a table for ids under LOOKUP_IDS, a
    sorted search above) give each pixel its mesh's label, -1 where nothing was hit."""
    from rawk.errors import ContextError
    from rawk.frame import semantic_from_instance
    ids = [offset + 7, offset + 2, offset + 40]
    table = {"instances": [{"id": i, "label": l} for i, l in zip(ids, ["tree", "", "tree"])],
             "labels": {"": 0, "tree": 1}}
    rng = np.random.default_rng(3)
    pick = rng.integers(-1, 3, size=(12, 16))
    instance = np.where(pick < 0, -1, np.array(ids)[np.maximum(pick, 0)]).astype(np.int32)
    expected = np.where(pick < 0, -1, np.array([1, 0, 1])[np.maximum(pick, 0)])
    out = semantic_from_instance(instance, table)
    assert out.dtype == np.int32 and (pick < 0).any() and (pick == 2).any()
    np.testing.assert_array_equal(out, expected)
    for bad in (offset + 3, offset + 41, -2):
        broken = instance.copy()
        broken[5, 5] = bad
        with pytest.raises(ContextError, match="no mesh has"):
            semantic_from_instance(broken, table)
