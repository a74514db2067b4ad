"""GPU time of one cube shadow map by path (gs, vs, sixpass), triangle count and face size.

    python benchmarks/shadow_paths.py [--triangles 10000 100000 1000000] [--resolution 256 1024]

The occluders are spheres around one shadowed point light, spread over all six faces; each
frame the light's intensity changes, so its map is re-rendered. Prints one JSON line per
configuration with the median GPU ms of the `shadows` stage, and which path `auto` picked.
"""
from __future__ import annotations

import argparse
import json
import statistics
import tempfile

import numpy as np

import rawk
import timing
from rawk.meshes import primitive
from rawk.scene import transform_matrix


def occluder_scene(triangles: int) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 0, 0.5), target=(0, 0, -1), fov_y=60))
    count = 8
    segments = max(8, int(np.sqrt(triangles / count)))   # a UV sphere has ~s^2 triangles
    sphere = primitive("sphere", radius=0.6, segments=segments)
    rng = np.random.default_rng(0)
    for d in rng.normal(size=(count, 3)):
        scene.add_mesh(sphere, material=rawk.Material(), transform=transform_matrix(2.0 * d / np.linalg.norm(d)))
    scene.add_light(rawk.PointLight(position=(0, 0, 0), radius=4.0, shadows=True))
    return scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--triangles", type=int, nargs="*", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--resolution", type=int, nargs="*", default=[256, 1024])
    ap.add_argument("--frames", type=int, default=12)
    args = ap.parse_args()
    commit = timing.commit()
    for n in args.triangles:
        scene = occluder_scene(n)
        tris = sum(p.geometry.indices.shape[0] for m in scene.meshes for p in m.parts)
        light = scene.lights[0]
        for res in args.resolution:
            for path in ("gs", "vs", "sixpass", "auto"):
                with tempfile.TemporaryDirectory() as cache:
                    import os
                    os.environ["RAWK_CACHE_DIR"] = cache      # calibrate afresh for `auto`
                    settings = rawk.Settings(**{"shadow.path": path, "shadow.resolution": res})
                    with rawk.Renderer(64, 64, settings=settings) as r:
                        times, chosen = [], None
                        for i in range(args.frames + 2):
                            light.intensity = 1.0 + 0.01 * i          # forces a re-render
                            stats = r.render(scene).stats
                            chosen = stats["shadow_path"]
                            if i >= 2:
                                times.append(stats["gpu_ms"]["shadows"])
                print(json.dumps({"path": path, "chosen": chosen, "triangles": tris, "resolution": res,
                                  "shadows_gpu_ms": round(statistics.median(times), 3),
                                  "renderer": r_info(), "commit": commit}), flush=True)


def r_info() -> str:
    with rawk.Renderer(1, 1) as r:
        return r.ctx.info["GL_RENDERER"]


if __name__ == "__main__":
    main()
