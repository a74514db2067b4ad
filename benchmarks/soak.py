"""The long soak: N frames (default 100,000) while meshes and lights come and go every few
frames, as tests/test_soak.py does for 1,000. Prints GPU bytes held and process RSS every
10,000 frames, and the growth at the end.

    python benchmarks/soak.py [--frames 100000] [--size 16]
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import rawk  # noqa: E402
from rawk.meshes import primitive  # noqa: E402
from test_soak import churn, rss_mb  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--size", type=int, default=16)
    args = ap.parse_args()
    rng = np.random.default_rng(11)
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 3, 6), target=(0, 0, 0)))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material())
    settings = rawk.Settings(**{"shadow.resolution": 64})
    with rawk.Renderer(args.size, args.size, settings=settings) as r:
        baseline = r.render(scene).stats["gpu_bytes"]
        churn(r, scene, 500, rng)
        gc.collect()
        rss0, t0 = rss_mb(), time.perf_counter()
        done = 0
        while done < args.frames:
            step = min(10_000, args.frames - done)
            end = churn(r, scene, step, rng)
            done += step
            gc.collect()
            print(json.dumps({"frames": done, "gpu_bytes": end.stats["gpu_bytes"], "baseline_gpu_bytes": baseline,
                              "rss_mb": round(rss_mb(), 1), "rss_growth_mb": round(rss_mb() - rss0, 1),
                              "seconds": round(time.perf_counter() - t0, 1)}), flush=True)


if __name__ == "__main__":
    main()
