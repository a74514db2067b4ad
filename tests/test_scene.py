"""Scene model, scene-file loader, primitives, Geometry validation and mesh files (no GL)."""

import json
import math
import os

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from rawk import meshes
from rawk.errors import SceneError, SettingsError
from rawk.meshes import Geometry, Part, load_mesh_file, parts_from_trimesh, primitive
from rawk.scene import (Camera, EllipsoidLight, Material, MeshInstance, PointLight, Scene,
                        euler_matrix, transform_matrix)

# --------------------------------------------------------------------------- helpers


def ndc(camera: Camera, point, aspect=1.0):
    clip = camera.projection_matrix(aspect) @ camera.view_matrix() @ np.append(point, 1.0)
    return clip[:3] / clip[3]


def write_scene(path, doc) -> str:
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return str(path)


def load_error(tmp_path, doc) -> str:
    """The message of loading `doc` from tmp_path/scene.json, with paths shown relative."""
    with pytest.raises(SceneError) as info:
        Scene.load(write_scene(tmp_path / "scene.json", doc))
    return str(info.value).replace(f"{tmp_path}/", "")


def scene_with(**top):
    return {"rawk_scene": 1, **top}


def face_normals(g: Geometry) -> np.ndarray:
    p = g.positions[g.indices].astype(np.float64)
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


@pytest.fixture
def texture_image():
    rng = np.random.default_rng(1)
    return Image.fromarray(rng.integers(0, 256, (4, 8, 3), dtype=np.uint8))


@pytest.fixture
def glb_file(tmp_path, texture_image):
    """A GLB with a textured box under a translated parent node and a rotated child node."""
    box = trimesh.creation.box()
    material = trimesh.visual.material.PBRMaterial(baseColorFactor=[0.2, 0.4, 0.6, 1.0],
                                                   baseColorTexture=texture_image)
    uv = np.random.default_rng(2).random((len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="parent", geom_name="box",
                       transform=trimesh.transformations.translation_matrix([1, 0, 0]))
    scene.add_geometry(box, node_name="child", geom_name="box", parent_node_name="parent",
                       transform=transform_matrix((0, 2, 0), (0, 90, 0)))
    path = tmp_path / "model.glb"
    scene.export(path)
    return path


@pytest.fixture
def obj_file(tmp_path, texture_image):
    box = trimesh.creation.box()
    material = trimesh.visual.material.SimpleMaterial(diffuse=[255, 0, 0, 255],
                                                      image=texture_image)
    uv = np.random.default_rng(3).random((len(box.vertices), 2))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    path = tmp_path / "models" / "crate.obj"
    path.parent.mkdir()
    box.export(path)
    assert "Kd 1.0" in (path.parent / "material.mtl").read_text()
    return path


@pytest.fixture
def ply_file(tmp_path):
    box = trimesh.creation.box()
    box.visual.vertex_colors = np.tile([255, 128, 0, 255], (len(box.vertices), 1))
    path = tmp_path / "coloured.ply"
    box.export(path)
    return path


# --------------------------------------------------------------------------- transforms


def test_euler_y90_turns_x_into_minus_z():
    np.testing.assert_allclose(euler_matrix((0, 90, 0)) @ [1, 0, 0], [0, 0, -1], atol=1e-12)


def test_euler_applies_x_then_y_then_z():
    # X by 90 takes +y to +z, then Y by 90 takes +z to +x; Z by 90 then takes +x to +y.
    np.testing.assert_allclose(euler_matrix((90, 90, 0)) @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(euler_matrix((90, 90, 90)) @ [0, 1, 0], [0, 1, 0], atol=1e-12)
    r = euler_matrix((10, 20, 30))
    np.testing.assert_allclose(r, euler_matrix((0, 0, 30)) @ euler_matrix((0, 20, 0))
                               @ euler_matrix((10, 0, 0)), atol=1e-12)


def test_transform_is_translate_rotate_scale():
    m = transform_matrix(translation=(1, 2, 3), rotation=(0, 0, 90), scale=2)
    # scale (1,0,0) to (2,0,0), rotate about z to (0,2,0), then move by (1,2,3)
    np.testing.assert_allclose(m @ [1, 0, 0, 1], [1, 4, 3, 1], atol=1e-12)
    np.testing.assert_allclose(transform_matrix(scale=(1, 2, 3)) @ [1, 1, 1, 1], [1, 2, 3, 1])


def test_transform_rejects_zero_scale_and_bad_vectors():
    with pytest.raises(SceneError, match=r"transform\.scale: expected a non-zero scale"):
        transform_matrix(scale=0)
    with pytest.raises(SceneError, match=r"transform\.rotation\[1\]: expected a finite number"):
        transform_matrix(rotation=(0, math.inf, 0))


# --------------------------------------------------------------------------- camera


def test_camera_view_matrix_hand_derived():
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0))
    np.testing.assert_allclose(cam.view_matrix(), [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -5],
                                                   [0, 0, 0, 1]], atol=1e-12)
    # From +x looking at the origin, the camera's right (forward × up) is world -z.
    cam = Camera(position=(3, 0, 0), target=(0, 0, 0))
    v = cam.view_matrix()
    np.testing.assert_allclose(v @ [0, 0, 0, 1], [0, 0, -3, 1], atol=1e-12)
    np.testing.assert_allclose(v[:3, :3] @ [0, 0, -1], [1, 0, 0], atol=1e-12)


