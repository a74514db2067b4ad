"""The light pass three ways on one scene: per-light boxes (`gs`), CPU-binned tiles (`tiled`)
and the GL 4.3 compute pass (`compute`), for the same N lights covering the whole screen
(`same`) and small local lights (`local`).

    python benchmarks/compute_lights.py [--sizes 1920x1080 640x480] [--lights 4 64 256 1024]
                                        [--scenarios same local] [--bounds gs tiled compute]
                                        [--frames 10] [--warmup 3] [--gpu N] [--json FILE]
                                        [--compute-tiles 16 8 32]

The scene is peer.py's (a ground plane and 64 objects, 41,346 triangles; N point lights of
radius 40 m for `same`, 2 m for `local`), balanced preset with AA, bloom and skin off.
Per configuration: the median over the frames of the lighting stage's GPU time
(``frame.stats['gpu_ms']['lighting']``, GL time queries) and, in frames of their own, its
wall time: ``ctx.finish()`` before and after the stage (llvmpipe's time queries do not cover
compute dispatches reliably; the wall time is the number to read there). Prints one JSON
line per configuration, then a Markdown table with the renderer, driver, date and commit.
``--compute-tiles`` also times the compute pass with other work-group sides (`compute@8`);
`compute` is the shipped one (rawk.stages.compute.TILE), the one the ratios compare.
"""
from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import peer      # noqa: E402 - the shared scene
import timing    # noqa: E402

import rawk      # noqa: E402
from rawk.stages import compute   # noqa: E402
from rawk.stages.compute import compute_available, light_path   # noqa: E402

SHIPPED_TILE = compute.TILE


def size_arg(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    return int(w), int(h)


def settings(bounds: str) -> rawk.Settings:
    return rawk.Settings(preset="balanced", aa="none", light_bounds=bounds,
                         **{"bloom.strength": 0.0, "sss.mode": "off"})


def stage_wall_ms(r: rawk.Renderer, scene: rawk.Scene, frames: int) -> float:
    """Median wall time of the lighting stage alone: the GPU drained before it starts and
    waited for after it ends."""
    stage = r.stage("lighting")
    walls: list[float] = []
    plain = stage.execute

    def timed(io) -> None:
        r.ctx.finish()
        t0 = time.perf_counter()
        plain(io)
        r.ctx.finish()
        walls.append((time.perf_counter() - t0) * 1e3)

    stage.execute = timed
    try:
        for _ in range(frames):
            r.draw(scene)
            r.ctx.finish()
    finally:
        del stage.execute         # the class's method again
    return statistics.median(walls)


def measure(args, scene, size, label: str) -> dict:
    bounds, _, tile = label.partition("@")
    compute.TILE = int(tile) if tile else SHIPPED_TILE    # read at each dispatch
    try:
        with rawk.Renderer(*size, settings=settings(bounds), gpu=args.gpu) as r:
            t = timing.frames(r, scene, args.frames, warmup=args.warmup)
            wall = stage_wall_ms(r, scene, args.frames)
            return {"gpu_ms": round(t.gpu_ms.get("lighting", 0.0), 3), "wall_ms": round(wall, 3),
                    "frame_gpu_ms": round(t.gpu_total_ms, 3), "path": light_path(r.ctx, r.settings),
                    "tile": compute.TILE if bounds == "compute" else None}
    finally:
        compute.TILE = SHIPPED_TILE


def fmt(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.3g}" if x < 10 else f"{x:.1f}"


def ratio(a: float | None, b: float | None) -> str:
    return f"{a / b:.2f}x" if a and b else "-"


def table(records: list[dict], bounds: list[str]) -> str:
    head = ["size", "scenario", "lights"]
    for key in ("gpu_ms", "wall_ms"):
        head += [f"{b} {key.replace('_ms', '')} ms" for b in bounds]
    extra = [b for b in bounds if b != "compute"] if "compute" in bounds else []   # against the shipped tile
    head += [f"{b}/compute wall" for b in extra] + [f"{b}/compute gpu" for b in extra]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    keyed: dict[tuple, dict] = {}
    for rec in records:
        keyed.setdefault((tuple(rec["size"]), rec["scenario"], rec["lights"]), {})[rec["light_bounds"]] = rec
    for (size, scenario, n), by in keyed.items():
        cells = [f"{size[0]}x{size[1]}", scenario, str(n)]
        for key in ("gpu_ms", "wall_ms"):
            cells += [fmt(by[b][key]) if b in by else "-" for b in bounds]
        c = by.get("compute")
        cells += [ratio(by[b]["wall_ms"], c["wall_ms"]) if c and b in by else "-" for b in extra]
        cells += [ratio(by[b]["gpu_ms"], c["gpu_ms"]) if c and b in by else "-" for b in extra]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=size_arg, nargs="+", default=[(1920, 1080), (640, 480)])
    ap.add_argument("--lights", type=int, nargs="+", default=[4, 64, 256, 1024])
    ap.add_argument("--scenarios", nargs="+", choices=("same", "local"), default=["same", "local"])
    ap.add_argument("--bounds", nargs="+", choices=("gs", "tiled", "compute", "fullscreen"),
                    default=["gs", "tiled", "compute"])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gpu", type=int)
    ap.add_argument("--json", help="also write the JSON lines to this file")
    ap.add_argument("--compute-tiles", type=int, nargs="+", default=[SHIPPED_TILE],
                    help="work-group sides of the compute pass to time (3..32: at most 1,024 invocations)")
    args = ap.parse_args(argv)
    if "compute" in args.bounds:
        at = args.bounds.index("compute") + 1
        extra = [f"compute@{t}" for t in args.compute_tiles if t != SHIPPED_TILE]
        args.bounds = args.bounds[:at] + extra + args.bounds[at:]
    commit = timing.commit()
    geo = peer.build_geometry()
    items, palette = peer.layout(args.seed)
    records: list[dict] = []
    out = open(args.json, "w") if args.json else None
    info = {}
    for size in args.sizes:
        for scenario in args.scenarios:
            for n in args.lights:
                scene = peer.rawk_scene(geo, items, palette, scenario, n, args.seed)
                for bounds in args.bounds:
                    rec = {"size": list(size), "scenario": scenario, "lights": n, "light_bounds": bounds,
                           **measure(args, scene, size, bounds), "commit": commit}
                    records.append(rec)
                    line = json.dumps(rec)
                    print(line, flush=True)
                    if out:
                        out.write(line + "\n")
    if out:
        out.close()
    with rawk.Renderer(8, 8, gpu=args.gpu) as r:
        info = {k: r.ctx.info[k] for k in ("GL_RENDERER", "GL_VERSION", "GL_VENDOR")}
        info["compute"] = compute_available(r.ctx)
    print()
    print(f"renderer: {info['GL_RENDERER']} ({info['GL_VENDOR']}); driver: {info['GL_VERSION']}; "
          f"compute shaders: {'yes' if info['compute'] else 'no (compute ran gs)'}")
    print(f"date: {datetime.date.today().isoformat()}; commit: {commit}; frames: {args.frames} "
          f"(+{args.warmup} warm-up), medians")
    print(f"command: python benchmarks/compute_lights.py {' '.join(sys.argv[1:])}".rstrip())
    print()
    print("Lighting stage, ms (gpu: GL time queries; wall: finish before and after the stage). "
          "x/compute > 1: compute is faster.")
    print()
    print(table(records, args.bounds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
