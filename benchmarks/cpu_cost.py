"""CPU time per frame of ``Renderer.draw`` (Python plus the GL calls it makes, without
waiting for the GPU) for many lights and many meshes.

    python benchmarks/cpu_cost.py [--frames 50 --size 32]

Scenes: 1 box and 1,000 point lights; 500 meshes (250 spheres, 250 boxes, each with its own
transform and material: two batches of instanced draws) and 1,000 point lights. The render
is tiny so the GPU's work is small; the context is finished after each timed call so one
frame's GPU work does not leak into the next call. On llvmpipe, draw calls do vertex work
on the calling thread, so its figures are an upper bound of the Python cost.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time

import numpy as np

import rawk
from rawk.meshes import primitive
from rawk.scene import transform_matrix


def scene(meshes: int, lights: int, seed: int = 0) -> rawk.Scene:
    rng = np.random.default_rng(seed)
    s = rawk.Scene(camera=rawk.Camera((0, 12, 22), (0, 0, 0)), ambient=(0.05, 0.05, 0.05))
    shapes = (primitive("box"), primitive("sphere", segments=16))
    for i in range(meshes):
        s.add_mesh(shapes[i % 2], transform=transform_matrix(tuple(rng.uniform(-8, 8, 3))),
                   material=rawk.Material(albedo=tuple(rng.uniform(0.2, 1.0, 3)), specular=0.3))
    for _ in range(lights):
        s.add_light(rawk.PointLight(tuple(rng.uniform(-8, 8, 3)), color=tuple(rng.uniform(0.3, 1, 3)),
                                    radius=1.5))
    return s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--size", type=int, default=32)
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    for meshes in (1, 500):
        s = scene(meshes, 1000)
        with rawk.Renderer(args.size, args.size, gpu=args.gpu) as r:
            times = []
            for i in range(args.frames + 5):
                t0 = time.perf_counter()
                r.draw(s)
                dt = time.perf_counter() - t0
                r.ctx.finish()
                if i >= 5:
                    times.append(dt * 1e3)
            print(json.dumps({"meshes": meshes, "lights": len(s.lights), "size": args.size,
                              "draw_ms_median": round(statistics.median(times), 3),
                              "draw_ms_min": round(min(times), 3), "renderer": r.ctx.info["GL_RENDERER"],
                              "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