def test_camera_projection_hand_derived():
    cam = Camera(position=(0, 0, 0), target=(0, 0, -1), fov_y=90, near=1, far=3)
    np.testing.assert_allclose(cam.projection_matrix(2.0), [[0.5, 0, 0, 0], [0, 1, 0, 0],
                                                            [0, 0, -2, -3], [0, 0, -1, 0]],
                               atol=1e-12)


def test_camera_target_projects_to_ndc_centre_and_frustum_edges():
    cam = Camera(position=(1, 2, 6), target=(0, 1, 0), fov_y=50, near=0.5, far=20)
    np.testing.assert_allclose(ndc(cam, cam.target, 16 / 9)[:2], [0, 0], atol=1e-12)
    cam = Camera(position=(0, 0, 0), target=(0, 0, -1), fov_y=60, near=0.5, far=20)
    d, half = 4.0, math.tan(math.radians(30))
    np.testing.assert_allclose(ndc(cam, (0, half * d, -d)), [0, 1, ndc(cam, (0, 0, -d))[2]])
    np.testing.assert_allclose(ndc(cam, (2 * half * d, 0, -d), aspect=2)[0], 1.0)
    assert ndc(cam, (0, 0, -0.5))[2] == pytest.approx(-1)
    assert ndc(cam, (0, 0, -20))[2] == pytest.approx(1)


@pytest.mark.parametrize("kwargs, message", [
    (dict(near=0), r"Camera\.near: expected a finite number > 0, got 0"),
    (dict(near=2, far=1), r"Camera\.far: expected a number > near \(2\), got 1"),
    (dict(fov_y=180), r"Camera\.fov_y: expected a number in \(0, 180\), got 180"),
    (dict(target=(0, 0, 5)), r"Camera\.target: expected a point different from position"),
    (dict(up=(0, 0, 2)), r"Camera\.up: expected a direction not parallel to the view"),
    (dict(up=(0, 0, 0)), r"Camera\.up: expected a non-zero direction"),
    (dict(position=(0, 0, "x")), r"Camera\.position\[2\]: expected a finite number, got \"x\""),
])
def test_camera_validation(kwargs, message):
    with pytest.raises(SceneError, match=message):
        Camera(**{"position": (0, 0, 5), "target": (0, 0, 0), **kwargs})


def test_camera_update_sets_related_fields_together():
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0))
    with pytest.raises(SceneError):
        cam.near = 200  # far is still 100
    v = cam.version
    cam.update(near=200, far=300)
    assert (cam.near, cam.far) == (200.0, 300.0) and cam.version > v


# --------------------------------------------------------------------------- materials, lights


def test_material_defaults_and_specular_rgb():
    m = Material()
    assert (m.albedo, m.specular, m.specular_power, m.kind, m.opacity, m.texture) == \
        ((0.5, 0.5, 0.5), 0.0, 16.0, "opaque", 1.0, None)
    assert Material(specular=0.3).specular_rgb == (0.3, 0.3, 0.3)
    assert Material(specular=[0.1, 0.2, 0.3]).specular_rgb == (0.1, 0.2, 0.3)


@pytest.mark.parametrize("kwargs, message", [
    (dict(albedo=(0.5, -0.1, 0)), r"Material\.albedo\[1\]: expected a finite number >= 0"),
    (dict(specular=-1), r"Material\.specular: expected a finite number >= 0, got -1"),
    (dict(specular_power=math.nan), r"Material\.specular_power: expected a finite number"),
    (dict(opacity=1.5), r"Material\.opacity: expected a number in \[0, 1\], got 1.5"),
    (dict(kind="skn"), r"Material\.kind: expected one of .*got \"skn\" \(did you mean 'skin'\?\)"),
    (dict(texture=np.zeros((2, 2), np.float32)), r"Material\.texture: expected .* uint8"),
])
def test_material_validation(kwargs, message):
    with pytest.raises(SceneError, match=message):
        Material(**kwargs)


def test_material_texture_normalised_to_readonly_rgba(texture_image):
    rgb = np.asarray(texture_image)
    m = Material(texture=rgb)
    assert m.texture.shape == (4, 8, 4) and m.texture.dtype == np.uint8
    assert (m.texture[..., :3] == rgb).all() and (m.texture[..., 3] == 255).all()
    assert not m.texture.flags.writeable
    assert Material(texture=m.texture).texture is m.texture  # shared, not copied
    assert (Material(texture=texture_image).texture == m.texture).all()


def test_light_fields_radii_and_rotation():
    p = PointLight(position=(0, 3, 0), radius=8)
    assert p.radii == (8.0, 8.0, 8.0) and p.color == (1.0, 1.0, 1.0) and p.intensity == 1.0
    assert not p.shadows
    np.testing.assert_array_equal(p.rotation_matrix(), np.eye(3))
    e = EllipsoidLight(position=(2, 1, 0), radii=(4, 1, 1), rotation=(0, 90, 0))
    assert e.radii == (4.0, 1.0, 1.0)
    np.testing.assert_allclose(e.rotation_matrix() @ [4, 0, 0], [0, 0, -4], atol=1e-12)


@pytest.mark.parametrize("make, message", [
    (lambda: PointLight((0, 0, 0), radius=0), r"PointLight\.radius: expected a finite number > 0"),
    (lambda: EllipsoidLight((0, 0, 0), radii=(1, 1, -2)), r"EllipsoidLight\.radii\[2\]: .*> 0"),
    (lambda: EllipsoidLight((0, 0, 0), radii=(1, 1)), r"EllipsoidLight\.radii: expected a list"),
    (lambda: PointLight((0, 0, 0), color=(1, -1, 0)), r"PointLight\.color\[1\]: .*>= 0"),
    (lambda: PointLight((0, 0, 0), intensity=math.inf), r"PointLight\.intensity: .*got Infinity"),
    (lambda: PointLight((0, 0, 0), shadows=1), r"PointLight\.shadows: expected true or false"),
])
def test_light_validation(make, message):
    with pytest.raises(SceneError, match=message):
        make()


