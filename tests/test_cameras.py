"""Cameras from intrinsics K and a pose (OpenCV and OpenGL conventions) and orthographic
cameras, checked against closed forms computed here, and the reference against the GPU."""
from __future__ import annotations

import json

import numpy as np
import pytest

import rawk
from rawk.meshes import primitive
from rawk.reference import render_reference
from rawk.scene import Camera, FieldError, Material, Scene, transform_matrix

W, H = 64, 48
# fx != fy and a principal point well off the centre ((W-1)/2, (H-1)/2) = (31.5, 23.5).
K = np.array([[70.0, 0.0, 25.3], [0.0, 55.0, 30.7], [0.0, 0.0, 1.0]])
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def look(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """An OpenCV camera-to-world pose (x right, y down, z forward) looking from eye at target."""
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, -up)         # image x is right of the view with y down
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


def plane_scene(camera, transform) -> Scene:
    scene = Scene(camera=camera)
    scene.add_mesh(primitive("plane", size=[200, 200]), material=Material(), transform=transform)
    return scene


def cv_plane_depth(K, c2w_cv, transform, u, v):
    """OpenCV: pixel (u, v) back-projects along ((u - cx) / fx, (v - cy) / fy, 1); the depth
    z where that ray meets the plane y = 0 moved by ``transform``."""
    n, p0 = transform[:3, 1], transform[:3, 3]
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    world_d = d @ c2w_cv[:3, :3].T
    return (n @ (p0 - c2w_cv[:3, 3])) / (world_d @ n)


