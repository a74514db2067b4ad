"""The ``rawk`` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .errors import ContextError, RawkError, SceneError, SettingsError

# Distinct exit codes so scripts can tell what went wrong.
EXIT_SCENE, EXIT_SETTINGS, EXIT_GPU, EXIT_OTHER = 2, 3, 4, 1


class _ArgumentError(SettingsError):
    """A command-line argument argparse refused."""


class _Parser(argparse.ArgumentParser):
    """argparse with rawk's one-line errors and the settings exit code, not its usage text."""

    def error(self, message: str):
        # "argument --width: ..." names the flag as every other rawk error names its field.
        raise _ArgumentError(message.removeprefix("argument "))


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def _gpus(text: str) -> list[int]:
    try:
        values = [int(t) for t in text.split(",")]
    except ValueError:
        values = [-1]
    if any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected device indices like 0,1, got {text}")
    return values


def _scene_arguments(p: argparse.ArgumentParser) -> None:
    """What ``render`` and ``view`` share: the scene, the image size and the settings."""
    p.add_argument("scene", nargs="?", help="scene JSON or a model file (default: the RawK demo)")
    p.add_argument("--width", type=_positive, default=1280)
    p.add_argument("--height", type=_positive, default=720)
    p.add_argument("--preset", help="fast | balanced | reference")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting (repeatable); see the README's settings table")
    p.add_argument("--root", metavar="DIR", help="confine every file a scene or job names "
                   "(scene files, meshes, textures) to DIR, symlinks followed: for rendering "
                   "scenes that others send")