def test_setting_a_field_stamps_a_new_version():
    light = PointLight(position=(0, 0, 0))
    other = Material()
    v0 = light.version
    light.intensity = 3
    v1 = light.version
    other.albedo = (1, 1, 1)
    light.position = [1, 2, 3]
    assert v0 < v1 < other.version < light.version
    assert light.position == (1.0, 2.0, 3.0) and isinstance(light.position[0], float)
    with pytest.raises(SceneError):
        light.radius = -1
    assert light.radius == 1.0 and light.version > v1  # a failed set changes nothing
    with pytest.raises(AttributeError, match="did you mean 'color'"):
        light.colour = (1, 0, 0)
    with pytest.raises(AttributeError):
        light.radii = (1, 2, 3)  # derived from radius


# --------------------------------------------------------------------------- geometry


def test_geometry_arrays_types_and_immutability():
    g = Geometry.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], name="tri")
    assert g.positions.dtype == np.float32 and g.normals.dtype == np.float32
    assert g.indices.dtype == np.uint32 and g.indices.shape == (1, 3)
    assert g.texcoords is None and g.colors is None
    np.testing.assert_allclose(g.normals, [[0, 0, 1]] * 3)
    np.testing.assert_array_equal(g.bounds, [[0, 0, 0], [1, 1, 0]])
    with pytest.raises(ValueError):
        g.positions[0, 0] = 5
    with pytest.raises(AttributeError):
        g.name = "x"
    with pytest.raises(TypeError):
        Geometry()
    assert Geometry.from_arrays(g.positions, g.indices).uid != g.uid


def test_geometry_drops_nan_vertices_with_their_triangles():
    pos = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0], [1, 1, 0]]
    g = Geometry.from_arrays(pos, [[0, 1, 2], [1, 3, 2], [1, 4, 2]],
                             texcoords=np.arange(10).reshape(5, 2))
    assert len(g.indices) == 2 and len(g.positions) == 4
    assert np.isfinite(g.positions).all()
    # The surviving vertices keep their own texcoords after compaction.
    assert g.texcoords.tolist() == [[0, 1], [2, 3], [4, 5], [8, 9]]
    np.testing.assert_array_equal(g.positions[g.indices[1]], [[1, 0, 0], [1, 1, 0], [0, 1, 0]])


def test_geometry_drops_zero_area_triangles():
    pos = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]]
    g = Geometry.from_arrays(pos, [[0, 1, 2], [0, 1, 3], [2, 2, 1]])  # collinear, repeated
    assert g.indices.tolist() == [[0, 1, 2]] and len(g.positions) == 3


@pytest.mark.parametrize("indices, message", [
    ([[0, 1, 3]], r"mesh 'bad': index 3 is out of range for 3 vertices"),
    ([[0, -1, 2]], r"mesh 'bad': index -1 is out of range"),
    ([[0, 1.5, 2]], r"mesh 'bad': indices must be integers, got 1.5"),
    ([[0, 1]], r"mesh 'bad': indices must be an integer \(M, 3\) array"),
])
def test_geometry_rejects_bad_indices(indices, message):
    with pytest.raises(SceneError, match=message):
        Geometry.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], indices, name="bad")


def test_geometry_with_no_valid_triangles_is_an_error():
    with pytest.raises(SceneError, match="mesh 'flat' has no valid triangles"):
        Geometry.from_arrays([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], name="flat")
    with pytest.raises(SceneError, match="has no valid triangles"):
        Geometry.from_arrays([[0, 0, 0], [1, 0, 0], [0, np.inf, 0]], [[0, 1, 2]])


def test_geometry_repairs_missing_zero_and_nan_normals():
    # Two triangles of a tent: areas 1 and 0.5, so the shared vertices' normals lean.
    pos = [[0, 0, 0], [0, 0, -1], [-2, 1, 0], [1, 1, 0]]
    given = [[0, 0, 0], [np.nan, 0, 0], [0, 5, 0], [0, 1, 0]]
    g = Geometry.from_arrays(pos, [[0, 1, 2], [1, 0, 3]], normals=given)
    np.testing.assert_allclose(np.linalg.norm(g.normals, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(g.normals[2:], [[0, 1, 0], [0, 1, 0]])  # valid ones kept, unit
    n1, n2 = (np.cross(np.subtract(pos[b], pos[a]), np.subtract(pos[c], pos[a]))
              for a, b, c in [(0, 1, 2), (1, 0, 3)])
    expected = (n1 + n2) / np.linalg.norm(n1 + n2)  # area-weighted: unnormalised crosses
    np.testing.assert_allclose(g.normals[0], expected, atol=1e-6)
    np.testing.assert_allclose(g.normals[1], expected, atol=1e-6)


def test_geometry_normal_where_faces_cancel_falls_back_to_a_face():
    # Two coincident triangles facing opposite ways cancel at every vertex.
    g = Geometry.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 1]])
    np.testing.assert_allclose(np.abs(g.normals[:, 2]), 1)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 30).flatmap(lambda n: st.tuples(
    st.lists(st.lists(st.one_of(st.floats(-10, 10), st.just(math.nan)), min_size=3, max_size=3),
             min_size=n, max_size=n),
    st.lists(st.lists(st.integers(0, n - 1), min_size=3, max_size=3), min_size=1, max_size=40))))
