"""rawk against pyrender on one deterministic scene: wall-clock ms per frame with colour and
depth read back to numpy, per-stage GPU ms of rawk, frames/s, and every pyrender failure.

Usage (pyrender and rawk in one venv; rawk-only when pyrender cannot be imported):

    python benchmarks/peer.py [--sizes 640x480 1920x1080] [--lights 4 64 1024]
                              [--frames 10] [--warmup 3] [--warmup-s 1] [--shadows] [--seed 0]
                              [--throughput-sizes 256x256 640x480] [--throughput-frames 30]
                              [--no-throughput] [--no-pyrender] [--shadow-resolution 512]
                              [--set key=value ...] [--rawk-outputs color,hdr,depth]
                              [--forward] [--plot PNG] [--save-images DIR] [--gpu N]
    python benchmarks/peer.py --plot-from OUTPUT --plot PNG   # the plot of an earlier run

    # a venv for both (pyrender pins PyOpenGL 3.1.0):
    python3 -m venv peer-venv && peer-venv/bin/pip install pyrender PyOpenGL==3.1.0 \\
        && peer-venv/bin/pip install -e .
    # offline (CPython 3.12, e.g. a GPU machine): .whl/ holds pyrender's wheels but not
    # scipy (35 MB; pyrender declares it but never imports it, nor does this benchmark's
    # trimesh use), hence --no-deps for pyrender; PyOpenGL 3.1.0 is sdist-only on PyPI, its
    # wheel in .whl/ is the pure-Python one pip built from that sdist
    pip install --no-index --find-links .whl -e . \\
        && pip install --no-index --find-links .whl --no-deps pyrender \\
        && pip install --no-index --find-links .whl PyOpenGL==3.1.0 pyglet networkx freetype-py imageio six

Output: one JSON line per configuration on stdout (``"kind": "frame"`` per-frame medians,
``"kind": "throughput"`` frames/s, ``"kind": "info"`` renderer strings and patches), then a
readable table. ``ratio`` is pyrender ms / rawk ms (> 1: rawk is faster); for throughput it is
rawk fps / pyrender fps. A pyrender configuration that fails has ``"pyrender": {"error": ...}``
and no ratio; the run goes on. Exit status 0 unless rawk itself fails.

The scene (same for both; built by ``build_geometry`` / ``layout`` / ``light_set``):
- a 20 x 20 m ground plane (2 triangles) and 64 objects on an 8 x 8 grid, 2.2 m apart:
  32 icospheres (trimesh.creation.icosphere, subdivisions 3: 1,280 triangles, r = 0.6 m)
  and 32 boxes (0.9 m, vertices unmerged so faces are flat; 12 triangles), 41,346 triangles
  in all. The very same trimesh arrays (positions, faces, vertex normals) feed
  ``rawk.meshes.Geometry.from_arrays`` and ``pyrender.Mesh.from_trimesh(smooth=True)``.
  Object yaw and the four-colour palette come from ``numpy.random.default_rng(seed)``.
- a fixed camera at (0, 8.5, 15.5) looking at (0, 0.5, 0), 50 degrees vertical fov,
  near 0.1, far 60 (pyrender gets the same pose and projection).
- N point lights from ``default_rng(seed + N)``: x, z uniform in [-9, 9], y in [0.4, 3],
  colours in [0.3, 1]. Brightness is only roughly matched (the shading models differ:
  Blinn-Phong light pre-pass against pyrender's metallic-roughness PBR); the work is what
  is compared, not the pictures. ``--save-images DIR`` writes both renders to look at.

Scenarios:
- ``same``: rawk's light radius is 40 m, more than any light-to-surface distance and than
  the camera's distance from any light, so every light's volume holds the camera and rawk
  shades every pixel for every light, as pyrender's unbounded point lights do.
- ``local``: rawk's radius is 2 m (RawK's own use of many small lights); pyrender still
  lights everything (it has no radius).
- ``shadows`` (``--shadows``): 16 shadowed point lights in rawk (cube maps, radius 40 m so
  every map holds every occluder, as pyrender's do), at y in [3, 5]; measured ``warm``
  (static scene: the maps rendered in warm-up are reused, 0 maps re-rendered per frame) and
  ``cold`` (each light's intensity changes every frame, so all 16 maps re-render;
  ``shadow.updates_per_frame`` is raised to 16 so none waits). pyrender gets 16 shadowed
  spot lights at the same positions pointing down (outer cone 60 degrees): it has no
  point-light shadows (``NotImplementedError``) and its spot shadows are the nearest; it
  re-renders all its 2048 x 2048 shadow maps every frame, so its one number is compared
  with both of rawk's. The stats record how many maps rawk rendered per frame.
- ``throughput``: frames/s over ``--throughput-frames`` consecutive frames including
  readback, at 256 x 256 and 640 x 480, 4 lights of the ``same`` scenario. rawk's ``fps``
  keeps one frame in flight (``submit`` frame i+1, then ``result`` of frame i: pixel-buffer
  readback); ``fps_blocking`` is ``render`` in a loop, for comparison.

rawk settings (preset ``balanced`` with): ``aa=none`` (pyrender's only AA is its built-in
4x MSAA framebuffer, which it always uses and which cannot be turned off without patching
it; rawk's FXAA/MLAA are extra passes), ``bloom.strength=0`` (pyrender has no bloom),
``sss.mode=off`` (no skin in the scene); for shadows ``shadow.resolution`` 512 (the
balanced preset; a cube is 6 x 512^2 = 1.6 M texels against pyrender's 2048^2 = 4.2 M per
spot map: ``--shadow-resolution`` changes it), ``shadow.cache_mb`` large enough for all 16
cubes (no batching), ``shadow.updates_per_frame=16``, ``shadow.path=auto`` (calibrated once
per GPU). ``--set key=value`` adds any rawk setting. rawk frames come from
``Renderer.render(..., outputs=("color", "depth"))``, which reads back colour (uint8) and
linear depth each frame, what pyrender returns (``--rawk-outputs color,hdr,depth`` adds
rawk's float32 HDR image, which pyrender does not make); pyrender frames from
``OffscreenRenderer.render``, which returns colour (uint8) and linear depth. Each side's
time is the wall clock of that one call (``time.perf_counter``), median over ``--frames``
after a warm-up of at least ``--warmup`` frames and ``--warmup-s`` seconds; rawk's ``frame.stats["gpu_ms"]`` medians per stage are recorded too.

Known pyrender facts this script handles (each is recorded in the JSON, not fought):
- It shades at most 4 lights of each type per object by default (``MAX_N_LIGHTS = 4`` in
  ``pyrender/constants.py``, imported by name into ``pyrender/renderer.py`` and turned into
  the shader's ``MAX_POINT_LIGHTS`` / ``MAX_SPOT_LIGHTS`` defines; extra lights are
  silently dropped, nearest kept). The script sets ``pyrender.renderer.MAX_N_LIGHTS`` (and
  the constant) to the light count of each run. With shadows the spot cap is instead
  ``GL_MAX_TEXTURE_IMAGE_UNITS - 6``, recorded as ``spot_shadow_cap``; fewer than 16 means
  pyrender drops lights.
- Its fragment shader holds uniform arrays of MAX_N_LIGHTS point, spot and directional
  lights (the one cap sizes all three), so past a few hundred lights the program exceeds
  the driver's uniform storage and fails to build. On Mesa llvmpipe (16384 fragment uniform
  components) a cap of 584 works and 585 fails, as PyOpenGL's ``compileProgram`` raising
  ``RuntimeError: Validation failure (np.int32(0)):`` with an empty log; 1,024 lights
  fails on every driver we know of. The error is recorded for that configuration (with
  the cap and the GL limit), and the run goes on.
- Under NumPy 2 its shadow pass fails with ``AttributeError: np.infty was removed``
  (``pyrender/mesh.py``, ``Mesh.bounds``). The script tries once unpatched, records the
  error, then sets ``np.infty = np.inf`` in this process only and retries.
- Headless: ``PYOPENGL_PLATFORM=egl`` and ``PYGLET_HEADLESS=true`` are set (if unset) before
  pyrender is imported (pyrender's viewer imports pyglet, which needs X11 otherwise);
  ``EGL_DEVICE_ID`` follows ``--gpu``.
- pyrender's EGL context and rawk's are separate; every rawk call runs inside
  ``with renderer.ctx:`` (makes rawk's current) since pyrender releases its own after each
  render, leaving none current.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import trimesh

import rawk
from rawk.meshes import Geometry
from rawk.scene import euler_matrix, transform_matrix
from rawk.settings import parse_assignments

SAME_RADIUS = 40.0      # > every light-to-surface distance and light-to-camera distance
LOCAL_RADIUS = 2.0
SHADOW_LIGHTS = 16
CAMERA = dict(position=(0.0, 8.5, 15.5), target=(0.0, 0.5, 0.0), fov_y=50.0, near=0.1, far=60.0)
PALETTE_SIZE = 4
PYRENDER_INTENSITY = 15.0   # pyrender's point lights fall off as 1/d^2: a rough brightness match


# --------------------------------------------------------------------------- the scene

def build_geometry() -> dict[str, trimesh.Trimesh]:
    """The three trimesh meshes both renderers draw (counter-clockwise front faces)."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.6)
    box = trimesh.creation.box(extents=(0.9, 0.9, 0.9))
    box.unmerge_vertices()          # flat faces: each face's vertices carry its normal
    plane = trimesh.Trimesh(vertices=[[-10, 0, -10], [10, 0, -10], [10, 0, 10], [-10, 0, 10]],
                            faces=[[0, 2, 1], [0, 3, 2]], process=False)
    return {"sphere": sphere, "box": box, "plane": plane}


