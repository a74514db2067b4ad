"""What each dataset output costs: the RawK demo rendered with colour alone, then colour
plus one output, and with every output, through ``Renderer.render`` (draw, read back,
convert).

    python benchmarks/output_cost.py [--width 640 --height 480 --frames 10]

One JSON line per output set: the median wall ms of a render, the median GPU ms of the
geometry stage (where the instance target is drawn), the bytes of the arrays returned and the
GPU bytes held. Only what is asked for is paid for: the ``color`` line is the baseline.
Modes take turns ``--repeat`` times so a shared machine's load hits them alike.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import timing
import rawk
from rawk.demo import demo_scene

SETS = (("color",), ("color", "depth"), ("color", "normal"), ("color", "albedo"),
        ("color", "instance"), ("color", "semantic"),
        ("color", "depth", "normal", "albedo", "instance", "semantic"))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    scene = demo_scene()
    runs: dict[tuple, list] = {s: [] for s in SETS}
    with rawk.Renderer(args.width, args.height) as r:
        for s in SETS:      # warm: programs built, targets allocated once
            r.render(scene, outputs=s)
        for _ in range(args.repeat):
            for s in SETS:
                for _ in range(args.frames):
                    t0 = time.perf_counter()
                    frame = r.render(scene, outputs=s)
                    wall = (time.perf_counter() - t0) * 1e3
                    returned = sum(getattr(frame, n).nbytes for n in s)
                    runs[s].append((wall, frame.stats["gpu_ms"].get("geometry", 0.0), returned,
                                    frame.stats["gpu_bytes"]))
        renderer = r.ctx.info["GL_RENDERER"]
    base = statistics.median(w for w, *_ in runs[SETS[0]])
    for s in SETS:
        wall = statistics.median(w for w, *_ in runs[s])
        print(json.dumps({"outputs": list(s), "width": args.width, "height": args.height,
                          "wall_ms": round(wall, 2), "over_color_ms": round(wall - base, 2),
                          "geometry_gpu_ms": round(statistics.median(g for _, g, *_ in runs[s]), 3),
                          "returned_bytes": runs[s][0][2], "gpu_bytes": runs[s][0][3],
                          "renderer": renderer, "commit": timing.commit()}))


if __name__ == "__main__":
    main()
