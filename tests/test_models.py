"""Model files from Debian's assimp-testmodels, shown with Scene.for_model and rendered small.

The files live in /usr/share/assimp/models; tests needing one skip without it (CI installs
the package).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import lum
from PIL import Image

import rawk
from rawk import meshes
from rawk.errors import SceneError
from rawk.gltf_extras import model_cameras
from rawk.meshes import Part, load_mesh_file, primitive

MODELS = Path("/usr/share/assimp/models")
ENGINE = "glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb"
BOX = "glTF2/BoxTextured-glTF/BoxTextured.gltf"
WUSON_PLY = "PLY/Wuson.ply"
SPIDER = "OBJ/spider.obj"
STL = "STL/Wuson.stl"
W, H = 64, 48


def model(rel: str) -> Path:
    path = MODELS / rel
    if not path.is_file():
        pytest.skip(f"{path} not found: install Debian's assimp-testmodels (CI does)")
    return path


def hits(frame: rawk.Frame) -> np.ndarray:
    return np.isfinite(frame.depth)


def chroma_variance(rgb: np.ndarray) -> float:
    """Variance of r, g, b / (r + g + b) over (N, 3) colours: shading alone leaves it ~0."""
    total = rgb.sum(axis=1)
    c = rgb[total > 1e-4] / total[total > 1e-4, None]
    return float(c.var(axis=0).sum())


def hue_count(rgb: np.ndarray, min_share: float = 0.03) -> int:
    """How many 30° hue sectors hold at least `min_share` of the (N, 3) colours, counting
    only saturated ones (chroma > 25 % of the brightest channel)."""
    r, g, b = rgb.T
    peak = rgb.max(axis=1)
    saturated = peak - rgb.min(axis=1) > 0.25 * np.maximum(peak, 1e-6)
    hue = np.degrees(np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b)) % 360.0
    counts = np.histogram(hue[saturated], bins=12, range=(0.0, 360.0))[0]
    return int((counts >= min_share * len(rgb)).sum())


def fibonacci_sphere(centre: np.ndarray, radius: float, n: int = 400) -> np.ndarray:
    i = np.arange(n) + 0.5
    y = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0 ** 0.5) * i
    ring = np.sqrt(1.0 - y * y)
    return centre + radius * np.stack([ring * np.cos(phi), y, ring * np.sin(phi)], axis=1)


def ndc(camera: rawk.Camera, points: np.ndarray, aspect: float) -> np.ndarray:
    clip = np.c_[points, np.ones(len(points))] @ (
        camera.projection_matrix(aspect) @ camera.view_matrix()).T
    return clip[:, :3] / clip[:, 3:]


# --------------------------------------------------------------------------- every model


@pytest.mark.parametrize("rel", [ENGINE, "glTF2/ClearCoat-glTF/ClearCoatTest.gltf", BOX,
                                 WUSON_PLY, "OBJ/WusonOBJ.obj", SPIDER])
def test_framed_render_is_plausible(render, rel):
    scene = rawk.Scene.for_model(model(rel))
    frame = render(scene, W, H)
    hit = hits(frame)
    assert np.isfinite(frame.hdr).all()
    assert 0.03 < hit.mean() < 0.95, hit.mean()
    own = model_cameras(model(rel))
    if own:   # the engine brings its own camera (made for a 1:1 frame): the scene's, not framed
        np.testing.assert_allclose(scene.camera.position, own[0].position)
        assert scene.camera.fov_y == own[0].fov_y
    else:     # framed, not cropped: the model keeps off the image border
        assert not np.concatenate([hit[0], hit[-1], hit[:, 0], hit[:, -1]]).any()
    depth = frame.depth[hit]
    assert scene.camera.near < depth.min() and depth.max() < scene.camera.far
    # Lit, not black: the rig adds far more than the ambient term, and shows on screen.
    lit = np.median(lum(frame.hdr[hit]))
    for light in scene.lights:
        scene.remove(light)
    ambient_only = np.median(lum(render(scene, W, H).hdr[hit]))
    assert lit > 5.0 * ambient_only, (lit, ambient_only)
    assert np.median(frame.color[hit].max(axis=1)) > 24


def test_for_model_fits_the_bounding_sphere_and_lights_it():
    scene = rawk.Scene.for_model(model(BOX))
    lo, hi = scene.bounds()
    centre, radius = (lo + hi) / 2.0, np.linalg.norm(hi - lo) / 2.0
    cam = scene.camera
    np.testing.assert_allclose(cam.target, centre, atol=1e-9)
    assert cam.fov_y == 45.0 and cam.position[1] > centre[1] and cam.position[2] > centre[2]
    sphere = fibonacci_sphere(centre, radius)
    p = ndc(cam, sphere, 16.0 / 9.0)
    assert np.all(np.abs(p) < 1.0)                  # inside both fovs and near..far
    assert np.abs(p[:, 1]).max() > 0.85             # and filling the frame's height
    assert cam.far / cam.near < 10.0                # depth precision independent of scale
    # Framing for a portrait frame is limited by the horizontal field of view.
    tall = scene.frame_camera(fov_y=45.0, aspect=0.5)
    assert np.all(np.abs(ndc(tall, sphere, 0.5)) < 1.0)

    assert len(scene.lights) == 3
    for light in scene.lights:
        assert isinstance(light, rawk.PointLight)
        assert np.linalg.norm(np.subtract(light.position, centre)) + radius <= light.radius
        assert min(light.color) >= 0.85 * max(light.color)  # white-ish


def test_key_light_gives_a_0_8_albedo_surface_0_8_radiance(render):
    """A small 0.8-albedo plane at the model's centre, facing the key light alone."""
    scene = rawk.Scene.for_model(model(BOX), ambient=(0.0, 0.0, 0.0))
    centre, radius = scene.camera.target, np.linalg.norm(np.subtract(*scene.bounds())) / 2.0
    key, *others = sorted(scene.lights, key=lambda light: -light.intensity * max(light.color))
    for obj in [*scene.meshes, *others]:
        scene.remove(obj)
    to_key = np.subtract(key.position, centre)
    to_key /= np.linalg.norm(to_key)
    side = np.cross(to_key, (0.0, 0.0, 1.0))
    side /= np.linalg.norm(side)
    facing = np.eye(4)
    facing[:3, :3] = np.column_stack([side, to_key, np.cross(side, to_key)])  # +y -> key
    facing[:3, 3] = centre
    scene.add_mesh(primitive("plane", size=[0.2 * radius] * 2),
                   material=rawk.Material(albedo=(0.8, 0.8, 0.8)), transform=facing)
    camera = rawk.Camera(position=centre + 0.5 * radius * to_key, target=centre, up=side,
                         fov_y=10.0, near=0.1 * radius, far=radius)
    frame = render(scene, 8, 8, camera=camera)
    assert hits(frame).all()
    np.testing.assert_allclose(lum(frame.hdr), 0.8, rtol=0.05)