def test_geometry_output_is_always_clean(data):
    positions, indices = data
    try:
        g = Geometry.from_arrays(positions, indices)
    except SceneError as e:
        assert "no valid triangles" in str(e)
        return
    assert np.isfinite(g.positions).all()
    assert g.indices.max() < len(g.positions)
    np.testing.assert_allclose(np.linalg.norm(g.normals, axis=1), 1, atol=1e-5)
    assert (np.linalg.norm(face_normals(g), axis=1) > 0).all()
    assert len(np.unique(g.indices)) == len(g.positions)  # no unreferenced vertices


# --------------------------------------------------------------------------- primitives


def test_plane_faces_up_and_winds_ccw_from_above():
    g = primitive("plane", size=[4, 2])
    np.testing.assert_array_equal(g.normals, np.tile([0, 1, 0], (len(g.normals), 1)))
    assert (face_normals(g)[:, 1] > 0).all()  # CCW seen from +y
    np.testing.assert_allclose(g.bounds, [[-2, 0, -1], [2, 0, 1]])
    assert primitive("plane").bounds.tolist() == [[-0.5, 0, -0.5], [0.5, 0, 0.5]]


def test_box_extents_and_flat_outward_normals():
    g = primitive("box", extents=[1, 2, 3])
    np.testing.assert_allclose(g.bounds, [[-0.5, -1, -1.5], [0.5, 1, 1.5]])
    assert len(g.indices) == 12
    # Each vertex normal is an axis, and the vertex lies on that face of the box.
    axis = np.argmax(np.abs(g.normals), axis=1)
    assert (np.abs(g.normals).max(axis=1) == 1).all()
    half = np.array([0.5, 1, 1.5])
    rows = np.arange(len(axis))
    np.testing.assert_allclose(g.positions[rows, axis], g.normals[rows, axis] * half[axis])
    # Every triangle winds CCW seen from outside (agrees with its normals).
    assert (np.einsum("ij,ij->i", face_normals(g), g.normals[g.indices[:, 0]]) > 0).all()


@pytest.mark.parametrize("radius", [0.5, 3.0])
def test_sphere_vertices_on_radius_with_smooth_normals(radius):
    g = primitive("sphere", radius=radius)
    np.testing.assert_allclose(np.linalg.norm(g.positions, axis=1), radius, rtol=1e-6)
    np.testing.assert_allclose(g.normals, g.positions / radius, atol=1e-6)
    assert 1000 <= len(g.indices) <= 2000
    assert g.texcoords is not None and g.texcoords.min() >= 0 and g.texcoords.max() <= 1
    assert (np.einsum("ij,ij->i", face_normals(g), g.positions[g.indices].mean(axis=1)) > 0).all()


@pytest.mark.parametrize("kind", ["cylinder", "capsule"])
def test_cylinder_and_capsule_along_y_and_outward(kind):
    g = primitive(kind, radius=0.3, height=2.0)
    np.testing.assert_allclose(g.bounds, [[-0.3, -1, -0.3], [0.3, 1, 0.3]], atol=1e-6)
    centre_dir = g.positions[g.indices].mean(axis=1)
    assert (np.einsum("ij,ij->i", face_normals(g), centre_dir) > 0).all()
    np.testing.assert_allclose(np.linalg.norm(g.normals, axis=1), 1, atol=1e-6)


def test_cylinder_caps_are_flat_and_side_is_smooth():
    g = primitive("cylinder", radius=1, height=2, segments=16)
    cap = np.abs(g.positions[:, 1]) == 1
    side = np.abs(g.normals[:, 1]) < 1e-6
    assert cap.any() and side.any()
    np.testing.assert_allclose(g.normals[side], g.positions[side] * [1, 0, 1], atol=1e-6)
    np.testing.assert_allclose(g.normals[~side], np.sign(g.positions[~side, 1:2]) * [0, 1, 0])


def test_capsule_is_sphere_swept_along_y():
    g = primitive("capsule", radius=0.5, height=3)
    # Distance from the segment y in [-1, 1] on the axis is the radius everywhere.
    axis_point = np.stack([0 * g.positions[:, 0], np.clip(g.positions[:, 1], -1, 1),
                           0 * g.positions[:, 0]], axis=1)
    np.testing.assert_allclose(np.linalg.norm(g.positions - axis_point, axis=1), 0.5, rtol=1e-5)


@pytest.mark.parametrize("kind, params, message", [
    ("sphere", dict(radius=0), r"sphere\.radius: expected a number in \(0, 3\.40282e\+38\], got 0"),
    ("plane", dict(size=[1, -1]), r"plane\.size\[1\]: expected a number in \(0, 3\.40282e\+38\], got -1"),
    ("box", dict(extents=[1, 1, math.nan]), r"box\.extents\[2\]: .*got NaN"),
    ("cylinder", dict(height=math.inf), r"cylinder\.height: expected a number in \(0, 3\.40282e\+38\]"),
    ("capsule", dict(radius=1, height=1), r"capsule\.height: expected a number >= 2 \* radius"),
    ("sphere", dict(segments=2), r"sphere\.segments: expected an integer in \[3, 1024\]"),
    ("sphere", dict(size=1), r"sphere: unknown parameter 'size'"),
    ("sphre", {}, r"unknown primitive 'sphre' \(did you mean 'sphere'\?\)"),
])
def test_primitive_validation(kind, params, message):
    with pytest.raises(SceneError, match=message):
        primitive(kind, **params)