def _parser() -> argparse.ArgumentParser:
    from .bench import FRAMES, WARMUP
    p = _Parser(prog="rawk", description="Light pre-pass deferred lighting, "
                                "ellipsoidal shadows and screen-space skin (RawK) for Python.")
    p.add_argument("--version", action="version", version=f"rawk {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback on errors, and "
                   "warnings (numpy's, the libraries') also when the command succeeds")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene headless (EGL) to PNG / HDR / depth")
    _scene_arguments(r)
    r.add_argument("-o", "--output", required=True, help="PNG file for the display colour")
    r.add_argument("--hdr", help="linear radiance before post effects (.npy, or .exr with OpenEXR)")
    r.add_argument("--depth", help="linear view depth, inf where nothing was hit (.npy or .exr), "
                   "or a 16-bit PNG of millimetres (0: nothing hit or past 65.535 m)")
    r.add_argument("--normal", help="world-space unit normals, float32 HxWx3, 0 where nothing "
                   "was hit (.npy or .exr)")
    r.add_argument("--albedo", help="linear base colour, float32 HxWx3, 0 where nothing was hit "
                   "(.npy or .exr)")
    r.add_argument("--instance", help="int32 mesh ids (the scene's \"id\"s), -1 where nothing "
                   "was hit (.npy, or a 16-bit PNG of the int16 bits: 65535 is -1)")
    r.add_argument("--semantic", help="int32 label ids of the meshes' \"label\"s (table in "
                   "--meta), -1 where nothing was hit (.npy or PNG as --instance)")
    r.add_argument("--meta", metavar="JSON", help="the frame's camera (K, cam_to_world and "
                   "world_to_cam in OpenCV and OpenGL axes, near, far, size, projection), "
                   "the instance and label tables and the device")
    r.add_argument("--reference", action="store_true",
                   help="the exact shading model on the CPU (ray-cast visibility, no approximations)")
    r.add_argument("--gpu", type=int, help="CUDA device index (nvidia-smi / CUDA_VISIBLE_DEVICES "
                   "order), matched to its EGL device; without CUDA ids, the EGL device index "
                   "(rawk info lists both)")
    r.add_argument("--stats", action="store_true", help="print the frame's stats as JSON")
    r.add_argument("--strict-gl", action="store_true", help="check glGetError after every stage")

    v = sub.add_parser("view", help="open a window: orbit/fly camera, keys for every setting, "
                       "GPU timings on screen (H: help)")
    _scene_arguments(v)
    v.add_argument("--frames", type=_positive, metavar="N",
                   help="show N frames, then exit (the animation advances 1/60 s a frame)")
    v.add_argument("--screenshot", metavar="PNG",
                   help="where K / F12 save the window as shown (default rawk-NNNN.png); "
                   "with --frames, the last frame is saved there")
    v.add_argument("--no-overlay", action="store_true",
                   help="start with the text overlay hidden (O shows it): screenshots are then "
                   "exactly the rendered colour")

    b = sub.add_parser("bench", help="GPU time per stage and error against the exact reference, "
                       "for the presets and one-knob sweeps")
    b.add_argument("scene", nargs="?", help="scene JSON or a model file (default: the RawK demo)")
    b.add_argument("--width", type=_positive, default=320)
    b.add_argument("--height", type=_positive, default=180)
    b.add_argument("--frames", type=_positive, default=FRAMES,
                   help=f"timed frames per configuration, after {WARMUP} untimed; GPU ms are "
                   "their median (default %(default)s)")
    b.add_argument("--json", action="store_true", help="one JSON line per configuration")
    b.add_argument("--plot", metavar="PNG", help="error against time, the Pareto front marked; "
                   "with --no-reference, time per configuration (needs matplotlib)")
    b.add_argument("--no-reference", action="store_true", help="times only, no error columns")
    b.add_argument("--gpu", type=int, help="EGL device index")

    j = sub.add_parser("batch", help="render the frames of a JSON-lines job file (one frame a "
                       "line), skipping those a previous run finished")
    j.add_argument("jobs", help='one JSON object a line: {"scene": FILE or {...}, "out": PNG, "hdr": '
                   '.npy/.exr, "depth": .npy/.exr, "camera": {...}, "settings": {...}, "width": W, '
                   '"height": H}; scene files are relative to the job file')
    j.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: the jobs' output paths are relative to it; it holds manifest.jsonl")
    j.add_argument("--workers", type=_positive, metavar="N",
                   help="worker processes, or Ray actors with --ray (default: 1, one per --gpus entry, "
                   "or with --ray one per GPU, else per CPU)")
    j.add_argument("--gpus", type=_gpus, metavar="0,1",
                   help="CUDA device indices (this process's CUDA numbering, CUDA_VISIBLE_DEVICES "
                   "applied), each matched to its EGL device; where no EGL device reports a CUDA "
                   "device, EGL device indices. Worker i uses the (i mod n)th. Ray actors use the "
                   "GPU Ray assigns them, matched the same way")
    j.add_argument("--ray", nargs="?", const=True, metavar="ADDRESS",
                   help="render on Ray actors: a local Ray instance, or the cluster at ADDRESS "
                   "(put --ray after JOBS, or write --ray=ADDRESS)")
    j.add_argument("--root", metavar="DIR", help="confine every file a scene or job names "
                   "(scene files, meshes, textures) to DIR, symlinks followed: for rendering "
                   "scenes that others send")
    j.add_argument("--worker-timeout", type=float, default=None, metavar="SECONDS",
                   help="a local worker that sends no heartbeat for this long (stopped, or hung "
                   "in the driver) is killed and its frames go to the others (default 60; "
                   "heartbeats come every second)")
    j.add_argument("--width", type=_positive, default=1280, help="frame width of jobs that give none")
    j.add_argument("--height", type=_positive, default=720, help="frame height of jobs that give none")
    j.add_argument("--preset", help="fast | balanced | reference (under each job's settings)")
    j.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting for every job (repeatable; a job's own settings win)")

    sub.add_parser("info", help="the EGL devices (vendor, renderer, CUDA device, PCI bus id), GL "
                   "vendor, renderer, version, limits, the shadow path auto picks and the light "
                   "path that runs")
    return p


def _load_scene(path: str | None, root: str | None = None):
    from .demo import demo_scene
    from .scene import Scene
    if path is None:
        return demo_scene()
    if Path(path).suffix.lower() == ".json":
        return Scene.load(path, root=root)
    return Scene.for_model(path)


def _settings(args):
    """The settings of ``--preset`` and ``--set`` (one parser for every command)."""
    from .settings import Settings, parse_assignments
    overrides = parse_assignments(args.set)
    if args.preset is not None:
        overrides = {"preset": args.preset, **overrides}
    return Settings.from_dict(overrides)


def _render(args) -> int:
    import json

    from .outputs import DEPTH_PNG_SCALE, FILE_TYPES, encode, for_file, require_exr
    from .paths import OutputPlan, write_real
    from .renderer import Renderer

    settings = _settings(args)
    # Frame output -> the file asked for (the colour is always written).
    files = {"color": args.output, **{name: getattr(args, name) for name in FILE_TYPES
                                      if name != "color" and getattr(args, name) is not None}}
    plan, real = OutputPlan(), {}
    for name, value in files.items():   # fail on a bad output before rendering
        flag = "--output" if name == "color" else f"--{name}"
        suffix = Path(value).suffix.lower()
        if suffix not in FILE_TYPES[name]:
            raise RawkError(f"{flag} {value}: expected {' or '.join(FILE_TYPES[name])}")
        if suffix == ".exr":
            require_exr()
        real[name] = plan.add(value, flag)
    if args.meta is not None:
        real["meta"] = plan.add(args.meta, "--meta")
    scene = _load_scene(args.scene, args.root)
    device = None
    if args.reference:
        from .reference import render_reference
        frame = render_reference(scene, args.width, args.height, settings=settings)
    else:
        from .devices import egl_device_for
        device = egl_device_for(args.gpu)
        with Renderer(args.width, args.height, settings=settings, gpu=device.index,
                      strict_gl=args.strict_gl) as r:
            # Only what is written is read back.
            frame = r.render(scene, outputs=list(files))
    encoded = {real[name]: encode(Path(p), for_file(name, Path(p), getattr(frame, name)))
               for name, p in files.items()}
    if args.meta is not None:
        meta = {**frame.meta, "files": files, "depth_png_scale": DEPTH_PNG_SCALE,
                "renderer": frame.stats.get("renderer"),
                "device": None if device is None else device.as_dict()}
        encoded[real["meta"]] = (json.dumps(meta, indent=1) + "\n").encode()
    write_real(encoded)   # every file or none
    if args.stats:
        print(json.dumps(frame.stats, default=str))
    return 0


def _view(args) -> int:
    from .viewer import view
    settings = _settings(args)
    # No scene: the viewer opens the demo with its lights moving.
    scene = None if args.scene is None else _load_scene(args.scene, args.root)
    view(scene, settings, args.width, args.height, frames=args.frames,
         screenshot=args.screenshot, overlay=not args.no_overlay)
    return 0


def _bench(args) -> int:
    import json
    import sys

    from . import bench
    if args.plot:                 # before the scene and the minutes of rendering
        bench.require_plot(args.plot)
    scene = _load_scene(args.scene)
    rows = []
    for row in bench.run(scene, args.width, args.height, frames=args.frames,
                         reference=not args.no_reference, gpu=args.gpu):
        rows.append(row)
        if args.json:
            print(json.dumps(row), flush=True)
    if not args.json:
        front = "" if args.no_reference else "; '*': on the Pareto front"
        print(f"{rows[0]['renderer']}, {args.width}x{args.height}, median GPU ms of "
              f"{args.frames} frames{front}; '{bench.NO_EFFECT}': renders what balanced renders")
        print(bench.table(rows))
    if args.plot:
        bench.plot(rows, args.plot)
    sys.stdout.flush()
    return 0


def _batch(args) -> int:
    import time

    from .batch import MANIFEST, render_many

    t0 = time.perf_counter()
    results = render_many(args.jobs, args.out, workers=args.workers, gpus=args.gpus, ray=args.ray,
                          width=args.width, height=args.height, settings=_settings(args),
                          progress=sys.stderr.isatty(), root=args.root,
                          worker_timeout=args.worker_timeout)
    done = [r.skipped for r in results]
    rendered, seconds = done.count(False), time.perf_counter() - t0
    print(f"{rendered} frames rendered ({rendered / seconds:.2f} frames/s), {done.count(True)} "
          f"skipped as finished; manifest: {Path(args.out) / MANIFEST}")
    return 0


def _info(args) -> int:
    from .context import create_headless
    from .devices import egl_devices
    from .meshes import primitive
    from .renderer import Renderer
    from .scene import Camera, Material, PointLight, Scene
    print("EGL devices (index: the EGL device index; cuda: the CUDA ordinal the driver reports):")
    for d in egl_devices():
        vendor, renderer = d.vendor, d.renderer
        if renderer is None:       # no EGL_EXT_device_query_name: ask GL on that device
            try:
                ctx = create_headless(d.index)
                vendor, renderer = ctx.info["GL_VENDOR"], ctx.info["GL_RENDERER"]
                ctx.release()
            except ContextError as e:
                renderer = f"(no GL context: {e})"
        extras = [f"cuda {d.cuda_device}" if d.cuda_device is not None else "no CUDA id"]
        extras += [f"pci {d.pci_bus_id}"] * bool(d.pci_bus_id)
        extras += [d.drm_device or d.render_node or ""] * bool(d.drm_device or d.render_node)
        print(f"  {d.index}: {vendor} / {renderer} ({', '.join(extras)})")
    with Renderer(8, 8) as r:
        for key in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION", "GL_MAX_TEXTURE_SIZE",
                    "GL_MAX_VIEWPORT_DIMS", "GL_MAX_ARRAY_TEXTURE_LAYERS",
                    "GL_MAX_GEOMETRY_OUTPUT_VERTICES", "GL_MAX_DRAW_BUFFERS"):
            print(f"{key}: {r.ctx.info.get(key)}")
        # shadow.path=auto: calibrated on first use and remembered per GL_RENDERER.
        probe = Scene(camera=Camera(position=(0, 2, 4), target=(0, 0, 0)))
        probe.add_mesh(primitive("plane", size=[4, 4]), material=Material())
        probe.add_light(PointLight(position=(0, 1, 0), radius=2, shadows=True))
        print(f"shadow.path auto: {r.render(probe).stats['shadow_path']}")
        # light_bounds=compute needs GL 4.3; without it the box path runs.
        from .context import compute_available
        from .stages.compute import light_path
        print(f"compute shaders (GL 4.3): {'yes' if compute_available(r.ctx) else 'no'}")
        print(f"light path: {light_path(r.ctx, r.settings)} (light_bounds={r.settings.light_bounds}); "
              f"light_bounds=compute runs {light_path(r.ctx, r.settings.replace({'light_bounds': 'compute'}))}")
        auto = light_path(r.ctx, r.settings.replace({"light_bounds": "auto"}))
        print(f"light_bounds auto: {'not measured yet' if auto == 'auto' else auto}")
        screen = "compute" if compute_available(r.ctx) else "fragment"
        print(f"full-screen passes: {r.settings.screen_path} (screen_path); screen_path=compute runs {screen}")
        from .screen_auto import ScreenPaths
        if not compute_available(r.ctx):
            print("screen_path auto: fragment")
        else:
            chosen = ScreenPaths(r.ctx).known()
            print("screen_path auto: " + (", ".join(f"{step} {way}" for step, way in sorted(chosen.items()))
                                          or "not measured yet"))
    return 0


