"""Light-pass GPU time of the RawK demo scene: GS-bounded boxes against full-screen quads
and the tiled pass, and the CPU time per frame spent in Python for a given light count.

    python benchmarks/light_pass.py [--width 1280 --height 720 --frames 20 --lights 1000]
                                    [--bounds gs fullscreen tiled]

Prints one JSON line per configuration: median GPU ms per stage over the frames (the
first frames are discarded as warm-up) and the median Python time of `Renderer.draw`.
"""
from __future__ import annotations

import argparse
import json

import rawk
import timing
from rawk.demo import demo_scene


def measure(r: rawk.Renderer, scene: rawk.Scene, frames: int) -> dict:
    t = timing.frames(r, scene, frames)
    return {"gpu_ms": {k: round(v, 3) for k, v in t.gpu_ms.items()},
            "python_ms": round(t.draw_ms, 3), "stages": t.stats[-1]["stages"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--lights", type=int, nargs="*", default=[400, 1000])
    ap.add_argument("--bounds", nargs="*", default=["gs", "fullscreen", "tiled"])
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = timing.commit()
    for n in args.lights:
        scene = demo_scene(lights=n)
        for bounds in args.bounds:
            with rawk.Renderer(args.width, args.height, gpu=args.gpu,
                               settings=rawk.Settings(light_bounds=bounds)) as r:
                result = measure(r, scene, args.frames)
                print(json.dumps({"lights": len(scene.lights), "light_bounds": bounds,
                                  "size": [args.width, args.height], **result,
                                  "renderer": r.ctx.info["GL_RENDERER"],
                                  "gl_version": r.ctx.info["GL_VERSION"], "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
