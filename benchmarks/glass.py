"""GPU time of the transparent pass: the RawK demo with a few glass objects added.

    python benchmarks/glass.py [--width 1280 --height 720 --frames 10]
"""
from __future__ import annotations

import argparse
import json
import statistics

import rawk
import timing
from rawk.demo import demo_scene
from rawk.meshes import primitive
from rawk.scene import transform_matrix


def glass_scene() -> rawk.Scene:
    scene = demo_scene()
    tint = [((0.6, 0.8, 1.0), 0.35), ((1.0, 0.7, 0.4), 0.5), ((0.7, 1.0, 0.7), 0.4)]
    for (colour, opacity), x in zip(tint, (-1.2, 0.9, 2.6)):
        scene.add_mesh(primitive("sphere", radius=0.35), transform=transform_matrix((x, 0.35, 0.6)),
                       material=rawk.Material(albedo=colour, specular=0.8, specular_power=96,
                                              kind="transparent", opacity=opacity))
    scene.add_mesh(primitive("box", extents=[1.6, 1.0, 0.05]), transform=transform_matrix((0.0, 0.5, 1.4), (0, 15, 0)),
                   material=rawk.Material(albedo=(0.9, 0.95, 1.0), specular=1.0, specular_power=128,
                                          kind="transparent", opacity=0.25))
    return scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--frames", type=int, default=10)
    args = ap.parse_args()
    commit = timing.commit()
    scene = glass_scene()
    for mode in ("sorted", "wboit"):
        with rawk.Renderer(args.width, args.height, settings=rawk.Settings(transparency=mode)) as r:
            r.render(scene)
            times = [r.render(scene).stats for _ in range(args.frames)]
        print(json.dumps({"transparency": mode, "size": [args.width, args.height],
                          "transparent_ms": round(statistics.median(t["gpu_ms"]["transparent"] for t in times), 3),
                          "frame_gpu_ms": round(statistics.median(sum(t["gpu_ms"].values()) for t in times), 3),
                          "lights_sent": times[-1]["transparent_lights"], "renderer": times[-1]["renderer"],
                          "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
