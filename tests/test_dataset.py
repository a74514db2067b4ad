"""Dataset jobs end to end: colour, depth (PNG mm), normals and instance masks with
intrinsics from K, the same bits from one process, two workers and Ray, and K and poses in
every manifest line; rawk render's dataset flags and --meta."""
from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from PIL import Image

import rawk
from rawk.batch import MANIFEST, render_many
from rawk.cli import main
from rawk.outputs import depth_png

W, H, N = 32, 24, 12
K = [[30.0, 0.0, 14.2], [0.0, 26.0, 12.9], [0.0, 0.0, 1.0]]

SCENE = {
    "rawk_scene": 1,
    "settings": {"shadow.path": "gs", "shadow.resolution": 64},
    "camera": {"position": [0, 2, 5], "target": [0, 0.5, 0]},
    "meshes": [
        {"primitive": "plane", "size": [8, 8], "id": 10, "label": "floor"},
        {"primitive": "sphere", "radius": 0.7, "id": 3, "label": "ball",
         "transform": {"translation": [-0.6, 0.7, 0]}, "material": {"albedo": [0.8, 0.2, 0.1]}},
        {"primitive": "box", "id": 4, "label": "crate", "transform": {"translation": [0.8, 0.5, 0.2],
                                                                       "rotation": [0, 30, 0]}},
    ],
    "lights": [{"type": "point", "position": [1, 3, 2], "radius": 8, "shadows": True}],
}


def pose(i: int) -> list[list[float]]:
    """An OpenCV camera-to-world pose on a circle, looking at (0, 0.5, 0)."""
    a = 2 * math.pi * i / N
    eye = np.array([4 * math.sin(a), 2.0, 4 * math.cos(a)])
    z = np.array([0, 0.5, 0]) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, -1, 0])
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(z, x), z, eye
    return m.tolist()


def jobs() -> list[dict]:
    return [{"scene": SCENE, "out": f"c{i:03d}.png", "depth": f"d{i:03d}.png",
             "normal": f"n{i:03d}.npy", "instance": f"i{i:03d}.png",
             "camera": {"K": K, "cam_to_world": pose(i), "convention": "opencv",
                        "near": 0.1, "far": 30}} for i in range(N)]


def files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != MANIFEST}


@pytest.fixture(scope="module")
def jobs_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("jobs") / "jobs.jsonl"
    path.write_text("".join(json.dumps(j) + "\n" for j in jobs()))
    return str(path)


