"""Shared GL fixtures: one EGL context for the session, GL errors checked around each use."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import rawk
from rawk.context import compute_available, create_headless


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory):
    """shadow.path=auto remembers its calibration: keep it out of the user's ~/.cache."""
    import os
    os.environ["RAWK_CACHE_DIR"] = str(tmp_path_factory.mktemp("rawk-cache"))


@pytest.fixture(autouse=True, scope="session")
def _frame_digests():
    """RAWK_FRAME_DIGESTS=FILE: write a digest of every frame each test renders (the SHA-1
    of every array it holds), so two commits can be held to rendering bit-identically:
    ``python tests/compare_digests.py A B``. Off unless set."""
    import hashlib, json, os
    path = os.environ.get("RAWK_FRAME_DIGESTS")
    if not path:
        yield
        return
    digests: dict[str, list[str]] = {}
    originals = {name: getattr(rawk.Renderer, name) for name in ("render", "result")}

    def wrap(method):
        def recorded(self, *args, **kwargs):
            frame = method(self, *args, **kwargs)
            test = os.environ.get("PYTEST_CURRENT_TEST", "?").rsplit(" ", 1)[0]
            h = hashlib.sha1()
            for name in ("color", "hdr", "depth", "normal", "albedo", "instance", "semantic"):
                array = getattr(frame, name)
                if array is not None:
                    h.update(name.encode() + np.ascontiguousarray(array).tobytes())
            digests.setdefault(test, []).append(h.hexdigest())
            return frame
        return recorded

    for name, method in originals.items():
        setattr(rawk.Renderer, name, wrap(method))
    yield
    for name, method in originals.items():
        setattr(rawk.Renderer, name, method)
    with open(path, "w") as f:
        json.dump(digests, f, indent=0, sort_keys=True)


@pytest.fixture(scope="session")
def gl_ctx():
    ctx = create_headless()
    yield ctx
    ctx.release()


@pytest.fixture
def cctx(gl_ctx):
    """The session's context, where it runs compute shaders (GL 4.3)."""
    if not compute_available(gl_ctx):
        pytest.skip("this driver offers no GL 4.3: only the fallback can be tested")
    return gl_ctx


@pytest.fixture
def render(gl_ctx):
    """``render(scene, w, h, **settings) -> Frame``, asserting no GL error before or after."""
    renderers = []

    def _render(scene, width=32, height=32, camera=None, **settings):
        assert gl_ctx.error == "GL_NO_ERROR"
        overrides = {k.replace("__", "."): v for k, v in settings.items()}
        r = rawk.Renderer(width, height, settings=rawk.Settings.from_dict(overrides), ctx=gl_ctx,
                          strict_gl=True)
        renderers.append(r)
        frame = r.render(scene, camera)
        assert gl_ctx.error == "GL_NO_ERROR"
        return frame

    yield _render
    for r in renderers:
        r.close()
    assert gl_ctx.error == "GL_NO_ERROR"


def pixel_rays(camera_pos, target, up, fov_y, width, height):
    """World-space ray directions through pixel centres (docs/scene-format.md), computed
    here independently of rawk: (H, W, 3), not normalised, unit length along the view axis."""
    pos, tgt, up = (np.asarray(v, np.float64) for v in (camera_pos, target, up))
    f = tgt - pos
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    t = np.tan(np.radians(fov_y) / 2)
    j = (np.arange(width) + 0.5) / width * 2 - 1
    i = 1 - (np.arange(height) + 0.5) / height * 2
    x = j[None, :, None] * t * width / height
    y = i[:, None, None] * t
    return f[None, None] + x * r[None, None] + y * u[None, None]


def plane_hits(camera_pos, rays):
    """Points where the rays meet the plane y = 0 (nan where they don't)."""
    pos = np.asarray(camera_pos, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -pos[1] / rays[..., 1]
    t = np.where(t > 0, t, np.nan)
    return pos + t[..., None] * rays, t


def attenuation(points, center, radii, rotation=np.eye(3)):
    """docs/scene-format.md: d = |diag(1/r) R^T (p - c)|, Att = clamp(1 - d^2, 0, 1)^2; (Att, d)."""
    local = (points - np.asarray(center)) @ np.asarray(rotation)   # rows: R^T (p - c)
    d = np.linalg.norm(local / np.asarray(radii, np.float64), axis=-1)
    return np.clip(1 - d * d, 0, 1) ** 2, d


def lum(c):
    return c @ np.array([0.2126, 0.7152, 0.0722])


def light_sums(p, n, eye, lights, power):
    """The exact model's per-light sums at points p with normal n (closed form, no shadows):
    (Σ Att·N·L·C, Σ Att·N·L·(N·H)^n·C, Σ lum(Att·N·L·(N·H)^n·C))."""
    n = np.asarray(n, np.float64)
    v = np.asarray(eye) - p
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    diffuse, spec_rgb, spec_lum = np.zeros(p.shape), np.zeros(p.shape), np.zeros(p.shape[:-1])
    for light in lights:
        att, _ = attenuation(p, light.position, light.radii, light.rotation_matrix())
        l = np.asarray(light.position) - p
        l /= np.linalg.norm(l, axis=-1, keepdims=True)
        hv = l + v
        hv /= np.linalg.norm(hv, axis=-1, keepdims=True)
        lobe = np.maximum(hv @ n, 0) ** power
        a = (att * np.maximum(l @ n, 0))[..., None] * np.asarray(light.color) * light.intensity
        diffuse += a
        spec_rgb += a * lobe[..., None]
        spec_lum += lum(a * lobe[..., None])
    return diffuse, spec_rgb, spec_lum


def run_under_gl33(script: str) -> tuple[str, str]:
    """``script`` and then ``rawk info``, each in a fresh process whose context is GL 3.3
    (Mesa's version override); skips where the driver ignores the override. The script runs
    in the checkout with ``tests`` on its path, ``np``, ``rawk`` and ``ctx`` (a headless
    context) defined. Returns both processes' standard output."""
    prelude = textwrap.dedent("""
        import sys
        sys.path.insert(0, "tests")
        import numpy as np, rawk
        from rawk.context import create_headless
        ctx = create_headless()
        if ctx.version_code >= 430:
            print("VERSION", ctx.version_code)
            sys.exit(0)
    """)
    root = Path(__file__).resolve().parent.parent
    env = {**os.environ, "MESA_GL_VERSION_OVERRIDE": "3.3"}
    out = subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(script)], cwd=root, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    if out.stdout.startswith("VERSION"):
        pytest.skip(f"the driver ignores MESA_GL_VERSION_OVERRIDE ({out.stdout.strip()})")
    info = subprocess.run([sys.executable, "-m", "rawk", "info"], cwd=root, env=env, capture_output=True,
                          text=True, timeout=300)
    assert info.returncode == 0, info.stderr
    return out.stdout, info.stdout