def _check_values(args) -> None:
    """An empty value is a mistake (a shell variable that was not set), never a default."""
    for name, value in vars(args).items():
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str) and not v.strip():
                flag = name if name in ("scene", "jobs") else "--" + name.replace("_", "-")
                raise _ArgumentError(f"{flag}: expected a value, got an empty string")
    timeout = getattr(args, "worker_timeout", None)
    if timeout is not None and not (timeout > 0 and timeout < float("inf")):
        raise _ArgumentError(f"--worker-timeout: expected a positive number of seconds, got {timeout}")


def _report(e: BaseException) -> None:
    from .paths import show
    lines = getattr(e, "lines", None) or [str(e) if e.args else type(e).__name__]
    print(f"rawk: error: {show(lines[0], 1000)}", file=sys.stderr)
    for line in lines[1:]:
        print(f"  {show(line, 1000)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    import warnings

    from .errors import RawkWarning
    import logging
    debug = "--debug" in (sys.argv[1:] if argv is None else argv)
    if not debug:   # trimesh logs tracebacks of what it falls back from (no scipy, say)
        logging.getLogger("trimesh").addHandler(logging.NullHandler())
        logging.getLogger("trimesh").propagate = False
    code = {SceneError: EXIT_SCENE, SettingsError: EXIT_SETTINGS, ContextError: EXIT_GPU}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            args = _parser().parse_args(argv)
            _check_values(args)
            result = {"render": _render, "view": _view, "bench": _bench, "batch": _batch,
                      "info": _info}[args.command](args)
        except (RawkError, OSError, RecursionError, MemoryError) as e:
            if debug:
                for w in caught:
                    print(warnings.formatwarning(w.message, w.category, w.filename, w.lineno),
                          end="", file=sys.stderr)
                raise
            # On failure stderr holds the one error line: warnings would only bury it.
            if isinstance(e, RecursionError):
                e = SceneError("input nested too deeply")
            elif isinstance(e, MemoryError):
                e = RawkError("out of memory")
            _report(e)
            return next((c for t, c in code.items() if isinstance(e, t)), EXIT_OTHER)
    from .paths import show
    for w in caught:   # rawk's own warnings always; the libraries' only with --debug
        if issubclass(w.category, RawkWarning):
            print(f"rawk: warning: {show(w.message, 1000)}", file=sys.stderr)
        elif debug:
            print(warnings.formatwarning(w.message, w.category, w.filename, w.lineno),
                  end="", file=sys.stderr)
    return result
