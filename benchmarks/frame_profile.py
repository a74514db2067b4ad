"""Where the wall time of one ``Renderer.render`` goes, on the peer benchmark's scene (4
same lights): Python's ``draw`` (GL calls issued, GPU not waited for; keeping the slots the
outputs read, as ``render`` does), the wait for the GPU (``finish``), and each output read
back into its Frame array (``Renderer.read``, one output at a time: ``render`` is ``draw``
then ``read``); then the Python functions ``draw`` spends its time in (cProfile, by own
time).

    python benchmarks/frame_profile.py [--sizes 640x480 1920x1080] [--lights 4]
                                       [--frames 30] [--outputs color,depth] [--top 15]

One JSON line per size (median ms over the timed frames), then the profile as text. The
parts are timed apart (a finish between ``draw`` and the reads), so their sum is an upper
bound of ``render``'s own wall time (``render_ms``, timed in the same run), where Python
and the GPU overlap.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import statistics
import time

import rawk
import peer
import timing

# The slot each output is read from (the well-known slots of rawk.stages.slots): what the
# draw keeps, as render's does.
SLOTS = {"color": "color", "hdr": "hdr", "depth": "depth", "normal": "gbuffer.normal",
         "albedo": "gbuffer.albedo", "instance": "gbuffer.instance", "semantic": "gbuffer.instance"}


def parts(r: rawk.Renderer, scene: rawk.Scene, outputs, frames: int, warmup: int = 3) -> dict:
    keep = sorted({SLOTS[name] for name in outputs})
    rows: dict[str, list[float]] = {}
    warming = peer.WarmUp(warmup, 1.0)      # GPU clocks come up under load
    while warming():
        r.render(scene, outputs=outputs)

    def note(key, t0):
        t = time.perf_counter()
        rows.setdefault(key, []).append((t - t0) * 1e3)
        return t

    for i in range(warmup + frames):
        t0 = time.perf_counter()
        r.draw(scene, keep=keep)
        t = note("draw", t0)
        r.ctx.finish()
        t = note("finish", t)
        for name in outputs:
            r.read(scene, outputs=(name,))
            t = note(f"read {name}", t)
        if i < warmup:
            rows.clear()
    out = {k: round(statistics.median(v), 3) for k, v in rows.items()}
    walls = []
    for i in range(warmup + frames):
        t0 = time.perf_counter()
        frame = r.render(scene, outputs=outputs)
        if i >= warmup:
            walls.append((time.perf_counter() - t0) * 1e3)
    out["render_ms"] = round(statistics.median(walls), 3)
    out["gpu_ms"] = {k: round(v, 3) for k, v in frame.stats["gpu_ms"].items()}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=peer.size_arg, nargs="+", default=[(640, 480), (1920, 1080)])
    ap.add_argument("--lights", type=int, default=4)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--outputs", default="color,depth")
    ap.add_argument("--top", type=int, default=15, help="functions shown in the profile")
    ap.add_argument("--set", dest="rawk_set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    args.rawk_set = peer.parse_assignments(args.rawk_set)
    args.shadow_resolution = 512
    outputs = tuple(args.outputs.split(","))
    geo = peer.build_geometry()
    items, palette = peer.layout(0)
    scene = peer.rawk_scene(geo, items, palette, "same", args.lights, 0)
    for size in args.sizes:
        with rawk.Renderer(*size, settings=peer.rawk_settings(args, "same")) as r:
            row = parts(r, scene, outputs, args.frames)
            keep = sorted({SLOTS[name] for name in outputs})
            print(json.dumps({"size": list(size), "lights": args.lights, "outputs": list(outputs),
                              "renderer": r.ctx.info["GL_RENDERER"], "commit": timing.commit(), **row}))
            if size == args.sizes[0]:
                prof = cProfile.Profile()
                prof.enable()
                for _ in range(args.frames):
                    r.draw(scene, keep=keep)
                prof.disable()
                r.ctx.finish()
                text = io.StringIO()
                pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(args.top)
                print(f"# cProfile of {args.frames} draw() calls at {size[0]}x{size[1]}")
                print(text.getvalue())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
