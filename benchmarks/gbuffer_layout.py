"""G-buffer layouts (setting ``gbuffer``): GPU time per stage and error against the reference
of ``full`` and ``compact``, on the RawK demo and a glossy closed-form scene (a plane and a
sphere at specular power 2048 under three lights), at each size.

    python benchmarks/gbuffer_layout.py [--sizes 640x480 1920x1080] [--frames 10]
                                        [--scenes demo glossy] [--reference-all] [--json]

Both layouts' renderers are open at once and their frames alternate, so a shared machine's
load hits them alike: the ratios are of one run (llvmpipe's absolute times mean little).
Times are medians over the frames of each stage's GL timer, the shadow maps cached (a
steady frame). Errors are ``rawk.bench.errors`` (RMSE, max |error|, PSNR of linear
radiance) against ``rawk.bench.reference_truth``, the exact CPU reference ``rawk bench``
uses, and between the two layouts' images (``vs full``). The demo's reference costs minutes
of CPU at 1080p (about 30 s at 320x240 on two cores), so by default it is computed only up
to 640x480 for the demo; ``--reference-all`` computes it at every size.
"""
from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time

import numpy as np

import timing
import rawk
from rawk.bench import errors, reference_truth
from rawk.demo import demo_scene
from rawk.meshes import primitive
from rawk.scene import transform_matrix

LAYOUTS = ("full", "compact")
# The demo's reference is computed up to this many pixels unless --reference-all.
DEMO_REFERENCE_PIXELS = 640 * 480


def glossy_scene() -> rawk.Scene:
    """A plane and a sphere, both at specular power 2048, under three coloured point lights
    (the closed-form plane of tests/test_gbuffer_layout.py, with a sphere for every normal)."""
    camera = rawk.Camera(position=(0.0, 3.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                         fov_y=50.0, near=0.05, far=100.0)
    scene = rawk.Scene(camera=camera, ambient=(0.02, 0.02, 0.02))
    scene.add_mesh(primitive("plane", size=[40.0, 40.0]),
                   material=rawk.Material(albedo=(0.3, 0.45, 0.2), specular=(0.8, 0.7, 0.5),
                                          specular_power=2048.0))
    scene.add_mesh(primitive("sphere", radius=0.4, segments=64),
                   material=rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.9, specular_power=2048.0),
                   transform=transform_matrix((0.0, 0.4, 0.3)))
    for position, color, intensity in (((-0.6, 0.8, 0.0), (1.0, 0.1, 0.05), 1.5),
                                       ((0.7, 1.2, 0.3), (0.1, 0.2, 1.0), 1.5),
                                       ((0.0, 0.6, 1.2), (0.9, 0.9, 0.8), 1.0)):
        scene.add_light(rawk.PointLight(position=position, color=color, intensity=intensity, radius=3.0))
    return scene


SCENES = {"demo": demo_scene, "glossy": glossy_scene}


def size(text: str) -> tuple[int, int]:
    w, _, h = text.partition("x")
    return int(w), int(h)


def measure(scene: rawk.Scene, width: int, height: int, frames: int, warmup: int,
            base: dict) -> dict[str, dict]:
    """Per layout: median stage ms, the summed median total, and the last frame's hdr."""
    settings = {layout: rawk.Settings(**base, gbuffer=layout) for layout in LAYOUTS}
    renderers = {layout: rawk.Renderer(width, height, settings=settings[layout]) for layout in LAYOUTS}
    try:
        times = {layout: {} for layout in LAYOUTS}
        totals = {layout: [] for layout in LAYOUTS}
        hdr = {}
        for i in range(warmup + frames):
            for layout, r in renderers.items():
                frame = r.render(scene)
                if i >= warmup:
                    ms = frame.stats["gpu_ms"]
                    for stage, v in ms.items():
                        times[layout].setdefault(stage, []).append(v)
                    totals[layout].append(sum(ms.values()))
                hdr[layout] = frame.hdr
        renderer = renderers["full"].ctx.info["GL_RENDERER"]
    finally:
        for r in renderers.values():
            r.close()
    return {layout: {"stage_ms": {k: statistics.median(v) for k, v in times[layout].items()},
                     "gpu_ms": statistics.median(totals[layout]), "hdr": hdr[layout],
                     "renderer": renderer} for layout in LAYOUTS}


def table(scene_name: str, width: int, height: int, rows: dict[str, dict]) -> str:
    stages = sorted({s for r in rows.values() for s in r["stage_ms"]},
                    key=lambda s: -max(r["stage_ms"].get(s, 0.0) for r in rows.values()))
    head = ["layout", "GPU ms"] + [f"{s} ms" for s in stages] + [
        "geometry ratio", "RMSE", "max err", "PSNR dB", "vs full RMSE", "vs full max"]
    lines = [f"{scene_name} {width}x{height}", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    base = rows["full"]["stage_ms"].get("geometry", float("nan"))
    for layout, r in rows.items():
        cells = [layout, f"{r['gpu_ms']:.2f}"] + [f"{r['stage_ms'].get(s, 0.0):.2f}" for s in stages]
        cells.append(f"{r['stage_ms'].get('geometry', float('nan')) / base:.2f}")
        if "rmse" in r:
            cells += [f"{r['rmse']:.2e}", f"{r['max_err']:.3g}", f"{r['psnr']:.1f}"]
        else:
            cells += ["(not computed)", "", ""]
        cells += [f"{r['vs_full']['rmse']:.2e}", f"{r['vs_full']['max_err']:.3g}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", nargs="+", type=size, default=[(640, 480), (1920, 1080)])
    p.add_argument("--scenes", nargs="+", choices=tuple(SCENES), default=list(SCENES))
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--preset", default="balanced")
    p.add_argument("--reference-all", action="store_true",
                   help="the demo's reference at every size (minutes of CPU at 1080p)")
    p.add_argument("--json", action="store_true", help="also one JSON line per layout")
    args = p.parse_args()
    header = None
    for name in args.scenes:
        scene = SCENES[name]()
        for width, height in args.sizes:
            truth = None
            if name != "demo" or args.reference_all or width * height <= DEMO_REFERENCE_PIXELS:
                t0 = time.perf_counter()
                truth = reference_truth(scene, width, height)
                print(f"# {name} {width}x{height}: reference {time.perf_counter() - t0:.1f} s",
                      file=sys.stderr)
            rows = measure(scene, width, height, args.frames, args.warmup, {"preset": args.preset})
            for layout, r in rows.items():
                r["vs_full"] = errors(r["hdr"].astype(np.float64), rows["full"]["hdr"].astype(np.float64))
                if truth is not None:
                    r.update(errors(r["hdr"].astype(np.float64), truth.hdr))
            if header is None:
                header = (f"# {rows['full']['renderer']}, commit {timing.commit()}, "
                          f"{datetime.date.today().isoformat()}, preset={args.preset}, "
                          f"{args.frames} frames (median), layouts alternating")
                print(header)
            print()
            print(table(name, width, height, rows))
            if args.json:
                for layout, r in rows.items():
                    out = {k: v for k, v in r.items() if k != "hdr"}
                    print(json.dumps({"scene": name, "width": width, "height": height, "gbuffer": layout,
                                      "commit": timing.commit(), **out}))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
