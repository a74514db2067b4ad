"""glTF cameras and KHR_lights_punctual lights (rawk.gltf_extras) and how Scene.for_model
uses them: the file's first camera, the file's lights instead of the auto light rig."""
from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import pixel_rays, plane_hits

import rawk
from rawk.errors import SceneError
from rawk.gltf_extras import model_cameras, model_lights

MODELS = Path("/usr/share/assimp/models")
CAMERAS = MODELS / "glTF2/cameras/Cameras.gltf"
EXACT = {"light_buffer": "rgba32f", "specular": "rgb", "aa": "none", "bloom.strength": 0.0}

# Local −z turned straight down (−90° about x): the quaternion (x, y, z, w).
DOWN = [-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]
# A column-major matrix turning local −z to world −x (90° about y), moved to (0, 5, 0).
SUN_MATRIX = [0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 1.0]


def quad_gltf(path: Path, lights: list[dict], light_nodes: list[dict],
              cameras: list[dict] = (), camera_nodes: list[dict] = ()) -> Path:
    """A glTF file: an 8 × 8 floor quad at y = 0 (facing +y) and the given lights and
    cameras; ``light_nodes`` and ``camera_nodes`` are root nodes of the scene."""
    positions = np.array([[-4, 0, -4], [-4, 0, 4], [4, 0, 4], [4, 0, -4]], np.float32)
    normals = np.tile(np.array([0, 1, 0], np.float32), (4, 1))
    indices = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    blob = positions.tobytes() + normals.tobytes() + indices.tobytes()
    tree = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"] if lights else [],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 96, "byteLength": 12}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [-4, 0, -4], "max": [4, 0, 4]},
                      {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
                      {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
        "nodes": [{"mesh": 0}, *light_nodes, *camera_nodes],
        "scenes": [{"nodes": list(range(1 + len(light_nodes) + len(camera_nodes)))}],
        "scene": 0,
    }
    if lights:
        tree["extensions"] = {"KHR_lights_punctual": {"lights": lights}}
    if cameras:
        tree["cameras"] = list(cameras)
    path.write_text(json.dumps(tree))
    return path


def light_node(index: int, **node) -> dict:
    return {**node, "extensions": {"KHR_lights_punctual": {"light": index}}}


THREE_LIGHTS = [
    {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 3.0, "range": 7.0},
    {"type": "spot", "color": [0.2, 0.4, 1.0], "intensity": 2.0,
     "spot": {"outerConeAngle": 0.3}},
    {"type": "directional", "intensity": 0.5},
]
# The spot hangs from a parent node: its world position is (0, 1, 0) + (0, 2, 0).
THREE_NODES = [
    light_node(0, translation=[1.0, 2.0, 3.0]),
    {"translation": [0.0, 1.0, 0.0],
     "children": [4]},
    light_node(2, matrix=SUN_MATRIX),
]


def three_lights(tmp_path: Path) -> Path:
    path = quad_gltf(tmp_path / "lights.gltf", THREE_LIGHTS, THREE_NODES)
    tree = json.loads(path.read_text())
    tree["nodes"].append(light_node(1, translation=[0.0, 2.0, 0.0], rotation=DOWN))  # node 4
    path.write_text(json.dumps(tree))
    return path


def test_cameras_gltf_yields_its_two_cameras():
    if not CAMERAS.is_file():
        pytest.skip(f"{CAMERAS} not found: install Debian's assimp-testmodels (CI does)")
    tree = json.loads(CAMERAS.read_text())
    specs = tree["cameras"]
    nodes = [n for n in tree["nodes"] if "camera" in n]
    assert len(specs) == 2 and len(nodes) == 2          # read by hand from its JSON
    cams = model_cameras(CAMERAS)
    assert [c.projection for c in cams] == ["perspective", "orthographic"]
    assert cams[0].fov_y == pytest.approx(math.degrees(specs[0]["perspective"]["yfov"]))
    assert cams[0].near == specs[0]["perspective"]["znear"]
    assert cams[0].far == specs[0]["perspective"]["zfar"]
    assert cams[1].view_height == pytest.approx(2.0 * specs[1]["orthographic"]["ymag"])
    for cam, node in zip(cams, nodes):
        # No rotation on the camera nodes: at their translation, looking down −z, y up.
        np.testing.assert_allclose(cam.position, node["translation"])
        np.testing.assert_allclose(np.subtract(cam.target, cam.position), (0, 0, -1))
        np.testing.assert_allclose(cam.up, (0, 1, 0))
    scene = rawk.Scene.for_model(CAMERAS)
    assert scene.camera is not None and scene.camera.fov_y == cams[0].fov_y
    np.testing.assert_allclose(scene.camera.position, cams[0].position)


def test_a_generated_file_yields_its_point_spot_and_directional_lights(tmp_path):
    bounds = np.array([[-4.0, 0.0, -4.0], [4.0, 0.0, 4.0]])
    point, spot, sun = model_lights(three_lights(tmp_path), bounds)
    assert isinstance(point, rawk.PointLight)
    np.testing.assert_allclose(point.position, (1, 2, 3), atol=1e-12)
    assert point.color == (1.0, 0.5, 0.25) and point.intensity == 3.0 and point.radius == 7.0

    assert isinstance(spot, rawk.SpotLight)
    np.testing.assert_allclose(spot.position, (0, 3, 0), atol=1e-12)
    np.testing.assert_allclose(spot.direction, (0, -1, 0), atol=1e-12)
    assert spot.outer_angle == pytest.approx(math.degrees(0.3))
    assert spot.inner_angle == 0.01                     # glTF's default 0, clamped
    assert spot.color == (0.2, 0.4, 1.0) and spot.intensity == 2.0
    # No range: the distance to the bounds' centre plus twice its sphere's radius.
    assert spot.radius == pytest.approx(3.0 + 2.0 * math.sqrt(128.0) / 2.0)

    assert isinstance(sun, rawk.DirectionalLight)
    np.testing.assert_allclose(sun.direction, (-1, 0, 0), atol=1e-12)
    assert sun.color == (1.0, 1.0, 1.0) and sun.intensity == 0.5


def test_cone_angles_are_clamped_into_rawks_domain(tmp_path):
    lights = [{"type": "spot", "spot": {"innerConeAngle": 0.0, "outerConeAngle": math.pi / 2}},
              {"type": "spot"}]
    path = quad_gltf(tmp_path / "wide.gltf", lights,
                     [light_node(0, translation=[0, 1, 0]), light_node(1)])
    wide, default = model_lights(path)
    assert (wide.inner_angle, wide.outer_angle) == (0.01, 89.9)
    assert default.outer_angle == pytest.approx(45.0) and default.inner_angle == 0.01
    assert default.radius == 10.0                       # no range and no bounds


def test_a_model_with_lights_gets_no_rig_and_one_without_keeps_it(tmp_path):
    scene = rawk.Scene.for_model(three_lights(tmp_path))
    assert [type(light).__name__ for light in scene.lights] == \
        ["PointLight", "SpotLight", "DirectionalLight"]
    plain = rawk.Scene.for_model(quad_gltf(tmp_path / "plain.gltf", [], []))
    assert len(plain.lights) == 3 and all(isinstance(x, rawk.PointLight) for x in plain.lights)
    assert model_lights(tmp_path / "plain.gltf") == [] and model_cameras(tmp_path / "p.obj") == []


def test_invalid_light_references_are_scene_errors(tmp_path):
    path = quad_gltf(tmp_path / "bad.gltf", [{"type": "spot"}], [light_node(3)])
    with pytest.raises(SceneError, match="light 3 is invalid"):
        model_lights(path)


def test_the_files_spot_lights_the_floor_only_inside_its_cone(tmp_path, render):
    """The floor under the file's spot, seen from the file's camera straight above."""
    camera = {"type": "perspective", "perspective": {"yfov": math.radians(60.0), "znear": 0.1}}
    path = quad_gltf(tmp_path / "spot.gltf", [THREE_LIGHTS[1]],
                     [light_node(0, translation=[0.0, 3.0, 0.0], rotation=DOWN)],
                     [camera], [{"camera": 0, "translation": [0.0, 8.0, 0.0], "rotation": DOWN}])
    scene = rawk.Scene.for_model(path, ambient=(0.0, 0.0, 0.0))
    assert len(scene.lights) == 1
    cam = scene.camera
    assert cam.fov_y == pytest.approx(60.0) and cam.far > 8.0     # zfar left out: past the floor
    w = h = 48
    frame = render(scene, w, h, **EXACT)
    hits, _ = plane_hits(cam.position, pixel_rays(cam.position, cam.target, cam.up, cam.fov_y,
                                                   w, h))
    r = np.hypot(hits[..., 0], hits[..., 2])                  # from the cone's axis on the floor
    cone = 3.0 * math.tan(0.3)
    inside, outside = r < 0.8 * cone, (r > 1.05 * cone) & (np.abs(hits[..., 0]) < 3.9) & \
        (np.abs(hits[..., 2]) < 3.9)
    assert inside.sum() > 20 and outside.sum() > 500
    assert frame.hdr[inside].min() > 0.0 and frame.hdr[outside].max() == 0.0