# --------------------------------------------------------------------------- glTF


def test_gltf_node_transforms_place_the_parts(render):
    scene = rawk.Scene.for_model(model(ENGINE))
    parts = scene.meshes[0].parts
    moved = [p for p in parts if not np.allclose(p.transform, np.eye(4))]
    assert len(parts) > 50 and len(moved) > len(parts) // 2
    assert len({p.transform.tobytes() for p in parts}) > 20
    frame = render(scene, W, H)
    hit = hits(frame)
    rows, cols = np.nonzero(hit)
    assert 0.08 < hit.mean() < 0.6
    assert np.ptp(cols) > 0.4 * W                       # the engine is wide
    assert abs(cols.mean() - W / 2) < 0.1 * W and abs(rows.mean() - H / 2) < 0.15 * H
    assert chroma_variance(frame.hdr[hit]) > 1e-2     # the parts' own base colours
    # The same parts without their node transforms make a different picture.
    piled = rawk.Scene(camera=scene.camera, ambient=scene.ambient)
    piled.add_mesh([Part(p.geometry, p.material) for p in parts])
    for light in scene.lights:
        piled.add_light(light)
    other = hits(render(piled, W, H))
    assert (hit & other).sum() < 0.5 * (hit | other).sum()


def test_gltf_base_colour_texture_is_sampled(render):
    scene = rawk.Scene.for_model(model(BOX))
    instance = scene.meshes[0]
    assert instance.parts[0].material.texture is not None
    textured = render(scene, W, H)
    instance.material = rawk.Material(albedo=instance.parts[0].material.albedo)
    plain = render(scene, W, H)
    hit = hits(textured)
    assert np.array_equal(hit, hits(plain))
    assert chroma_variance(textured.hdr[hit]) > 100.0 * chroma_variance(plain.hdr[hit])
    assert hue_count(textured.hdr[hit]) >= 2          # the logo's blue sky and green hills
    assert hue_count(plain.hdr[hit]) == 0