def layout(seed: int) -> tuple[list[tuple[str, np.ndarray, int]], np.ndarray]:
    """(kind, 4x4 pose, palette index) for the plane and the 64 objects, and the palette."""
    rng = np.random.default_rng(seed)
    palette = rng.uniform(0.25, 0.9, size=(PALETTE_SIZE, 3))
    items = [("plane", np.eye(4), -1)]
    for i in range(8):
        for j in range(8):
            kind = "sphere" if (i + j) % 2 == 0 else "box"
            yaw = float(rng.uniform(0.0, 360.0))
            colour = int(rng.integers(PALETTE_SIZE))
            y = 0.6 if kind == "sphere" else 0.45
            pose = transform_matrix(((i - 3.5) * 2.2, y, (j - 3.5) * 2.2), (0.0, yaw, 0.0))
            items.append((kind, pose, colour))
    return items, palette


def light_set(n: int, seed: int, shadows: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Positions and colours of n point lights from default_rng(seed + n)."""
    rng = np.random.default_rng(seed + n + (100_000 if shadows else 0))
    lo, hi = ((-7, 3.0, -7), (7, 5.0, 7)) if shadows else ((-9, 0.4, -9), (9, 3.0, 9))
    return rng.uniform(lo, hi, size=(n, 3)), rng.uniform(0.3, 1.0, size=(n, 3))


def light_intensity(scenario: str, n: int) -> float:
    """rawk intensity per light: the sum stays in range whatever the count."""
    if scenario == "local":
        return 1.5
    return min(1.0, 2.5 / n) if scenario != "shadows" else 0.4


def triangle_count(geo: dict[str, trimesh.Trimesh], items) -> int:
    return sum(len(geo[kind].faces) for kind, _, _ in items)


def rawk_scene(geo, items, palette, scenario: str, n: int, seed: int) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(**CAMERA), ambient=(0.02, 0.02, 0.02))
    geometries = {k: Geometry.from_arrays(m.vertices, m.faces, normals=m.vertex_normals, name=k)
                  for k, m in geo.items()}
    floor = rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.2, specular_power=32)
    materials = [rawk.Material(albedo=tuple(map(float, c)), specular=0.3, specular_power=48)
                 for c in palette]
    for kind, pose, colour in items:
        scene.add_mesh(geometries[kind], material=floor if colour < 0 else materials[colour],
                       transform=pose, name=kind)
    shadows = scenario == "shadows"
    positions, colours = light_set(n, seed, shadows)
    radius = LOCAL_RADIUS if scenario == "local" else SAME_RADIUS
    for p, c in zip(positions, colours):
        scene.add_light(rawk.PointLight(position=tuple(map(float, p)), color=tuple(map(float, c)),
                                        intensity=light_intensity(scenario, n), radius=radius,
                                        shadows=shadows))
    return scene


def rawk_settings(args, scenario: str, extra: dict | None = None) -> rawk.Settings:
    keys = {"preset": "balanced", "aa": "none", "bloom.strength": 0.0, "sss.mode": "off", **(extra or {})}
    if scenario == "shadows":
        res = args.shadow_resolution
        cube_mib = 6 * res * res * 2 / 2**20
        keys.update({"shadow.resolution": res, "shadow.updates_per_frame": SHADOW_LIGHTS,
                     "shadow.cache_mb": max(75.0, math.ceil(cube_mib * SHADOW_LIGHTS * 1.25))})
    keys.update(args.rawk_set)
    return rawk.Settings(**keys)


# --------------------------------------------------------------------------- measurement

class WarmUp:
    """Warm-up before the timed frames: at least ``frames`` frames and ``seconds`` of rendering
    (the same rule for both renderers). The H100's clocks take about a second of load to come
    up after an idle spell: with three frames only, some rows' first timed frames ran up to
    3x slower than the rest."""

    def __init__(self, frames: int, seconds: float) -> None:
        self.frames, self.seconds = frames, seconds
        self.start, self.done = time.perf_counter(), 0

    def __call__(self) -> bool:
        """True while still warming up; count one frame."""
        warming = self.done < self.frames or time.perf_counter() - self.start < self.seconds
        self.done += 1
        return warming


def median(values) -> float | None:
    return round(statistics.median(values), 3) if values else None


def time_rawk(args, scene: rawk.Scene, size, scenario: str, mutate=None, save: str | None = None,
              extra: dict | None = None):
    width, height = size
    walls, gpu, maps = [], {}, []
    warmup = max(args.warmup, 2) if scenario == "shadows" else args.warmup   # warm: frame 2 on
    settings = rawk_settings(args, scenario, extra)
    with rawk.Renderer(width, height, settings=settings, gpu=args.gpu) as r:
        with r.ctx:
            frame, i, warming = None, 0, WarmUp(warmup, args.warmup_s)
            while len(walls) < args.frames:
                if mutate is not None:
                    mutate(i)
                i += 1
                t0 = time.perf_counter()
                frame = r.render(scene, outputs=args.rawk_outputs)
                dt = (time.perf_counter() - t0) * 1e3
                if not warming():
                    walls.append(dt)
                    for k, v in frame.stats["gpu_ms"].items():
                        gpu.setdefault(k, []).append(v)
                    maps.append(frame.stats.get("shadow_maps_rendered", 0))
            info = {"renderer": r.ctx.info["GL_RENDERER"], "stages": frame.stats.get("stages")}
            if scenario == "shadows":
                info.update(shadow_maps_rendered_per_frame=median(maps),
                            shadow_path=frame.stats.get("shadow_path"),
                            shadow_batches=frame.stats.get("shadow_batches"))
            if save:
                _save(save, frame.color)
    return {"ms": median(walls), "ms_all": [round(w, 3) for w in walls],
            "gpu_ms": {k: median(v) for k, v in gpu.items()},
            "gpu_ms_total": median([sum(x) for x in zip(*gpu.values())]) if gpu else None, **info}


def rawk_throughput(args, scene, size) -> dict:
    with rawk.Renderer(*size, settings=rawk_settings(args, "same"), gpu=args.gpu) as r:
        with r.ctx:
            warming = WarmUp(args.warmup, args.warmup_s)
            while warming():
                r.render(scene, outputs=args.rawk_outputs)
            # One frame in flight: frame i+1 renders while frame i is copied and mapped.
            t0 = time.perf_counter()
            for i in range(args.throughput_frames):
                r.submit(scene, outputs=args.rawk_outputs)
                if i:
                    frame = r.result()
            frame = r.result()
            dt = time.perf_counter() - t0
            t0 = time.perf_counter()
            for _ in range(args.throughput_frames):
                r.render(scene, outputs=args.rawk_outputs)
            blocking = time.perf_counter() - t0
    assert all(getattr(frame, name).shape[:2] == (size[1], size[0]) for name in args.rawk_outputs)
    return {"fps": round(args.throughput_frames / dt, 3),
            "fps_blocking": round(args.throughput_frames / blocking, 3)}


def _save(path: str, color: np.ndarray) -> None:
    from PIL import Image
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(color).save(path)


# --------------------------------------------------------------------------- pyrender

class Peer:
    """pyrender, imported headless, with the patches this benchmark records."""

    def __init__(self, gpu: int | None):
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        os.environ.setdefault("PYGLET_HEADLESS", "true")
        if gpu is not None:
            os.environ["EGL_DEVICE_ID"] = str(gpu)
        import pyrender                     # noqa: F401  (ImportError: pyrender is missing)
        import pyrender.constants
        import pyrender.renderer
        self.pr = pyrender
        self.default_cap = pyrender.constants.MAX_N_LIGHTS
        self.patches: list[str] = []
        self.failures: list[dict] = []
        self.info: dict = {}

    def version(self) -> str:
        try:
            from importlib.metadata import version
            return version("pyrender")
        except Exception:
            return "?"

    def set_light_cap(self, n: int) -> int:
        cap = max(self.default_cap, n)
        self.pr.constants.MAX_N_LIGHTS = cap
        self.pr.renderer.MAX_N_LIGHTS = cap     # renderer.py did `from .constants import MAX_N_LIGHTS`
        return cap

    def scene(self, geo, items, palette, scenario: str, n: int, seed: int, aspect: float):
        pr = self.pr
        scene = pr.Scene(ambient_light=np.array([0.02, 0.02, 0.02]), bg_color=np.zeros(4))
        floor = pr.MetallicRoughnessMaterial(baseColorFactor=(0.5, 0.5, 0.5, 1.0), metallicFactor=0.0,
                                             roughnessFactor=0.7)
        mats = [pr.MetallicRoughnessMaterial(baseColorFactor=(*map(float, c), 1.0), metallicFactor=0.0,
                                             roughnessFactor=0.5) for c in palette]
        meshes = {}
        for kind, pose, colour in items:
            key = (kind, colour)
            if key not in meshes:
                meshes[key] = pr.Mesh.from_trimesh(geo[kind], material=floor if colour < 0 else mats[colour],
                                                   smooth=True)
            scene.add(meshes[key], pose=pose)
        cam = rawk.Camera(**CAMERA)
        scene.add(pr.PerspectiveCamera(yfov=math.radians(cam.fov_y), znear=cam.near, zfar=cam.far,
                                       aspectRatio=aspect), pose=np.linalg.inv(cam.view_matrix()))
        shadows = scenario == "shadows"
        positions, colours = light_set(n, seed, shadows)
        intensity = light_intensity(scenario, n) * PYRENDER_INTENSITY
        lights = []
        for p, c in zip(positions, colours):
            pose = np.eye(4)
            pose[:3, 3] = p
            if shadows:   # local -z points down: rotate -90 degrees about x
                pose[:3, :3] = euler_matrix((-90.0, 0.0, 0.0))
                light = pr.SpotLight(color=c, intensity=intensity * 4, innerConeAngle=math.pi / 4,
                                     outerConeAngle=math.pi / 3)
            else:
                light = pr.PointLight(color=c, intensity=intensity)
            scene.add(light, pose=pose)
            lights.append(light)
        return scene, lights

    def _gl_info(self, r) -> dict:
        from OpenGL import GL
        r._platform.make_current()
        try:
            def s(e):
                v = GL.glGetString(e)
                return v.decode() if isinstance(v, bytes) else str(v)
            return {"renderer": s(GL.GL_RENDERER), "gl_version": s(GL.GL_VERSION),
                    "max_texture_image_units": int(GL.glGetIntegerv(GL.GL_MAX_TEXTURE_IMAGE_UNITS)),
                    "max_fragment_uniform_components":
                        int(GL.glGetIntegerv(GL.GL_MAX_FRAGMENT_UNIFORM_COMPONENTS))}
        finally:
            r._platform.make_uncurrent()

    def _render(self, r, scene, flags, where: str):
        """One render; a NumPy-2 ``np.infty`` failure is recorded, patched, and retried."""
        try:
            return r.render(scene, flags)
        except AttributeError as e:
            if "infty" not in str(e) or hasattr(np, "infty"):
                raise
            self.failures.append({"where": where, "error": f"{type(e).__name__}: {e}",
                                  "handled": "set np.infty = np.inf in this process, retried"})
            np.infty = np.inf
            self.patches.append("np.infty = np.inf (NumPy 2 removed it; pyrender/mesh.py uses it)")
            try:
                r._platform.make_uncurrent()
            except Exception:
                pass
            return r.render(scene, flags)

    def run(self, args, geo, items, palette, scenario: str, n: int, size, *, frames: int,
            throughput: bool = False, save: str | None = None) -> dict:
        pr = self.pr
        width, height = size
        where = f"{scenario} lights={n} {width}x{height}"
        out: dict = {}
        r = None
        try:
            cap = self.set_light_cap(n)
            scene, lights = self.scene(geo, items, palette, scenario, n, args.seed, width / height)
            r = pr.OffscreenRenderer(width, height)
            gl = self._gl_info(r)
            self.info.setdefault("renderer", gl["renderer"])
            self.info.setdefault("gl", gl)
            flags = pr.RenderFlags.NONE
            if scenario == "shadows":
                flags |= pr.RenderFlags.SHADOWS_SPOT
                spot_cap = gl["max_texture_image_units"] - 6
                out["spot_shadow_cap"] = spot_cap
                if spot_cap < n:
                    out["note"] = f"pyrender shades only {spot_cap} of {n} shadowed spot lights"
            else:
                out["light_cap"] = cap
            warming = WarmUp(args.warmup, args.warmup_s)
            while warming():
                color, depth = self._render(r, scene, flags, where)
            walls = []
            t_start = time.perf_counter()
            for _ in range(frames):
                t0 = time.perf_counter()
                color, depth = self._render(r, scene, flags, where)
                walls.append((time.perf_counter() - t0) * 1e3)
            total = time.perf_counter() - t_start
            assert color.shape == (height, width, 3) and depth.shape == (height, width)
            if throughput:
                out["fps"] = round(frames / total, 3)
            else:
                out.update(ms=median(walls), ms_all=[round(w, 3) for w in walls])
            if save:
                _save(save, np.ascontiguousarray(color))
        except Exception as e:   # shader link failures, GL errors, missing features: record them
            text = f"{type(e).__name__}: {e}"
            if any(w in text for w in ("Validation failure", "link", "Shader compile failure")):
                text += (f" [shader build failed with MAX_N_LIGHTS={self.pr.renderer.MAX_N_LIGHTS} per light "
                         f"type; GL_MAX_FRAGMENT_UNIFORM_COMPONENTS="
                         f"{self.info.get('gl', {}).get('max_fragment_uniform_components', '?')}]")
            lines = [ln for ln in text.splitlines() if ln.strip()]
            short = "\n".join(lines[:6]) + (f"\n... ({len(lines) - 6} more lines)" if len(lines) > 6 else "")
            out["error"] = short[:2000]
            self.failures.append({"where": where, "error": short[:2000],
                                  "handled": "recorded; configuration has no pyrender number",
                                  "traceback_tail": traceback.format_exc().splitlines()[-3:]})
        finally:
            if r is not None:
                try:
                    r.delete()
                except Exception:
                    pass
        return out


# --------------------------------------------------------------------------- report

def plot(records: list[dict], path: str, renderer: str) -> None:
    """Wall ms per frame against light count: one panel per scenario and size, a line each
    for rawk (light pre-pass), rawk's forward baseline and pyrender (absent where it failed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    frames = [r for r in records if r.get("kind") == "frame" and r["scenario"] in ("same", "local")]
    panels = sorted({(r["scenario"], tuple(r["size"])) for r in frames}, key=lambda k: (k[0] != "same", k[1]))
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter, ScalarFormatter
    cols = min(2, len(panels))
    rows_n = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.6 * cols, 3.4 * rows_n), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, (scenario, size) in zip(axes.flat, panels):
        rows = sorted((r for r in frames if r["scenario"] == scenario and tuple(r["size"]) == size),
                      key=lambda r: r["lights"])
        for label, get in (("rawk (pre-pass)", lambda r: r["rawk"]["ms"]),
                           ("rawk forward", lambda r: (r.get("rawk_forward") or {}).get("ms")),
                           ("pyrender", lambda r: (r.get("pyrender") or {}).get("ms"))):
            pts = [(r["lights"], get(r)) for r in rows if get(r)]
            if pts:
                ax.plot(*zip(*pts), marker="o", label=label)
        ax.set(xscale="log", yscale="log", xlabel="lights", ylabel="ms per frame",
               title=f"{scenario} lights, {size[0]}x{size[1]}")
        ax.set_xticks([r["lights"] for r in rows])
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"peer scene on {renderer}; colour + depth read back each frame", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def size_arg(text: str) -> tuple[int, int]:
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None