@pytest.fixture(scope="module")
def one_process(jobs_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("one")
    results = list(render_many(jobs_file, out, width=W, height=H))
    assert len(results) == N
    return out


def test_one_process_writes_a_dataset(one_process):
    got = files(one_process)
    assert len(got) == 4 * N
    entries = [json.loads(line) for line in (one_process / MANIFEST).read_text().splitlines()]
    assert len(entries) == N
    for e in entries:
        i = int(e["outputs"]["out"][1:4])
        cam = e["camera"]
        assert cam["K"] == K and (cam["width"], cam["height"]) == (W, H)
        assert (cam["near"], cam["far"], cam["projection"]) == (0.1, 30, "perspective")
        np.testing.assert_allclose(cam["cam_to_world"]["opencv"], pose(i), atol=1e-9)
        np.testing.assert_allclose(np.array(cam["world_to_cam"]["opengl"])
                                   @ np.array(cam["cam_to_world"]["opengl"]), np.eye(4), atol=1e-9)
        assert [m["id"] for m in e["instances"]] == [10, 3, 4]
        assert e["labels"] == {"": 0, "ball": 1, "crate": 2, "floor": 3}
        assert e["depth_png_scale"] == 1000.0 and e["egl_device"]["matched_by"] == "default"
    ids = np.asarray(Image.open(io.BytesIO(got["i000.png"]))).astype(np.uint16).view(np.int16)
    assert set(np.unique(ids)) == {-1, 3, 4, 10}
    normals = np.load(io.BytesIO(got["n000.npy"]))
    hit = ids >= 0
    np.testing.assert_allclose(np.linalg.norm(normals[hit], axis=-1), 1.0, atol=1e-5)
    assert (normals[~hit] == 0).all()
    depth = np.asarray(Image.open(io.BytesIO(got["d000.png"])))
    assert ((depth > 0) == hit).all() and depth.dtype == np.uint16


def test_two_workers_write_the_same_bits(jobs_file, one_process, tmp_path):
    list(render_many(jobs_file, tmp_path, workers=2, width=W, height=H))
    assert files(tmp_path) == files(one_process)
    workers = {json.loads(line)["worker"] for line in (tmp_path / MANIFEST).read_text().splitlines()}
    assert len(workers) == 2


def test_ray_writes_the_same_bits(jobs_file, one_process, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'rawk-render[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        list(render_many(jobs_file, tmp_path, ray=True, width=W, height=H))
    finally:
        ray.shutdown()
    assert files(tmp_path) == files(one_process)


def test_render_writes_every_output_and_the_meta(tmp_path):
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({**SCENE, "camera": {"K": K, "cam_to_world": pose(2)}}))
    out = {name: tmp_path / f"{name}.{ext}" for name, ext in
           (("depth", "npy"), ("normal", "npy"), ("albedo", "npy"), ("instance", "npy"),
            ("semantic", "png"))}
    args = ["render", str(scene), "-o", str(tmp_path / "c.png"), "--width", str(W),
            "--height", str(H), "--meta", str(tmp_path / "frame.json")]
    for name, path in out.items():
        args += [f"--{name}", str(path)]
    assert main(args) == 0
    depth_mm = tmp_path / "depth.png"
    assert main(args[:8] + ["--depth", str(depth_mm)]) == 0
    meta = json.loads((tmp_path / "frame.json").read_text())
    assert meta["camera"]["K"] == K and meta["labels"]["ball"] == 1
    np.testing.assert_allclose(meta["camera"]["cam_to_world"]["opencv"], pose(2), atol=1e-9)
    depth = np.load(out["depth"])
    np.testing.assert_array_equal(np.asarray(Image.open(depth_mm)), depth_png(depth))
    instance, albedo = np.load(out["instance"]), np.load(out["albedo"])
    semantic = np.asarray(Image.open(out["semantic"])).astype(np.uint16).view(np.int16)
    by_id = {m["id"]: meta["labels"][m["label"]] for m in meta["instances"]}
    np.testing.assert_array_equal(semantic, np.vectorize(lambda i: by_id.get(int(i), -1))(instance))
    np.testing.assert_allclose(albedo[instance == 3], np.broadcast_to((0.8, 0.2, 0.1), albedo[instance == 3].shape), atol=1e-3)
    assert main(args[:8] + ["--normal", str(tmp_path / "n.png")]) == 1


@pytest.mark.parametrize("camera, expected", [
    ({"K": [[30, 2, 14], [0, 26, 12], [0, 0, 1]]}, "camera.K[0][1]: expected 0 (skew is not supported)"),
    ({"cam_to_world": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]}, "camera.cam_to_world: expected an invertible affine 4x4"),
    ({"cam_to_world": np.eye(4).tolist(), "position": [0, 1, 2]}, "camera.position: expected either 'cam_to_world'"),
    ({"projection": "fisheye"}, "camera.projection: expected one of 'perspective', 'orthographic'"),
    ({"fx": 30}, "camera.fx: unknown camera field"),
])
def test_invalid_job_cameras_name_the_line_and_key(tmp_path, camera, expected):
    path = tmp_path / "jobs.jsonl"
    path.write_text(json.dumps({"scene": SCENE, "out": "a.png", "camera": camera}) + "\n")
    with pytest.raises(rawk.SceneError) as e:
        render_many(str(path), tmp_path / "out")
    assert f"{path}:1: {expected}" in str(e.value)


def test_job_cameras_in_opengl_axes_and_orthographic(tmp_path):
    """The same pose given in OpenGL axes renders the same bits; an orthographic job over
    the scene's perspective camera records its projection and no K."""
    gl = (np.array(pose(1)) @ np.diag([1.0, -1.0, -1.0, 1.0])).tolist()
    lines = [{"scene": SCENE, "depth": "cv.npy", "camera": {"K": K, "cam_to_world": pose(1)}},
             {"scene": SCENE, "depth": "gl.npy", "camera": {"K": K, "cam_to_world": gl,
                                                            "convention": "opengl"}},
             {"scene": SCENE, "depth": "ortho.npy", "camera": {"projection": "orthographic",
                                                               "view_height": 4}}]
    results = list(render_many(lines, tmp_path, width=W, height=H))
    np.testing.assert_array_equal(np.load(tmp_path / "cv.npy"), np.load(tmp_path / "gl.npy"))
    ortho = results[2].meta["camera"]
    assert ortho["projection"] == "orthographic" and ortho["K"] is None and ortho["view_height"] == 4
