"""The ``rawk`` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__
from .errors import ContextError, RawkError, SceneError, SettingsError

# Distinct exit codes so scripts can tell what went wrong.
EXIT_SCENE, EXIT_SETTINGS, EXIT_GPU, EXIT_OTHER = 2, 3, 4, 1


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rawk", description="Light pre-pass deferred lighting, "
                                "ellipsoidal shadows and screen-space skin (RawK) for Python.")
    p.add_argument("--version", action="version", version=f"rawk {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback on errors")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="render a scene headless (EGL) to PNG / HDR / depth")
    r.add_argument("scene", nargs="?", help="scene JSON or a model file (default: the RawK demo)")
    r.add_argument("-o", "--output", required=True, help="PNG file for the display colour")
    r.add_argument("--width", type=int, default=1280)
    r.add_argument("--height", type=int, default=720)
    r.add_argument("--hdr", help="linear radiance before post effects (.npy, or .exr with OpenEXR)")
    r.add_argument("--depth", help="linear view depth, inf where nothing was hit (.npy or .exr)")
    r.add_argument("--preset", help="fast | balanced | reference")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override one setting (repeatable); see the README's settings table")
    r.add_argument("--gpu", type=int, help="EGL device index")
    r.add_argument("--stats", action="store_true", help="print the frame's stats as JSON")

    sub.add_parser("info", help="GL vendor, renderer, version and limits")
    return p


def _load_scene(path: str | None):
    from .demo import demo_scene
    from .scene import Scene
    if path is None:
        return demo_scene()
    if Path(path).suffix.lower() == ".json":
        return Scene.load(path)
    return Scene.for_model(path)


def _render(args) -> int:
    import json

    from .outputs import write_all
    from .renderer import Renderer
    from .settings import Settings, parse_assignments

    overrides = parse_assignments(args.set)
    if args.preset:
        overrides = {"preset": args.preset, **overrides}
    settings = Settings.from_dict(overrides)
    scene = _load_scene(args.scene)
    for name in ("output", "hdr", "depth"):   # fail on a bad suffix before rendering
        value = getattr(args, name)
        if value and Path(value).suffix.lower() not in {".png"} | ({".npy", ".exr"} if name != "output" else set()):
            raise RawkError(f"--{name if name != 'output' else 'output'} {value}: expected "
                            + (".png" if name == "output" else ".npy or .exr"))
    with Renderer(args.width, args.height, settings=settings, gpu=args.gpu) as r:
        frame = r.render(scene)
    outputs = {Path(args.output): frame.color}
    if args.hdr:
        outputs[Path(args.hdr)] = frame.hdr
    if args.depth:
        outputs[Path(args.depth)] = frame.depth
    write_all(outputs)
    if args.stats:
        print(json.dumps(frame.stats, default=str))
    return 0


def _info(args) -> int:
    from .context import create_headless
    ctx = create_headless()
    for key in ("GL_VENDOR", "GL_RENDERER", "GL_VERSION", "GL_MAX_TEXTURE_SIZE",
                "GL_MAX_VIEWPORT_DIMS", "GL_MAX_GEOMETRY_OUTPUT_VERTICES", "GL_MAX_DRAW_BUFFERS"):
        print(f"{key}: {ctx.info.get(key)}")
    ctx.release()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"render": _render, "info": _info}[args.command](args)
    except (RawkError, OSError) as e:
        if args.debug:
            raise
        code = {SceneError: EXIT_SCENE, SettingsError: EXIT_SETTINGS, ContextError: EXIT_GPU}
        print(f"rawk: error: {str(e).splitlines()[0] if e.args else type(e).__name__}", file=sys.stderr)
        for line in str(e).splitlines()[1:]:
            print(f"  {line}", file=sys.stderr)
        return next((c for t, c in code.items() if isinstance(e, t)), EXIT_OTHER)
