"""The dependencies pyproject.toml declares are the ones rawk imports, and pyrr, which does
rawk's transform math, gives the matrices of the hand-written formulas it replaced."""
from __future__ import annotations

import ast
import math
import re
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from rawk.scene import Camera, euler_matrix, transform_matrix

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "rawk").rglob("*.py"))
# Import names whose distribution is named otherwise.
DISTRIBUTION = {"PIL": "pillow", "OpenEXR": "openexr"}
# Distributions rawk uses through another package rather than by importing them: the
# module that loads them. moderngl 5.11 makes glcontext (its standalone contexts: EGL) an
# extra of its own, so rawk declares it.
USED_THROUGH = {"embreex": "trimesh.ray.ray_pyembree", "glcontext": "moderngl"}


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement_name(requirement: str) -> str:
    match = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)", requirement)
    assert match, f"cannot read a distribution name from {requirement!r}"
    return normalise(match.group(1))


def project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def imports() -> dict[str, set[str]]:
    """Every absolute import in rawk's modules (nested and conditional ones included): full
    module name -> the files importing it."""
    found: dict[str, set[str]] = {}
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name, set()).add(str(path.relative_to(ROOT)))
    return found


def third_party() -> dict[str, set[str]]:
    """Distribution -> the files importing it, for every import outside the standard
    library and rawk."""
    used: dict[str, set[str]] = {}
    for name, files in imports().items():
        top = name.split(".")[0]
        if top in sys.stdlib_module_names or top == "rawk":
            continue
        used.setdefault(normalise(DISTRIBUTION.get(top, top)), set()).update(files)
    return used


def test_the_scan_sees_the_sources():
    assert len(SOURCES) > 20
    used = third_party()
    assert {"numpy", "moderngl", "trimesh", "pillow", "pyrr"} <= used.keys()
    assert "rawk/outputs.py" in used["openexr"]       # a lazy import inside a function


def test_every_third_party_import_is_declared():
    meta = project()
    declared = {requirement_name(r) for r in meta["dependencies"]}
    extras = {requirement_name(r) for name, reqs in meta["optional-dependencies"].items()
              if name != "test" for r in reqs}
    undeclared = {d: sorted(files) for d, files in third_party().items()
                  if d not in declared | extras}
    assert not undeclared, f"imported but neither a dependency nor an extra: {undeclared}"


def runtime_requirements() -> list[str]:
    """The dependencies and every extra but the test tools."""
    meta = project()
    return meta["dependencies"] + [r for extra, reqs in meta["optional-dependencies"].items()
                                   if extra != "test" for r in reqs]


def test_every_declared_dependency_and_extra_is_used():
    used, modules = third_party(), imports()
    unused = [r for r in runtime_requirements() if requirement_name(r) not in used
              and USED_THROUGH.get(requirement_name(r)) not in modules]
    assert not unused, f"declared in pyproject.toml but never imported by rawk: {unused}"


def test_glcontext_is_what_moderngl_makes_rawks_contexts_with(gl_ctx):
    """glcontext is declared but not imported by rawk: moderngl loads it for the headless
    EGL context (test_every_declared_dependency_and_extra_is_used counts it as used)."""
    assert "glcontext" not in third_party()
    assert "glcontext" in sys.modules and "glcontext.egl" in sys.modules


def test_requirements_have_floors():
    for requirement in runtime_requirements():
        assert ">=" in requirement, f"{requirement}: no minimum version"


# --------------------------------------------------------------------------- pyrr


def hand_euler(degrees_xyz) -> np.ndarray:
    """R = Rz @ Ry @ Rx for column vectors, written out."""
    rx, ry, rz = np.radians(degrees_xyz)
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return z @ y @ x


def hand_view(eye, target, up) -> np.ndarray:
    """OpenGL look-at: rows side, up, -forward; the eye moved to the origin."""
    eye = np.asarray(eye, np.float64)
    f = np.subtract(target, eye)
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def hand_projection(fov_y, aspect, n, fa) -> np.ndarray:
    """OpenGL perspective (gluPerspective), depth to [-1, 1]."""
    f = 1.0 / math.tan(math.radians(fov_y) / 2.0)
    return np.array([[f / aspect, 0.0, 0.0, 0.0], [0.0, f, 0.0, 0.0],
                     [0.0, 0.0, (fa + n) / (n - fa), 2.0 * fa * n / (n - fa)],
                     [0.0, 0.0, -1.0, 0.0]])


def test_euler_and_transform_equal_the_hand_written_rotations():
    rng = np.random.default_rng(11)
    for angles in [(0, 0, 0), (90, 0, 0), (0, 90, 0), (0, 0, 90), (180, -90, 45),
                   *rng.uniform(-720, 720, (200, 3))]:
        r = euler_matrix(angles)
        assert r.dtype == np.float64 and r.shape == (3, 3)
        np.testing.assert_allclose(r, hand_euler(angles), rtol=0, atol=1e-12)
        t, s = rng.normal(size=3) * 10, rng.uniform(0.1, 3, 3)
        expected = np.eye(4)
        expected[:3, :3], expected[:3, 3] = hand_euler(angles) @ np.diag(s), t
        np.testing.assert_allclose(transform_matrix(t, angles, s), expected, rtol=0,
                                   atol=1e-12 * 10)


