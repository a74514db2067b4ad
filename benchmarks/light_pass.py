"""Light-pass GPU time of the RawK demo scene: GS-bounded boxes against full-screen quads,
and the CPU time per frame spent in Python for a given light count.

    python benchmarks/light_pass.py [--width 1280 --height 720 --frames 20 --lights 1000]

Prints one JSON line per configuration: median GPU ms per stage over the frames (the
first frames are discarded as warm-up) and the median Python time of `Renderer.draw`.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time

import rawk
from rawk.demo import demo_scene


def measure(r: rawk.Renderer, scene: rawk.Scene, frames: int, warmup: int = 3) -> dict:
    gpu: dict[str, list[float]] = {}
    cpu = []
    for i in range(frames + warmup):
        t0 = time.perf_counter()
        stats = r.draw(scene)
        cpu.append((time.perf_counter() - t0) * 1e3)
        r.ctx.finish()
        if i >= warmup:
            for k, v in r.pipeline.timers.collect_now().items():
                gpu.setdefault(k, []).append(v)
    return {"gpu_ms": {k: round(statistics.median(v), 3) for k, v in gpu.items()},
            "python_ms": round(statistics.median(cpu[warmup:]), 3), "stages": stats["stages"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--lights", type=int, nargs="*", default=[400, 1000])
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    for n in args.lights:
        scene = demo_scene(lights=n)
        for bounds in ("gs", "fullscreen"):
            with rawk.Renderer(args.width, args.height, gpu=args.gpu,
                               settings=rawk.Settings(light_bounds=bounds)) as r:
                result = measure(r, scene, args.frames)
                print(json.dumps({"lights": len(scene.lights), "light_bounds": bounds,
                                  "size": [args.width, args.height], **result,
                                  "renderer": r.ctx.info["GL_RENDERER"],
                                  "gl_version": r.ctx.info["GL_VERSION"], "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