@pytest.mark.parametrize("rel, mirrored", [("glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf", False),
                                           (BOX, True)])
def test_gltf_texture_orientation_follows_the_file_uvs(render, rel, mirrored):
    """Looking straight at the box's front (+z) face, the picture matches the texture as the
    file maps it, and not the texture flipped or mirrored. The face's u lies in [k, k + 1], k odd:
    BoxTextured-glTF's sampler (wrapS MIRRORED_REPEAT) mirrors it there, the Embedded
    copy's (REPEAT) does not."""
    scene = rawk.Scene.for_model(model(rel), ambient=(0.0, 0.0, 0.0))
    n, half = 48, np.tan(np.radians(10.0))
    camera = rawk.Camera(position=(0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), fov_y=20.0,
                         near=1.0, far=5.0)
    frame = render(scene, n, n, camera=camera)
    assert np.allclose(frame.depth, 2.5, atol=1e-3)   # every pixel on the front face
    # World x, y of the pixel centres on the face at z = 0.5 (view depth 2.5).
    xy = ((np.arange(n) + 0.5) / n * 2.0 - 1.0) * half * 2.5
    # BoxTextured's node turns mesh -y to world +z; the file's uvs put texture column 0
    # at world x = +0.5 and row 0 at world y = +0.5 on that face.
    tex = scene.meshes[0].parts[0].material.texture[:, :, :3]
    rows = ((0.5 + xy) * tex.shape[0]).astype(int)  # pixel row i is at world y = -xy[i]
    cols = ((0.5 - xy) * tex.shape[1]).astype(int)
    expected = tex[rows[:, None], cols[None, :]].astype(np.float64)
    if mirrored:
        expected = expected[:, ::-1]

    def chroma(rgb: np.ndarray) -> np.ndarray:
        return (rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1e-6)).reshape(-1, 3)

    def match(reference: np.ndarray) -> float:
        a, b = chroma(frame.hdr), chroma((reference / 255.0) ** 2.2)
        return float(np.corrcoef(a[:, 2] - a[:, 1], b[:, 2] - b[:, 1])[0, 1])

    right = match(expected)
    assert right > 0.9
    for wrong in (expected[::-1], expected[:, ::-1], expected[::-1, ::-1]):
        assert match(wrong) < right - 0.2


def test_gltf_1_is_refused_naming_the_file_and_version():
    path = model("glTF/CesiumMilkTruck/CesiumMilkTruck.gltf")
    with pytest.raises(SceneError) as info:
        rawk.Scene.for_model(path)
    message = str(info.value)
    assert str(path) in message and "glTF 1" in message and "2.0" in message


def test_missing_file_is_a_scene_error_naming_it(tmp_path):
    path = tmp_path / "no-such-model.glb"
    with pytest.raises(SceneError, match="no-such-model.glb"):
        rawk.Scene.for_model(path)


# --------------------------------------------------------------------------- OBJ, PLY