def test_camera_matrices_equal_the_hand_written_look_at_and_perspective():
    rng = np.random.default_rng(12)
    cases = [((0, 0, 5), (0, 0, 0), (0, 1, 0), 45.0, 0.1, 100.0, 16 / 9),
             ((3, 2, -1), (3, 2, -2), (1, 1, 0), 1.0, 1e-3, 1e4, 0.5),
             ((1e3, -2e3, 5e2), (0, 0, 0), (0, 0, 1), 179.0, 10.0, 1e6, 3.0),
             # pyrr goes through the near plane's half-height: exact while that is a normal
             # float64 (near above ~1e-292; float32 vertices end far above that)
             ((0, 0, 1), (0, 0, 0), (0, 1, 0), 60.0, 1e-300, 1e-299, 1.5)]
    for _ in range(200):
        eye = rng.normal(size=3) * 10 ** rng.uniform(-1, 3)
        target = eye + rng.normal(size=3) * 10 ** rng.uniform(-1, 2)
        near = 10 ** rng.uniform(-3, 1)
        cases.append((eye, target, rng.normal(size=3), rng.uniform(1, 179), near,
                      near * 10 ** rng.uniform(0.1, 6), 10 ** rng.uniform(-1, 1)))
    for eye, target, up, fov, near, far, aspect in cases:
        camera = Camera(position=eye, target=target, up=up, fov_y=fov, near=near, far=far)
        view = camera.view_matrix()
        assert view.dtype == np.float64 and view.flags.c_contiguous and np.isfinite(view).all()
        scale = max(1.0, float(np.abs(eye).max()))
        np.testing.assert_allclose(view, hand_view(camera.position, camera.target, camera.up),
                                   rtol=1e-12, atol=1e-12 * scale)
        projection = camera.projection_matrix(aspect)
        assert projection.dtype == np.float64 and projection.flags.c_contiguous
        assert np.isfinite(projection).all()
        np.testing.assert_allclose(projection, hand_projection(fov, aspect, near, far),
                                   rtol=1e-12, atol=1e-12 * max(1.0, near))


def test_intrinsic_and_orthographic_projections_equal_the_hand_written_ones():
    """K (pixels, OpenCV's: pixel u's centre at window x = u + 0.5) and orthographic views
    through pyrr's frustum and box, against the formulas written out here."""
    rng = np.random.default_rng(7)
    for _ in range(100):
        w, h = int(rng.integers(1, 2000)), int(rng.integers(1, 2000))
        fx, fy = rng.uniform(10, 5000, size=2)
        cx, cy = rng.uniform(-0.5 * w, 1.5 * w), rng.uniform(-0.5 * h, 1.5 * h)
        near = 10 ** rng.uniform(-3, 1)
        far = near * 10 ** rng.uniform(0.1, 6)
        k = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
        camera = Camera(position=(0, 0, 1), target=(0, 0, 0), K=k, near=near, far=far)
        ox, oy = 1 - 2 * (cx + 0.5) / w, 2 * (cy + 0.5) / h - 1
        hand = np.array([[2 * fx / w, 0, ox, 0], [0, 2 * fy / h, oy, 0],
                         [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                         [0, 0, -1, 0]])
        np.testing.assert_allclose(camera.projection_matrix(w / h, (w, h)), hand, rtol=1e-12, atol=1e-12)
        height = 10 ** rng.uniform(-2, 3)
        aspect = 10 ** rng.uniform(-1, 1)
        ortho = Camera(position=(0, 0, 1), target=(0, 0, 0), projection="orthographic",
                       view_height=height, near=near, far=far)
        hand = np.array([[2 / (height * aspect), 0, 0, 0], [0, 2 / height, 0, 0],
                         [0, 0, 2 / (near - far), (far + near) / (near - far)], [0, 0, 0, 1]])
        np.testing.assert_allclose(ortho.projection_matrix(aspect), hand, rtol=1e-12, atol=1e-12)


def test_camera_looks_down_minus_z_and_projects_into_the_clip_cube():
    """Conventions the comparison above could share with the formulas: checked directly."""
    camera = Camera(position=(0, 0, 5), target=(0, 0, 0), fov_y=90.0, near=1.0, far=10.0)
    view, projection = camera.view_matrix(), camera.projection_matrix(2.0)
    np.testing.assert_allclose(view @ [0, 0, 0, 1], [0, 0, -5, 1], atol=1e-12)
    np.testing.assert_allclose(view @ [0, 1, 5, 1], [0, 1, 0, 1], atol=1e-12)   # up is +y
    np.testing.assert_allclose(view @ [1, 0, 5, 1], [1, 0, 0, 1], atol=1e-12)   # right is +x

    def ndc(p):
        clip = projection @ np.append(p, 1.0)
        return clip[:3] / clip[3]

    np.testing.assert_allclose(ndc([0, 0, -1]), [0, 0, -1], atol=1e-12)      # near plane
    np.testing.assert_allclose(ndc([0, 0, -10]), [0, 0, 1], atol=1e-12)      # far plane
    np.testing.assert_allclose(ndc([2, 1, -1]), [1, 1, -1], atol=1e-12)      # 90° fov, 2:1
    with pytest.raises(Exception, match="aspect"):
        camera.projection_matrix(0.0)