def test_equal_primitives_share_one_geometry():
    assert primitive("sphere", radius=2) is primitive("sphere", radius=2.0)
    assert primitive("sphere", radius=2) is not primitive("sphere", radius=1)


# --------------------------------------------------------------------------- mesh files


def test_gltf_node_transforms_and_base_colour(glb_file):
    parts = load_mesh_file(glb_file)
    assert len(parts) == 2
    by_y = sorted(parts, key=lambda p: p.transform[1, 3])
    np.testing.assert_allclose(by_y[0].transform, transform_matrix((1, 0, 0)), atol=1e-6)
    # child = parent @ local: translated (1,2,0) and rotated about y
    np.testing.assert_allclose(by_y[1].transform, transform_matrix((1, 2, 0), (0, 90, 0)),
                               atol=1e-6)
    for part in parts:
        np.testing.assert_allclose(part.material.albedo, [0.2, 0.4, 0.6], atol=1 / 255)
        assert part.material.texture.shape == (4, 8, 4)
        assert part.geometry.texcoords is not None
        np.testing.assert_allclose(part.geometry.bounds, [[-0.5] * 3, [0.5] * 3])


def test_obj_mtl_diffuse_and_texture(obj_file, texture_image):
    (part,) = load_mesh_file(obj_file)
    assert part.material.albedo == (1.0, 0.0, 0.0)
    assert part.material.name == "material_0"
    np.testing.assert_array_equal(part.material.texture[..., :3], np.asarray(texture_image))
    assert part.geometry.texcoords.shape == (len(part.geometry.positions), 2)


def test_ply_vertex_colours_are_linearised(ply_file):
    (part,) = load_mesh_file(ply_file)
    # sRGB 128/255 is 0.2158605 in linear light
    np.testing.assert_allclose(part.geometry.colors, np.tile([1, 0.2158605, 0], (8, 1)),
                               atol=1e-6)
    assert part.material.albedo == (0.5, 0.5, 0.5) and part.material.texture is None


def test_stl_gets_flat_shading_and_grey(tmp_path):
    path = tmp_path / "part.stl"
    trimesh.creation.box().export(path)
    (part,) = load_mesh_file(path)
    assert part.material.albedo == (0.5, 0.5, 0.5)
    fn = face_normals(part.geometry)
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    np.testing.assert_allclose(part.geometry.normals[part.geometry.indices[:, 0]], fn, atol=1e-6)


def test_same_file_twice_gives_same_geometry_but_fresh_materials(glb_file):
    first, second = load_mesh_file(glb_file), load_mesh_file(str(glb_file))
    assert [p.geometry.uid for p in first] == [p.geometry.uid for p in second]
    assert first[0].material is not second[0].material
    assert first[0].material.texture is second[0].material.texture  # one GPU texture
    st_ = os.stat(glb_file)
    os.utime(glb_file, ns=(st_.st_atime_ns, st_.st_mtime_ns + 10**9))
    assert load_mesh_file(glb_file)[0].geometry.uid != first[0].geometry.uid


def test_mesh_file_errors_name_the_file(tmp_path, monkeypatch):
    with pytest.raises(SceneError, match=r"nothere\.obj: no such mesh file"):
        load_mesh_file(tmp_path / "nothere.obj")
    (tmp_path / "a.fbx").write_bytes(b"x")
    with pytest.raises(SceneError, match=r"a\.fbx: unsupported mesh format '\.fbx'; expected"):
        load_mesh_file(tmp_path / "a.fbx")
    (tmp_path / "junk.glb").write_bytes(b"nonsense" * 10)
    with pytest.raises(SceneError, match=r"junk\.glb: expected a GLB file"):
        load_mesh_file(tmp_path / "junk.glb")
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n")
    with pytest.raises(SceneError, match=r"junk\.ply: cannot be loaded"):
        load_mesh_file(tmp_path / "junk.ply")
    (tmp_path / "lines.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match=r"lines\.obj: .*no valid triangles"):
        load_mesh_file(tmp_path / "lines.obj")
    monkeypatch.setattr(meshes, "MAX_FILE_BYTES", 10)
    with pytest.raises(SceneError, match=r"junk\.glb: mesh file is 0 MiB, more than the limit"):
        load_mesh_file(tmp_path / "junk.glb")


def test_gltf_1_is_refused_with_its_version(tmp_path):
    (tmp_path / "old.gltf").write_text(json.dumps({"asset": {"version": "1.0"}, "meshes": {}}))
    with pytest.raises(SceneError, match=r"old\.gltf: is glTF 1\.0; only glTF 2\.0 is supported"):
        load_mesh_file(tmp_path / "old.gltf")
    header = b"glTF" + (1).to_bytes(4, "little") + (40).to_bytes(4, "little") + bytes(28)
    (tmp_path / "old.glb").write_bytes(header)
    with pytest.raises(SceneError, match=r"old\.glb: is a glTF 1\.0 binary"):
        load_mesh_file(tmp_path / "old.glb")


def test_declared_triangle_count_is_checked_before_loading(tmp_path):
    (tmp_path / "huge.ply").write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                       "property float y\nproperty float z\n"
                                       "element face 30000000\nproperty list uchar int "
                                       "vertex_indices\nend_header\n0 0 0\n")
    with pytest.raises(SceneError, match=r"huge\.ply: declares 30,000,000 triangles, more than "
                                         r"the limit of 20,000,000"):
        load_mesh_file(tmp_path / "huge.ply")