def shift_rows(depth, expected_at):
    """Per pixel hit: the closed form's gradient (d/du, d/dv) and depth - closed form."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    z = expected_at(u, v)
    gu = (expected_at(u + 0.5, v) - expected_at(u - 0.5, v))
    gv = (expected_at(u, v + 0.5) - expected_at(u, v - 0.5))
    # Away from the horizon (the plane's edge and the far plane).
    ok = np.isfinite(depth) & (z > 0) & (z < 20)
    assert ok.mean() > 0.5
    return np.stack([gu[ok], gv[ok]], 1), (depth - z)[ok]


def pixel_shift(renders):
    """The (du, dv) shift that best explains depth - closed form over every pixel of every
    (depth, closed form) render (least squares by the gradient: planes of different slopes
    pin both axes), and the largest per-pixel error in pixels along the gradient."""
    a, err = (np.concatenate(x) for x in zip(*(shift_rows(d, f) for d, f in renders)))
    shift = np.linalg.lstsq(a, err, rcond=None)[0]
    return shift, (np.abs(err) / np.linalg.norm(a, axis=1)).max()


POSES = [look((0.4, 3.0, 6.0), (0.5, 0.0, -0.3)), look((-2.0, 4.0, 3.0), (0.3, 0.0, 0.2))]
PLANES = [transform_matrix(rotation=(35, 0, 20)), transform_matrix(translation=(0, -0.5, 0),
                                                                  rotation=(-10, 30, -40))]


@pytest.mark.parametrize("convention", ["opencv", "opengl"])
def test_intrinsics_land_on_the_opencv_pixels(render, convention):
    """A tilted plane's depth at every pixel is the OpenCV formula's to 0.1 px: the shift
    that best explains the difference, over two poses and two planes, is under 0.1 px in
    both axes (fitted jointly, so no axis hides behind the other's gradient)."""
    for pose in POSES:
        renders = []
        for plane in PLANES:
            c2w = pose if convention == "opencv" else pose @ GL_TO_CV
            camera = Camera.from_intrinsics(K, c2w, convention=convention, near=0.1, far=100)
            frame = render(plane_scene(camera, plane), W, H, aa="none")
            renders.append((frame.depth, lambda u, v, plane=plane: cv_plane_depth(K, pose, plane, u, v)))
        (du, dv), worst = pixel_shift(renders)
        assert max(abs(du), abs(dv), worst) < 0.1, (du, dv, worst)


def test_a_wrong_principal_point_is_seen(render):
    """The check above can fail: K read with cx, cy swapped (or half a pixel off) shifts
    the plane by far more than 0.1 px."""
    pose = POSES[0]
    for shifted, axis in (([[70, 0, 25.8], [0, 55, 30.7], [0, 0, 1]], 0),
                          ([[70, 0, 25.3], [0, 55, 31.2], [0, 0, 1]], 1)):
        renders = []
        for plane in PLANES:
            frame = render(plane_scene(Camera.from_intrinsics(shifted, pose), plane), W, H, aa="none")
            renders.append((frame.depth, lambda u, v, plane=plane: cv_plane_depth(K, pose, plane, u, v)))
        shift, _ = pixel_shift(renders)
        assert abs(abs(shift[axis]) - 0.5) < 0.1


def test_pose_and_intrinsics_round_trip():
    pose = POSES[1]
    cam = Camera.from_intrinsics(K, pose)
    np.testing.assert_allclose(cam.cam_to_world("opencv"), pose, atol=1e-12)
    np.testing.assert_allclose(cam.cam_to_world("opengl"), pose @ GL_TO_CV, atol=1e-12)
    np.testing.assert_allclose(cam.world_to_cam() @ pose, np.eye(4), atol=1e-12)
    np.testing.assert_array_equal(cam.intrinsics(W, H), K)
    # A look-at camera's K: square pixels, the principal point at the image centre.
    k = Camera((0, 0, 5), (0, 0, 0), fov_y=90).intrinsics(W, H)
    np.testing.assert_allclose(k, [[H / 2, 0, (W - 1) / 2], [0, H / 2, (H - 1) / 2], [0, 0, 1]])


def test_look_at_k_matches_fov_rendering(render):
    """The K a look-at camera reports renders the same depth as the camera itself."""
    cam = Camera((0.5, 3, 6), (0, 0, 0), fov_y=40, near=0.1, far=100)
    k_cam = Camera.from_intrinsics(cam.intrinsics(W, H), cam.cam_to_world(), near=0.1, far=100)
    a = render(plane_scene(cam, PLANES[0]), W, H, aa="none").depth
    b = render(plane_scene(k_cam, PLANES[0]), W, H, aa="none").depth
    np.testing.assert_allclose(a, b, rtol=1e-5)


def ortho_plane_depth(cam_to_world_gl, view_height, transform, u, v):
    """Orthographic: pixel (u, v)'s ray starts at the camera plane point (x, y) and runs
    along the view axis; x spans view_height * W / H, y view_height, top row y > 0."""
    x = ((u + 0.5) / W * 2 - 1) * view_height * W / H / 2
    y = (1 - (v + 0.5) / H * 2) * view_height / 2
    o = cam_to_world_gl[:3, 3] + np.stack([x, y], -1) @ cam_to_world_gl[:3, :2].T
    f = -cam_to_world_gl[:3, 2]
    n, p0 = transform[:3, 1], transform[:3, 3]
    return ((p0 - o) @ n) / (f @ n)


@pytest.mark.parametrize("placed", ["look_at", "pose"])
def test_orthographic_depth_is_the_closed_form(render, placed):
    pose = POSES[0]
    if placed == "pose":
        cam = Camera.orthographic(3.0, cam_to_world=pose, near=0.1, far=100)
    else:
        gl = pose @ GL_TO_CV
        cam = Camera.orthographic(3.0, position=gl[:3, 3], target=gl[:3, 3] - gl[:3, 2],
                                  up=gl[:3, 1], near=0.1, far=100)
    renders = [(render(plane_scene(cam, plane), W, H, aa="none").depth,
                lambda u, v, plane=plane: ortho_plane_depth(pose @ GL_TO_CV, 3.0, plane, u, v))
               for plane in PLANES]
    (du, dv), worst = pixel_shift(renders)
    assert max(abs(du), abs(dv), worst) < 0.1, (du, dv, worst)


def test_orthographic_sizes_do_not_change_with_distance(render):
    """Two equal spheres, one 4x as far as the other: the same pixel count orthographically
    (and the count a disc of that radius covers), very different counts in perspective."""
    def counts(camera):
        out = []
        for z in (-1.0, -13.0):
            scene = Scene(camera=camera)
            scene.add_mesh(primitive("sphere", radius=0.6, segments=96), material=Material(),
                           transform=transform_matrix(translation=(0, 0, z)))
            out.append(np.isfinite(render(scene, W, H, aa="none").depth).sum())
        return out
    ortho = counts(Camera.orthographic(4.0, position=(0, 0, 3), target=(0, 0, 0), far=50))
    pixels_per_unit = H / 4.0
    disc = np.pi * (0.6 * pixels_per_unit) ** 2
    assert abs(ortho[0] - ortho[1]) <= 2
    assert abs(ortho[0] - disc) < 0.03 * disc
    persp = counts(Camera((0, 0, 3), (0, 0, 0), fov_y=40, far=50))
    assert persp[0] > 4 * persp[1]


def test_orthographic_keeps_parallel_lines_parallel(render):
    """Two parallel rails running away from the camera: their image separation is the same
    on every row (perspective makes them converge)."""
    def separations(camera):
        scene = Scene(camera=camera)
        for x in (-0.8, 0.8):
            scene.add_mesh(primitive("box", extents=[0.2, 0.2, 30]), material=Material(),
                           transform=transform_matrix(translation=(x, 0, -15)))
        depth = render(scene, W, H, aa="none").depth
        rows = []
        for row in depth:
            hit = np.flatnonzero(np.isfinite(row))
            if len(hit) < 2:
                continue
            left, right = hit[hit < W / 2], hit[hit >= W / 2]
            if len(left) and len(right):
                rows.append(right.mean() - left.mean())
        return np.array(rows)
    ortho = separations(Camera.orthographic(3.0, position=(0, 2, 2), target=(0, 0, -6), far=60))
    assert len(ortho) > H / 2
    assert np.ptp(ortho) <= 1.0
    persp = separations(Camera((0, 2, 2), (0, 0, -6), fov_y=60, far=60))
    assert np.ptp(persp) > 5


def new_camera(kind: str) -> Camera:
    """The first pose through intrinsics K, or as an orthographic view 5 m tall."""
    if kind == "intrinsics":
        return Camera.from_intrinsics(K, POSES[0], near=0.5, far=40)
    return Camera.orthographic(5.0, cam_to_world=POSES[0], near=0.5, far=40)


PASSES = [{}, {"light_bounds": "tiled"}, {"light_bounds": "fullscreen"}, {"light_bounds": "compute"},
          {"pipeline": "forward"}, {"shadow.path": "gs", "shadow.resolution": 256},
          {"light_bounds": "compute", "shadow.path": "gs", "shadow.resolution": 256}]


@pytest.mark.parametrize("passes", PASSES, ids=lambda p: ",".join(f"{k}={v}" for k, v in p.items()) or "default")
@pytest.mark.parametrize("kind", ["intrinsics", "orthographic"])
def test_reference_agrees_with_the_gpu(render, kind, passes):
    """Depth and radiance of a lit scene (specular on: the view vector matters) through
    both new cameras, GPU against the CPU reference, for each way the GPU lights it: the
    light boxes of the geometry shader, the tiled pass, full-screen lights, the forward
    pipeline, and a shadowed light (its normal-offset bias from the reconstructed point)."""
    scene = plane_scene(new_camera(kind), np.eye(4))
    scene.add_mesh(primitive("sphere", radius=1.0, segments=64),
                   material=Material(albedo=(0.8, 0.3, 0.2), specular=0.5, specular_power=20),
                   transform=transform_matrix(translation=(0.5, 1.0, 0)))
    shadows = "shadow.path" in passes
    scene.add_light(rawk.PointLight(position=(1, 3, 2), radius=8, intensity=2, shadows=shadows))
    # A small light off to the side: its screen box is a part of the image.
    scene.add_light(rawk.PointLight(position=(-1.5, 0.3, 1), radius=1.2, intensity=1.5))
    overrides = {k.replace(".", "__"): v for k, v in passes.items()}
    gpu = render(scene, W, H, aa="none", tonemap="linear", bloom__strength=0.0, **overrides)
    ref = render_reference(scene, W, H)
    hit = np.isfinite(ref.depth) & np.isfinite(gpu.depth)
    assert (np.isfinite(ref.depth) == np.isfinite(gpu.depth)).mean() > 0.98
    np.testing.assert_allclose(gpu.depth[hit], ref.depth[hit], rtol=1e-4)
    err = np.abs(gpu.hdr - ref.hdr)[hit]
    tolerance = 0.08 if shadows else 0.03       # ESM shadow edges against exact ray casts
    assert np.median(err) < 2e-3 and np.percentile(err, 99) < tolerance, (np.median(err), np.percentile(err, 99))


def test_scene_file_cameras(tmp_path):
    pose = POSES[0]
    spec = {"rawk_scene": 1, "camera": {"K": K.tolist(), "cam_to_world": pose.tolist(),
                                        "convention": "opencv", "near": 0.2, "far": 50}}
    cam = Scene.from_dict(spec).camera
    np.testing.assert_array_equal(cam.K, K)
    np.testing.assert_allclose(cam.cam_to_world(), pose, atol=1e-12)
    assert (cam.near, cam.far) == (0.2, 50)
    spec["camera"] = {"projection": "orthographic", "view_height": 3, "position": [0, 0, 5],
                      "target": [0, 0, 0]}
    cam = Scene.from_dict(spec).camera
    assert cam.projection == "orthographic" and cam.view_height == 3


@pytest.mark.parametrize("camera, where, expected", [
    ({"K": [[70, 1, 3], [0, 50, 3], [0, 0, 1]], "position": [0, 0, 1], "target": [0, 0, 0]},
     "$.camera.K[0][1]", "skew"),
    ({"K": [[0, 0, 3], [0, 50, 3], [0, 0, 1]], "position": [0, 0, 1], "target": [0, 0, 0]},
     "$.camera.K[0][0]", "fx > 0"),
    ({"K": [[7, 0, 3], [0, 5, 3]], "cam_to_world": np.eye(4).tolist()}, "$.camera.K", "3x3"),
    ({"cam_to_world": np.diag([2.0, 1, 1, 1]).tolist()}, "$.camera.cam_to_world", "rigid"),
    ({"cam_to_world": np.eye(4).tolist(), "convention": "blender"}, "$.camera.convention",
     "'opencv', 'opengl'"),
    ({"cam_to_world": np.eye(4).tolist(), "position": [0, 0, 1]}, "$.camera.position",
     "either 'cam_to_world'"),
    ({"convention": "opencv", "position": [0, 0, 1], "target": [0, 0, 0]},
     "$.camera.convention", "only with 'cam_to_world'"),
    ({"projection": "orthographic", "view_height": 0, "position": [0, 0, 1], "target": [0, 0, 0]},
     "$.camera.view_height", "> 0"),
    ({"projection": "orthographic", "K": K.tolist(), "position": [0, 0, 1], "target": [0, 0, 0]},
     "$.camera.K", "orthographic"),
    ({"fx": 3, "position": [0, 0, 1], "target": [0, 0, 0]}, "$.camera.fx", "unknown key"),
    ({"near": 1}, "$.camera", "missing required key 'position'"),
])
def test_scene_file_camera_errors(camera, where, expected):
    with pytest.raises(rawk.SceneError) as e:
        Scene.from_dict({"rawk_scene": 1, "camera": camera}, source="s.json")
    assert f"s.json: {where}" in str(e.value) and expected in str(e.value)


def test_python_camera_errors():
    with pytest.raises(FieldError, match="cam_to_world.*rigid"):
        Camera.from_intrinsics(K, np.diag([1.0, 1, -1, 1]))
    with pytest.raises(FieldError, match="either cam_to_world or position"):
        Camera.orthographic(2, position=(0, 0, 1), target=(0, 0, 0), cam_to_world=np.eye(4))
    with pytest.raises(FieldError, match="size"):
        Camera.from_intrinsics(K, np.eye(4)).projection_matrix(W / H)


@pytest.mark.parametrize("transparency", ["sorted", "wboit"])
@pytest.mark.parametrize("kind", ["intrinsics", "orthographic"])
def test_blended_and_skin_through_the_new_cameras(render, kind, transparency):
    """A glass pane (forward-lit: world positions and the view vector of the camera) over a
    skin sphere (screen-space scattering: pixel footprints from the projection), GPU
    against the reference."""
    scene = plane_scene(new_camera(kind), np.eye(4))
    scene.add_mesh(primitive("sphere", radius=1.0, segments=64),
                   material=Material(albedo=(0.8, 0.6, 0.5), kind="skin"),
                   transform=transform_matrix(translation=(0.5, 1.0, 0)))
    scene.add_mesh(primitive("plane", size=[1.5, 1.5]),
                   material=Material(albedo=(0.2, 0.4, 0.9), specular=1.0, specular_power=4,
                                     kind="transparent", opacity=0.8),
                   transform=transform_matrix(translation=(0.2, 1.2, 1.6), rotation=(70, 0, 10)))
    scene.add_light(rawk.PointLight(position=(1, 3, 2), radius=8, intensity=2))
    gpu = render(scene, W, H, aa="none", tonemap="linear", bloom__strength=0.0,
                 transparency=transparency, sss__width=0.01)
    ref = render_reference(scene, W, H, settings=rawk.Settings.from_dict({"sss.width": 0.01}))
    hit = np.isfinite(ref.depth) & np.isfinite(gpu.depth)
    err = np.abs(gpu.hdr - ref.hdr)[hit]
    # WBOIT approximates the order of layers; one layer here, so it is close.
    assert np.median(err) < 3e-3 and np.percentile(err, 99) < 0.05, (np.median(err), np.percentile(err, 99))
