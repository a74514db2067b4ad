"""1,000 frames while meshes and lights come and go: GPU bytes return to their baseline and
process memory stays flat (on llvmpipe GL memory is process memory, so RSS shows leaks).
The 100,000-frame version is benchmarks/soak.py."""
from __future__ import annotations

import gc
import resource

import numpy as np

import rawk
from rawk.meshes import primitive
from rawk.scene import transform_matrix


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2**20


def churn(renderer, scene, frames, rng):
    """Every few frames add or remove a mesh (new geometry each time) and a light."""
    meshes, lights = [], []
    for i in range(frames):
        if i % 3 == 0:
            if len(meshes) < 4 and rng.uniform() < 0.6:
                g = primitive("sphere", radius=float(rng.uniform(0.1, 0.5)), segments=int(rng.integers(8, 24)))
                meshes.append(scene.add_mesh(g, material=rawk.Material(), transform=transform_matrix(tuple(rng.uniform(-2, 2, 3)))))
            elif meshes:
                scene.remove(meshes.pop(int(rng.integers(len(meshes)))))
        if i % 4 == 1:
            if len(lights) < 6 and rng.uniform() < 0.6:
                lights.append(scene.add_light(rawk.PointLight(position=tuple(rng.uniform(-2, 2, 3)), radius=2.0,
                                                              shadows=bool(rng.uniform() < 0.5))))
            elif lights:
                scene.remove(lights.pop(int(rng.integers(len(lights)))))
        renderer.render(scene)
    for obj in meshes + lights:
        scene.remove(obj)
    return renderer.render(scene)


def test_thousand_frames_hold_no_memory(gl_ctx):
    rng = np.random.default_rng(5)
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 3, 6), target=(0, 0, 0)))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material())
    # 64^2 cube maps: multi-megabyte pools re-made as shadowed lights come and go leave the
    # C allocator holding freed blocks (RSS plateaus ~100 MiB up at 512^2), which is not a leak.
    with rawk.Renderer(16, 16, ctx=gl_ctx, settings=rawk.Settings(**{"shadow.resolution": 64})) as r:
        baseline = r.render(scene).stats["gpu_bytes"]
        churn(r, scene, 200, rng)                      # warm-up: programs, pools, allocator
        gc.collect()
        rss0 = rss_mb()
        end = churn(r, scene, 1000, rng)
        gc.collect()
        rss1 = rss_mb()
    assert end.stats["gpu_bytes"] == baseline
    assert rss1 - rss0 < 16, f"RSS grew {rss1 - rss0:.1f} MiB over 1,000 frames"
    assert gl_ctx.error == "GL_NO_ERROR"