def test_parts_from_in_memory_trimesh_scene():
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.icosphere(), node_name="a",
                       transform=trimesh.transformations.translation_matrix([0, 0, 4]))
    (part,) = parts_from_trimesh(scene)
    assert part.transform[2, 3] == 4 and part.material.albedo == (0.5, 0.5, 0.5)


# --------------------------------------------------------------------------- scene objects


def test_mesh_instance_transform_and_materials():
    red = Material(albedo=(1, 0, 0))
    parts = [Part(primitive("box"), red), Part(primitive("sphere"), Material())]
    inst = MeshInstance(parts, name="pair")
    assert inst.part_materials() == [parts[0].material, parts[1].material]
    skin = Material(kind="skin")
    inst.material = skin
    assert inst.part_materials() == [skin, skin]
    v = inst.version
    inst.transform = transform_matrix((1, 2, 3))
    assert inst.version > v and inst.transform[0, 3] == 1 and not inst.transform.flags.writeable
    with pytest.raises(SceneError, match=r"MeshInstance\.transform: .*singular"):
        inst.transform = np.diag([1.0, 0.0, 1.0, 1.0])
    bad = np.eye(4)
    bad[1, 2] = np.nan
    with pytest.raises(SceneError, match=r"MeshInstance\.transform\[1\]\[2\]: .*got NaN"):
        inst.transform = bad
    with pytest.raises(AttributeError):
        inst.parts = []


def test_scene_add_remove_and_structure_version(obj_file, monkeypatch):
    scene = Scene(ambient=(0.02,) * 3)
    s0 = scene.structure_version
    sphere = scene.add_mesh(primitive("sphere"), transform=transform_matrix((0, 1, 0)))
    from_mesh = scene.add_mesh(trimesh.creation.box(), material=Material(kind="skin"))
    monkeypatch.chdir(obj_file.parent.parent)
    from_path = scene.add_mesh("models/crate.obj", dynamic=True)
    light = scene.add_light(PointLight(position=(0, 3, 0), radius=8))
    assert scene.structure_version > s0
    assert scene.meshes == (sphere, from_mesh, from_path) and scene.lights == (light,)
    assert (sphere.name, from_path.name, from_path.dynamic) == ("sphere", "crate", True)
    assert from_mesh.part_materials()[0].kind == "skin"
    s1 = scene.structure_version
    scene.remove(from_mesh)
    scene.remove(light)
    assert scene.structure_version > s1 and scene.meshes == (sphere, from_path) and not scene.lights
    with pytest.raises(SceneError, match="not in this scene"):
        scene.remove(light)
    with pytest.raises(SceneError, match="add_mesh: expected a Geometry"):
        scene.add_mesh(42)
    with pytest.raises(SceneError, match="add_light: expected a PointLight or EllipsoidLight"):
        scene.add_light(Material())
    with pytest.raises(AttributeError):
        scene.meshes.append(sphere)


def test_scene_bounds_and_auto_framing():
    scene = Scene()
    assert scene.bounds() is None and scene.camera is None
    assert scene.frame_camera().position == (0.0, 2.0, 6.0)
    scene.add_mesh(primitive("box", extents=[2, 2, 2]), transform=transform_matrix((10, 0, 0)))
    scene.add_mesh(primitive("sphere", radius=1), transform=transform_matrix((0, 5, 0), scale=2))
    np.testing.assert_allclose(scene.bounds(), [[-2, -1, -2], [11, 7, 2]])
    cam = scene.frame_camera()
    assert cam.fov_y == 50 and cam.position[1] > cam.target[1] and cam.position[2] > 0
    lo, hi = scene.bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    for corner in corners:
        p = ndc(cam, corner)
        assert np.all(np.abs(p) <= 1), p  # every corner inside the frustum


def test_scene_fields_are_validated():
    with pytest.raises(SceneError, match=r"Scene\.ambient\[0\]: expected a finite number >= 0"):
        Scene(ambient=(-1, 0, 0))
    with pytest.raises(SceneError, match=r"Scene\.camera: expected a Camera or None"):
        Scene(camera="front")
    with pytest.raises(SettingsError):
        Scene(settings={"no.such.setting": 1})
    assert Scene(settings={"specular": "rgb"}).settings == {"specular": "rgb"}


# --------------------------------------------------------------------------- scene files

# The example scene of docs/scene-format.md, with a model file in place of a box.
FORMAT_EXAMPLE = {
    "rawk_scene": 1,
    "camera": {"position": [0, 2, 6], "target": [0, 1, 0], "fov_y": 50, "near": 0.05, "far": 100},
    "ambient": [0.02, 0.02, 0.02],
    "materials": {"floor": {"albedo": [0.5, 0.5, 0.5], "specular": 0.2, "specular_power": 32},
                  "skin": {"albedo": [0.8, 0.6, 0.5], "specular": 0.3, "specular_power": 40,
                           "kind": "skin"}},
    "meshes": [{"primitive": "plane", "size": [20, 20], "material": "floor"},
               {"primitive": "sphere", "radius": 0.5, "material": "skin",
                "transform": {"translation": [0, 1, 0], "rotation": [0, 0, 0], "scale": 1}},
               {"path": "models/crate.obj", "material": "floor", "dynamic": True}],
    "lights": [{"type": "point", "position": [0, 3, 0], "color": [1, 1, 1], "intensity": 2,
                "radius": 8},
               {"type": "ellipsoid", "position": [2, 1, 0], "radii": [4, 1, 1],
                "rotation": [0, 30, 0], "color": [1, 0.5, 0.2], "intensity": 3,
                "shadows": True}],
}