def test_obj_texture_orientation(render, tmp_path):
    """OBJ v = 0 is the image's bottom row: a texture red on top, blue below, green on the
    left shows that way on a quad facing the camera."""
    image = np.zeros((16, 16, 3), np.uint8)
    image[:8, :, 0] = image[8:, :, 2] = 255
    image[:, :4, 1] = 255
    Image.fromarray(image).save(tmp_path / "tex.png")
    (tmp_path / "quad.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.png\n")
    (tmp_path / "quad.obj").write_text(
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nusemtl m\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n")
    scene = rawk.Scene.for_model(tmp_path / "quad.obj")
    camera = rawk.Camera(position=(0.0, 0.0, 1.5), target=(0.0, 0.0, 0.0), fov_y=60.0)
    hdr = render(scene, 16, 16, camera=camera).hdr  # the quad fills the view
    top, bottom = hdr[:8, 6:].mean(axis=(0, 1)), hdr[8:, 6:].mean(axis=(0, 1))
    assert top[0] > 5 * top[2] and bottom[2] > 5 * bottom[0]
    assert hdr[:, :2, 1].mean() > 5 * hdr[:, -2:, 1].mean()


def test_obj_mtl_textures_are_sampled(render):
    scene = rawk.Scene.for_model(model(SPIDER))
    instance = scene.meshes[0]
    assert all(p.material.texture is not None for p in instance.parts)
    textured = render(scene, W, H)
    instance.material = rawk.Material(albedo=(0.8, 0.8, 0.8))
    plain = render(scene, W, H)
    hit = hits(textured)
    assert hue_count(textured.hdr[hit]) >= 2          # brown legs, yellow-grey body
    assert chroma_variance(textured.hdr[hit]) > 20.0 * chroma_variance(plain.hdr[hit])


def test_model_without_material_is_neutral_grey(render):
    scene = rawk.Scene.for_model(model(WUSON_PLY))
    own = render(scene, W, H)
    scene.meshes[0].material = rawk.Material(albedo=(0.5, 0.5, 0.5))
    grey = render(scene, W, H)
    hit = hits(own)
    np.testing.assert_allclose(own.hdr[hit], grey.hdr[hit], rtol=0.02, atol=1e-3)


def test_scene_file_material_overrides_the_models(render):
    path = model(WUSON_PLY)
    scene = rawk.Scene.from_dict({
        "rawk_scene": 1,
        "materials": {"red": {"albedo": [0.8, 0.05, 0.05]}},
        "meshes": [{"path": str(path), "material": "red"}],
        "lights": [{"type": "point", "position": [0, 4, 6], "intensity": 2, "radius": 20}],
    })
    assert [m.name for m in scene.meshes[0].part_materials()] == ["red"]
    frame = render(scene, W, H)          # no camera in the file: the renderer frames it
    hit = hits(frame)
    assert hit.mean() > 0.02
    r, g, b = frame.hdr[hit].mean(axis=0)
    assert r > 5 * g and r > 5 * b
    red, green, blue = frame.color[hit].astype(float).mean(axis=0)
    assert red > 2 * green and red > 2 * blue


# --------------------------------------------------------------------------- no normals


def icosphere_ply(path: Path, subdivisions: int = 5) -> Path:
    """A unit icosphere (subdivisions 5: 20,480 triangles) as a PLY without normals."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    trimesh.Trimesh(sphere.vertices, sphere.faces, process=False).export(
        path, include_attributes=False)
    assert b"property float nx" not in path.read_bytes()[:1000]
    return path


def angle_to_radial(geometry) -> np.ndarray:
    """Degrees between each vertex normal and the direction from the origin to the vertex."""
    radial = geometry.positions / np.linalg.norm(geometry.positions, axis=1, keepdims=True)
    cosine = np.sum(radial * geometry.normals, axis=1)
    return np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0)))


@pytest.mark.parametrize("source", ["assimp-stl", "generated-ply"])
def test_model_without_normals_renders_with_nothing_on_stderr(tmp_path, source):
    """trimesh computes missing normals with scipy, which rawk does not install: asking it
    printed a traceback (and took minutes on large models)."""
    path = model(STL) if source == "assimp-stl" else icosphere_ply(tmp_path / "sphere.ply")
    out = tmp_path / "x.png"
    proc = subprocess.run([sys.executable, "-m", "rawk", "render", str(path), "-o", str(out),
                           "--width", str(W), "--height", str(H)], capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == ""
    image = np.asarray(Image.open(out).convert("RGB"), dtype=np.float64)
    lit = np.abs(image - image[0, 0]).max(axis=2) > 8       # differs from the background
    assert 0.03 < lit.mean() < 0.95


def test_missing_normals_are_never_asked_of_trimesh(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("trimesh was asked to compute vertex normals")

    box = trimesh.creation.box()
    files = [icosphere_ply(tmp_path / "sphere.ply", 2), tmp_path / "box.stl",
             tmp_path / "box.obj", tmp_path / "box.glb"]
    for path in files[1:]:
        options = {} if path.suffix == ".stl" else {"include_normals": False}
        trimesh.Trimesh(box.vertices, box.faces, process=False).export(path, **options)
    monkeypatch.setattr(trimesh.geometry, "weighted_vertex_normals", refuse)
    for path in files:
        (part,) = load_mesh_file(path)
        geometry = part.geometry
        assert np.isfinite(geometry.normals).all(), path.name
        np.testing.assert_allclose(np.linalg.norm(geometry.normals, axis=1), 1.0, atol=1e-6)
    # The icosphere shares its vertices: normals are smooth (area-weighted), not per face.
    (sphere,) = load_mesh_file(files[0])
    assert angle_to_radial(sphere.geometry).max() < 2.0       # face normals: up to 11°


def test_a_files_own_normals_are_kept(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    tilted = sphere.vertices + [0.0, 0.5, 0.0]                  # not the geometric normals
    path = tmp_path / "tilted.glb"
    trimesh.Trimesh(sphere.vertices, sphere.faces, vertex_normals=tilted,
                    process=False).export(path)
    (part,) = load_mesh_file(path)
    expected = tilted / np.linalg.norm(tilted, axis=1, keepdims=True)
    order = np.lexsort(np.round(part.geometry.positions, 5).T)
    reference = np.lexsort(np.round(sphere.vertices, 5).T)
    np.testing.assert_allclose(part.geometry.normals[order], expected[reference], atol=1e-6)


def test_face_coloured_mesh_without_normals_stays_smooth(tmp_path):
    """Face colours give every triangle its own corners; the normals are still those of the
    shared vertices, so a sphere is not faceted."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    mesh = trimesh.Trimesh(sphere.vertices, sphere.faces, process=False)
    mesh.visual.face_colors = np.tile([200, 40, 40, 255], (len(sphere.faces), 1))
    path = tmp_path / "faces.ply"
    mesh.export(path, include_attributes=False)
    (part,) = load_mesh_file(path)
    geometry = part.geometry
    assert len(geometry.positions) == 3 * len(sphere.faces)    # corners split for the colours
    assert geometry.colors is not None
    assert angle_to_radial(geometry).max() < 2.0
    flat = meshes.Geometry.from_arrays(geometry.positions, geometry.indices)
    assert angle_to_radial(flat).max() > 5.0                     # what per-face normals give


def test_normals_an_in_memory_mesh_made_stale_are_recomputed():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    before = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    sphere.vertex_normals = before                             # trimesh caches these
    sphere.vertices = sphere.vertices * [1.0, 3.0, 1.0]        # now an ellipsoid
    (part,) = meshes.parts_from_trimesh(sphere)
    fresh = meshes.Geometry.from_arrays(sphere.vertices, sphere.faces)
    np.testing.assert_allclose(part.geometry.normals, fresh.normals, atol=1e-6)
    assert np.abs(part.geometry.normals - before).max() > 0.3


def test_a_cleared_file_cache_reads_the_file_again(tmp_path):
    """Loads of an unchanged file share its converted geometry; after clear_file_cache the
    next load converts it anew (the cold load benchmarks/load_time.py times)."""
    from rawk import meshes
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    first = meshes.load_mesh_file(path)[0].geometry
    assert meshes.load_mesh_file(path)[0].geometry is first
    meshes.clear_file_cache()
    again = meshes.load_mesh_file(path)[0].geometry
    assert again is not first and np.array_equal(again.positions, first.positions)