def emit(record: dict, records: list) -> None:
    records.append(record)
    print(json.dumps(record), flush=True)


def fmt(x, digits=1) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def table(records: list[dict], peer_missing: str | None) -> str:
    rows = []
    head = ("scenario", "lights", "size", "rawk ms", "rawk gpu ms", "pyrender ms", "ratio", "note")
    for rec in records:
        if rec.get("kind") != "frame":
            continue
        pr = rec.get("pyrender") or {}
        note = pr.get("note", "")
        if pr.get("error"):
            note = ("pyrender: shader fails to build" if "shader build failed" in pr["error"]
                    else "pyrender: " + pr["error"].splitlines()[0][:60])
        if rec.get("rawk_forward"):
            note = "; ".join(x for x in (f"rawk forward {fmt(rec['rawk_forward']['ms'])} ms", note) if x)
        if rec["scenario"] == "shadows":
            note = "; ".join(x for x in (f"rawk maps/frame {fmt(rec['rawk'].get('shadow_maps_rendered_per_frame'), 0)}",
                                         note) if x)
        rows.append((rec["scenario"] + (f" ({rec['cache']})" if rec.get("cache") else ""),
                     str(rec["lights"]), "x".join(map(str, rec["size"])), fmt(rec["rawk"]["ms"]),
                     fmt(rec["rawk"].get("gpu_ms_total")), fmt(pr.get("ms")),
                     fmt(rec.get("ratio"), 2), note))
    for rec in records:
        if rec.get("kind") == "throughput":
            pr = rec.get("pyrender") or {}
            rows.append(("throughput fps", str(rec["lights"]), "x".join(map(str, rec["size"])),
                         fmt(rec["rawk"]["fps"], 2) + " fps", "", fmt(pr.get("fps"), 2) + (" fps" if pr.get("fps") else ""),
                         fmt(rec.get("ratio"), 2), pr.get("error", "").splitlines()[0][:70] if pr.get("error") else ""))
    widths = [max(len(r[i]) for r in rows + [head]) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
    out = [line(head), line(tuple("-" * w for w in widths))] + [line(r) for r in rows]
    out.append("ratio = pyrender ms / rawk ms (throughput: rawk fps / pyrender fps); > 1: rawk faster.")
    if peer_missing:
        out.append(f"pyrender is missing ({peer_missing}): rawk's numbers only.")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=size_arg, nargs="+", default=[(640, 480), (1920, 1080)])
    ap.add_argument("--lights", type=int, nargs="+", default=[4, 64, 1024])
    ap.add_argument("--frames", type=int, default=10, help="timed frames per configuration")
    ap.add_argument("--warmup", type=int, default=3,
                    help="untimed frames first (rawk's shadow runs use at least 2: warm from frame 2 on)")
    ap.add_argument("--warmup-s", type=float, default=1.0,
                    help="and at least this many seconds of warm-up (GPU clocks come up under load)")
    ap.add_argument("--shadows", action="store_true", help="also run the 16-shadowed-lights scenario")
    ap.add_argument("--shadow-resolution", type=int, default=512, help="rawk cube face size")
    ap.add_argument("--throughput-sizes", type=size_arg, nargs="+", default=[(256, 256), (640, 480)])
    ap.add_argument("--throughput-frames", type=int, default=30)
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--no-pyrender", action="store_true", help="rawk only")
    ap.add_argument("--scenarios", nargs="+", choices=("same", "local"), default=["same", "local"])
    ap.add_argument("--set", dest="rawk_set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra rawk setting (repeatable)")
    ap.add_argument("--rawk-outputs", default="color,depth",
                    help="what rawk reads back each frame (pyrender: colour and depth)")
    ap.add_argument("--forward", action="store_true",
                    help="also time rawk's forward baseline (pipeline=forward) in the same/local runs")
    ap.add_argument("--plot", metavar="PNG", help="ms per frame against light count (needs matplotlib)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gpu", type=int, help="EGL device index for both renderers")
    ap.add_argument("--save-images", metavar="DIR", help="write the last frame of each run as PNG")
    ap.add_argument("--plot-from", metavar="OUTPUT",
                    help="only draw --plot from an earlier run's output (its JSON lines), then exit")
    args = ap.parse_args(argv)
    if args.plot_from:
        if not args.plot:
            ap.error("--plot-from needs --plot PNG")
        lines = Path(args.plot_from).read_text().splitlines()
        records = [json.loads(ln) for ln in lines if ln.startswith("{")]
        info = next((r for r in records if r.get("kind") == "info"), {})
        plot(records, args.plot, info.get("rawk", {}).get("GL_RENDERER", "?"))
        return 0
    args.rawk_set = parse_assignments(args.rawk_set)
    args.rawk_outputs = tuple(args.rawk_outputs.split(","))

    peer, peer_missing = None, None
    if args.no_pyrender:
        peer_missing = "--no-pyrender"
    else:
        try:
            peer = Peer(args.gpu)
        except Exception as e:   # ImportError, or pyglet/PyOpenGL failing to load
            peer_missing = f"{type(e).__name__}: {e}"
            print(f"pyrender is missing ({peer_missing}); printing rawk's numbers only",
                  file=sys.stderr, flush=True)

    geo = build_geometry()
    items, palette = layout(args.seed)
    tris = triangle_count(geo, items)
    commit = os.environ.get("RAWK_COMMIT") or subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
        cwd=Path(__file__).resolve().parent).stdout.strip()
    records: list[dict] = []
    common = {"triangles": tris, "objects": len(items) - 1, "frames": args.frames, "warmup": args.warmup, "warmup_s": args.warmup_s,
              "seed": args.seed, "commit": commit}

    def save_path(tag: str, who: str) -> str | None:
        return str(Path(args.save_images) / f"{tag}_{who}.png") if args.save_images else None

    def ratio(a, b):
        return round(a / b, 3) if a and b else None

    for scenario in args.scenarios:
        for n in args.lights:
            for size in args.sizes:
                tag = f"{scenario}_{n}_{size[0]}x{size[1]}"
                scene = rawk_scene(geo, items, palette, scenario, n, args.seed)
                rk = time_rawk(args, scene, size, scenario, save=save_path(tag, "rawk"))
                fw = time_rawk(args, scene, size, scenario, extra={"pipeline": "forward"}) if args.forward else None
                pr = peer.run(args, geo, items, palette, scenario, n, size, frames=args.frames,
                              save=save_path(tag, "pyrender")) if peer else None
                emit({"kind": "frame", "scenario": scenario, "lights": n, "size": list(size),
                      "rawk_radius": LOCAL_RADIUS if scenario == "local" else SAME_RADIUS,
                      "rawk": rk, "pyrender": pr, "ratio": ratio(pr and pr.get("ms"), rk["ms"]),
                      **({"rawk_forward": fw} if fw else {}), **common}, records)

    if args.shadows:
        n = SHADOW_LIGHTS
        for size in args.sizes:
            tag = f"shadows_{size[0]}x{size[1]}"
            scene = rawk_scene(geo, items, palette, "shadows", n, args.seed)
            warm = time_rawk(args, scene, size, "shadows", save=save_path(tag, "rawk"))
            base = light_intensity("shadows", n)

            def mutate(i, scene=scene):
                for light in scene.lights:   # a new light version every frame: every map re-renders
                    light.intensity = base * (1.0 + 1e-3 * (i % 2))
            cold = time_rawk(args, scene, size, "shadows", mutate=mutate)
            pr = peer.run(args, geo, items, palette, "shadows", n, size, frames=args.frames,
                          save=save_path(tag, "pyrender")) if peer else None
            for cache, rk in (("warm", warm), ("cold", cold)):
                emit({"kind": "frame", "scenario": "shadows", "cache": cache, "lights": n,
                      "size": list(size), "rawk_radius": SAME_RADIUS,
                      "rawk_shadow_resolution": args.shadow_resolution,
                      "pyrender_shadow_map": "2048x2048 per spot light, re-rendered every frame",
                      "rawk": rk, "pyrender": pr, "ratio": ratio(pr and pr.get("ms"), rk["ms"]),
                      **common}, records)

    if not args.no_throughput:
        n = 4
        for size in args.throughput_sizes:
            scene = rawk_scene(geo, items, palette, "same", n, args.seed)
            rk = rawk_throughput(args, scene, size)
            pr = peer.run(args, geo, items, palette, "same", n, size, frames=args.throughput_frames,
                          throughput=True) if peer else None
            emit({"kind": "throughput", "scenario": "same", "lights": n, "size": list(size), "rawk": rk,
                  "pyrender": pr, "ratio": ratio(rk["fps"], pr and pr.get("fps")),
                  "frames": args.throughput_frames, **{k: v for k, v in common.items() if k != "frames"}},
                 records)

    with rawk.Renderer(1, 1, gpu=args.gpu) as r:
        rawk_info = {k: r.ctx.info[k] for k in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION")}
    info = {"kind": "info", "rawk": {"version": rawk.__version__, **rawk_info,
                                     "settings": {k: v for k, v in rawk_settings(args, "same").explicit.items()}},
            "numpy": np.__version__, "python": sys.version.split()[0], **common}
    if peer:
        info["pyrender"] = {"version": peer.version(), **peer.info, "default_light_cap": peer.default_cap,
                            "patches": peer.patches + [f"pyrender.renderer.MAX_N_LIGHTS = lights of each run "
                                                       f"(default {peer.default_cap})"],
                            "failures": peer.failures}
    else:
        info["pyrender"] = {"missing": peer_missing}
    emit(info, records)

    print()
    print(f"rawk:     {rawk_info['GL_RENDERER']} ({rawk_info['GL_VERSION']})")
    if peer:
        print(f"pyrender: {peer.info.get('renderer', '?')} (pyrender {peer.version()}, numpy {np.__version__})")
    print(f"scene: {tris} triangles, {len(items) - 1} objects + plane; frames {args.frames} after "
          f"a warm-up of >= {args.warmup} frames and {args.warmup_s} s; per-frame wall-clock medians incl. colour+depth readback")
    print(table(records, peer_missing))
    if args.plot:
        plot(records, args.plot, rawk_info["GL_RENDERER"])
    if peer and peer.failures:
        print("pyrender failures:")
        for f in peer.failures:
            print(f"  [{f['where']}] {f['error'].splitlines()[0][:160]} -> {f['handled']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