def test_format_example_loads(tmp_path, obj_file, monkeypatch):
    path = write_scene(tmp_path / "scene.json", FORMAT_EXAMPLE)
    monkeypatch.chdir("/")  # mesh paths are relative to the scene file, not the cwd
    scene = Scene.load(path)
    assert scene.camera.position == (0, 2, 6) and scene.camera.up == (0, 1, 0)
    assert scene.ambient == (0.02,) * 3 and scene.background == (0, 0, 0)
    plane, sphere, crate = scene.meshes
    floor = plane.material
    assert floor is crate.material and floor.name == "floor" and floor.specular_power == 32
    assert sphere.material.kind == "skin" and sphere.transform[1, 3] == 1
    assert crate.dynamic and not plane.dynamic and crate.name == "crate"
    assert plane.parts[0].geometry.bounds.tolist() == [[-10, 0, -10], [10, 0, 10]]
    point, ellipsoid = scene.lights
    assert isinstance(point, PointLight) and point.radii == (8, 8, 8) and not point.shadows
    assert isinstance(ellipsoid, EllipsoidLight) and ellipsoid.shadows
    assert ellipsoid.rotation == (0, 30, 0) and ellipsoid.color == (1, 0.5, 0.2)


def test_scene_file_defaults(tmp_path):
    scene = Scene.load(write_scene(tmp_path / "s.json", scene_with(
        camera={"position": [0, 0, 3], "target": [0, 0, 0]},
        materials={"m": {}},
        meshes=[{"primitive": "box", "material": "m"}, {"primitive": "sphere"}],
        lights=[{"type": "point", "position": [0, 1, 0]},
                {"type": "ellipsoid", "position": [0, 1, 0]}])))
    cam = scene.camera
    assert (cam.up, cam.fov_y, cam.near, cam.far) == ((0, 1, 0), 50, 0.05, 100)
    assert (scene.ambient, scene.background, scene.settings) == ((0, 0, 0), (0, 0, 0), {})
    m = scene.meshes[0].material
    assert (m.specular, m.specular_power, m.kind, m.opacity) == (0, 16, "opaque", 1)
    assert scene.meshes[1].material is None  # keeps its own (grey) material
    assert scene.meshes[1].part_materials()[0].albedo == (0.5, 0.5, 0.5)
    for light in scene.lights:
        assert (light.intensity, light.shadows, light.color) == (1, False, (1, 1, 1))
    assert Scene.load(write_scene(tmp_path / "t.json", scene_with())).camera is None


def test_scene_file_matrix_is_row_major_and_inline_material(tmp_path):
    rows = [[1, 0, 0, 5], [0, 1, 0, 6], [0, 0, 1, 7], [0, 0, 0, 1]]
    scene = Scene.from_dict(scene_with(meshes=[{
        "primitive": "box", "transform": {"matrix": rows},
        "material": {"albedo": [0.9, 0.1, 0.1], "kind": "transparent", "opacity": 0.5}}]),
        base_dir=tmp_path)
    inst = scene.meshes[0]
    np.testing.assert_array_equal(inst.transform, rows)
    assert (inst.transform @ [0, 0, 0, 1])[:3].tolist() == [5, 6, 7]  # last column moves
    assert (inst.material.kind, inst.material.opacity) == ("transparent", 0.5)


def test_scene_file_settings_and_texture(tmp_path, texture_image):
    texture_image.save(tmp_path / "t.png")
    scene = Scene.from_dict(scene_with(settings={"specular": "rgb"},
                                       materials={"m": {"texture": "t.png"}},
                                       meshes=[{"primitive": "box", "material": "m"}]), tmp_path)
    assert scene.settings == {"specular": "rgb"}
    texture = scene.meshes[0].material.texture
    assert texture.shape == (4, 8, 4) and (texture[..., :3] == np.asarray(texture_image)).all()
    with pytest.raises(SceneError) as info:
        Scene.from_dict(scene_with(settings={"specular": "fancy"}), tmp_path, source="x.json")
    assert isinstance(info.value, SettingsError)
    assert str(info.value).startswith("x.json: $.settings")


def box(**entry):
    return scene_with(meshes=[{"primitive": "box", **entry}])


def light(**entry):
    return scene_with(lights=[{"position": [0, 0, 0], **entry}])


IDENTITY = np.eye(4).tolist()


