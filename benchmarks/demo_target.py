"""The RawK demo at full load: 1,024 point lights plus 64 shadowed ellipsoidal lights (cache
warm), skin scattering, bloom and AA at the chosen preset; per-stage GPU ms and each stage's
share of the frame.

    python benchmarks/demo_target.py [--width 1920 --height 1080 --frames 20 --preset balanced]
                                     [--set shadow.cache_mb=256 ...] [--sun] [--spots N]

The 64 extra lights are small turned ellipsoids (semi-axes 0.4-1.2 m) placed by a seeded
generator over the hall, casting shadows; the scene does not move, so after the warm-up
frames every cube map is cached and the frame is what a static view costs, provided the pool
holds all 69 maps (at the presets' 512² faces that takes ``--set shadow.cache_mb=256``; the
JSON's ``maps_rendered_per_frame`` says whether it did). ``--sun`` adds a shadowed sun and
``--spots N`` N shadowed spot lights, to see whether the demo could carry them in its budget.
"""
from __future__ import annotations

import argparse
import json

import numpy as np

import rawk
import timing
from rawk.demo import HALL, demo_scene


def loaded_demo(point_lights: int = 1024, shadowed: int = 64, seed: int = 11,
                sun: bool = False, spots: int = 0) -> rawk.Scene:
    scene = demo_scene(lights=point_lights)
    rng = np.random.default_rng(seed)
    sx, sy, sz = HALL
    if sun:     # low through the open side, so its cascades span the hall
        scene.add_light(rawk.DirectionalLight(direction=(0.35, -0.6, -0.7), color=(1.0, 0.95, 0.85),
                                              intensity=0.6, shadows=True))
    targets = [(-1.8, 0.45, -1.5), (2.0, 0.6, -2.2), (1.4, 0.25, 0.8), (0.0, 1.6, -1.0),
               (-4.0, 0.0, -1.0), (4.0, 0.0, -1.0), (-4.0, 0.0, -6.0), (4.0, 0.0, -6.0)]
    for i in range(spots):  # shadowed spots from under the ceiling onto the objects and columns
        t = np.array(targets[i % len(targets)])
        p = t + (0.8 * np.sign(t[0] or 1.0), sy - 0.3 - t[1], 1.2)
        scene.add_light(rawk.SpotLight(position=tuple(p), direction=tuple(t - p), inner_angle=12.0,
                                       outer_angle=24.0, radius=sy * 1.6, color=(1.0, 0.9, 0.75),
                                       intensity=3.0, shadows=True))
    for _ in range(shadowed):
        scene.add_light(rawk.EllipsoidLight(
            position=(rng.uniform(-sx / 2 + 1, sx / 2 - 1), rng.uniform(0.5, sy - 0.8), rng.uniform(-sz / 2 + 1, sz / 2 - 1)),
            radii=tuple(rng.uniform(0.4, 1.2, 3)), rotation=tuple(rng.uniform(-60, 60, 3)),
            color=tuple(rng.uniform(0.4, 1.0, 3)), intensity=float(rng.uniform(0.5, 1.5)), shadows=True))
    return scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--preset", default="balanced")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--sun", action="store_true", help="add one shadowed sun")
    ap.add_argument("--spots", type=int, default=0, help="add this many shadowed spot lights")
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    overrides = rawk.settings.parse_assignments(args.overrides)
    commit = timing.commit()
    scene = loaded_demo(sun=args.sun, spots=args.spots)
    with rawk.Renderer(args.width, args.height, gpu=args.gpu, settings=rawk.Settings(preset=args.preset, **overrides)) as r:
        t = timing.frames(r, scene, args.frames, warmup=5)
        gpu, total, stats = t.gpu_ms, sum(t.gpu_ms.values()), t.stats[-1]
        print(json.dumps({"size": [args.width, args.height], "preset": args.preset, "set": args.overrides,
                          "sun": args.sun, "spots": args.spots,
                          "lights": len(scene.lights), "shadowed": sum(l.shadows for l in scene.lights),
                          "gpu_ms_total": round(total, 3), "wall_ms": round(t.wall_ms, 3),
                          "gpu_ms": {k: round(v, 3) for k, v in gpu.items()},
                          "share": {k: round(v / total, 3) for k, v in gpu.items()},
                          "maps_rendered_per_frame": max(st.get("shadow_maps_rendered", 0) for st in t.stats), "stages": stats["stages"],
                          "shadow_batches": stats.get("shadow_batches"),
                          "renderer": r.ctx.info["GL_RENDERER"], "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
