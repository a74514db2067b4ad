"""CPU time per frame of ``Renderer.draw`` (Python plus the GL calls it makes, without
waiting for the GPU) for many lights and many meshes.

    python benchmarks/cpu_cost.py [--frames 50 --size 32]

Scenes: 1 box and 1,000 point lights; 500 meshes (250 spheres, 250 boxes, each with its own
transform and material: two batches of instanced draws) and 1,000 point lights. The render
is tiny so the GPU's work is small; the context is finished after each timed call so one
frame's GPU work does not leak into the next call. On llvmpipe, draw calls do vertex work
on the calling thread, so ``draw_ms`` is an upper bound of the Python cost there;
``no_draw_ms`` is the same frame with ``VertexArray.render`` stubbed out (everything but
the draw calls' own work: Python, uniform and texture uploads, clears, queries).
"""
from __future__ import annotations

import argparse
import json

import moderngl
import numpy as np

import rawk
import timing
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
    commit = timing.commit()
    for meshes in (1, 500):
        s = scene(meshes, 1000)
        with rawk.Renderer(args.size, args.size, gpu=args.gpu) as r:
            draw = timing.frames(r, s, args.frames, warmup=5).draw_ms
            real = moderngl.VertexArray.render
            moderngl.VertexArray.render = lambda *a, **k: None
            try:
                no_draw = timing.frames(r, s, args.frames, warmup=5).draw_ms
            finally:
                moderngl.VertexArray.render = real
            print(json.dumps({"meshes": meshes, "lights": len(s.lights), "size": args.size,
                              "draw_ms": round(draw, 3),
                              "no_draw_ms": round(no_draw, 3),
                              "renderer": r.ctx.info["GL_RENDERER"], "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