@pytest.mark.parametrize("doc, expected", [
    ('{"rawk_scene": 1,\n  "meshes": [}', "line 2 column 14: invalid JSON"),
    ("[1, 2]", "$: expected an object, got [1, 2]"),
    ({"meshes": []}, "$: missing required key 'rawk_scene'"),
    (scene_with(rawk_scene=2), "$.rawk_scene: expected 1 (the scene format version), got 2"),
    (scene_with(lihgts=[]), "$.lihgts: unknown key (did you mean 'lights'?); expected one of"),
    (scene_with(meshes={}), "$.meshes: expected a list, got {}"),
    (scene_with(ambient=[0, 0]), "$.ambient: expected a list of 3 numbers"),
    (scene_with(background=[0, 0, -1]), "$.background[2]: expected a finite number >= 0, got -1"),
    ('{"rawk_scene": 1, "ambient": [0, NaN, 0]}',
     "$.ambient[1]: expected a finite number, got NaN"),
    ('{"rawk_scene": 1, "ambient": [0, 0, 1e999]}',
     "$.ambient[2]: expected a finite number, got Infinity"),
    ('{"rawk_scene": 1, "ambient": [0,0,0], "ambient": [1,1,1]}', "$.ambient: duplicate key"),
    (scene_with(camera={"position": [0, 0, 1]}), "$.camera: missing required key 'target'"),
    (scene_with(camera={"position": [0, 0, 1], "target": [0, 0, 0], "fov": 40}),
     "$.camera.fov: unknown key (did you mean 'fov_y'?)"),
    (scene_with(camera={"position": [0, 0, 1], "target": [0, 0, 0], "near": 0}),
     "$.camera.near: expected a finite number > 0, got 0"),
    (scene_with(materials={"m": {"albedo": "red"}}),
     '$.materials.m.albedo: expected a list of 3 numbers (a finite number >= 0 each), got "red"'),
    (scene_with(materials={"my m": {"kind": "glass"}}), '$.materials["my m"].kind: expected one of'),
    (scene_with(materials={"m": {"texture": "none.png"}}),
     "$.materials.m.texture: expected an image file, found no file 'none.png'"),
    (scene_with(meshes=[{}]), "$.meshes[0]: expected exactly one of 'primitive' or 'path'"),
    (scene_with(meshes=[{"primitive": "cube"}]),
     "$.meshes[0].primitive: expected one of 'plane', 'box', 'sphere', 'cylinder', 'capsule', "
     'got "cube"'),
    (scene_with(meshes=[{"primitive": "box"}, {"primitive": "sphere", "radius": -0.5}]),
     "$.meshes[1].radius: expected a number in (0, 3.40282e+38], got -0.5"),
    (scene_with(meshes=[{"primitive": "plane", "size": [1, 0]}]),
     "$.meshes[0].size[1]: expected a number in (0, 3.40282e+38], got 0"),
    (scene_with(meshes=[{"primitive": "sphere", "extents": [1, 1, 1]}]),
     "$.meshes[0].extents: unknown key for a sphere ('extents' is a parameter of box); "
     "expected one of 'radius', 'segments'"),
    ({**box(material="flor"), "materials": {"floor": {}}},
     "$.meshes[0].material: expected the name of a material in $.materials ('floor'), "
     "got \"flor\" (did you mean 'floor'?)"),
    (box(material=3), "$.meshes[0].material: expected a material name or a material object, got 3"),
    (box(dynamic="yes"), '$.meshes[0].dynamic: expected true or false, got "yes"'),
    (box(transform={"scale": -0.0}), "$.meshes[0].transform.scale: expected a non-zero scale"),
    (box(transform={"rotation": [0, "90", 0]}),
     '$.meshes[0].transform.rotation[1]: expected a finite number, got "90"'),
    (box(transform={"matrix": IDENTITY[:3]}),
     "$.meshes[0].transform.matrix: expected an invertible affine 4x4 matrix"),
    (box(transform={"matrix": IDENTITY[:3] + [[0, 0, 0, True]]}),
     "$.meshes[0].transform.matrix[3][3]: expected a finite number, got true"),
    (box(transform={"matrix": IDENTITY, "scale": 2}),
     "$.meshes[0].transform: expected either 'matrix' or 'translation'/'rotation'/'scale', "
     "got both"),
    (scene_with(meshes=[{"path": "models/missing.glb"}]),
     "$.meshes[0].path: models/missing.glb: no such mesh file"),
    (scene_with(meshes=[{"path": "model.3ds"}]),
     "$.meshes[0].path: model.3ds: unsupported mesh format '.3ds'"),
    (scene_with(lights=[{"position": [0, 0, 0]}]), "$.lights[0]: missing required key 'type'"),
    (light(type="area"), "$.lights[0].type: expected one of 'point', 'ellipsoid', 'spot', "
                         "'directional', got \"area\""),
    (scene_with(lights=[{"type": "point"}]), "$.lights[0]: missing required key 'position'"),
    (light(type="point", radii=[1, 1, 1]), "$.lights[0].radii: unknown key (did you mean 'radius'?)"),
    (scene_with(lights=[{"type": "point", "position": [0, 0, 0]},
                        {"type": "ellipsoid", "position": [0, 0, 0], "radii": [1, 1, 0]}]),
     "$.lights[1].radii[2]: expected a finite number > 0, got 0"),
    (light(type="point", intensity=-1), "$.lights[0].intensity: expected a finite number >= 0, got -1"),
    (scene_with(settings={"specular": "fancy"}), "$.settings"),
])

def test_scene_file_errors(tmp_path, doc, expected):
    message = load_error(tmp_path, doc)
    assert message.startswith(f"scene.json: {expected}"), message


def test_scene_file_read_errors(tmp_path):
    with pytest.raises(SceneError, match=r"none\.json: no such scene file"):
        Scene.load(tmp_path / "none.json")
    (tmp_path / "bin.json").write_bytes(b'{"rawk_scene": 1, "x": "\xff"}')
    with pytest.raises(SceneError, match=r"bin\.json: expected UTF-8 JSON text"):
        Scene.load(tmp_path / "bin.json")
    with pytest.raises(SceneError, match=r"deep\.json: invalid JSON: nested too deeply"):
        Scene.load(write_scene(tmp_path / "deep.json", "[" * 100000 + "]" * 100000))


def test_mesh_file_errors_inside_a_scene_name_both_files(tmp_path):
    (tmp_path / "old.gltf").write_text(json.dumps({"asset": {"version": "1.0"}}))
    message = load_error(tmp_path, scene_with(meshes=[{"path": "old.gltf"}]))
    assert message.startswith("scene.json: $.meshes[0].path: ")
    assert "old.gltf: is glTF 1.0; only glTF 2.0 is supported" in message
