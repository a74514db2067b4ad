"""Spot and directional lights: what a spot's cone bound saves in the light pass, what its
cube map's face culling saves in the shadow pass, and what cascaded sun shadows cost.

    python benchmarks/light_types.py [--width 640 --height 360 --frames 15
                                      --steps bound spot faces sun]

Prints JSON lines:

* ``bound``: per spot of a set of cone angles, and for a floor of 64 spots, the fragments
  the light pass shades (``light_fragments``: after the far-side depth test, before any
  discard) with the spot's cone box against those of its sphere's box (the same light as a
  point light), and the ``lighting`` stage's median GPU ms for both;
* ``spot_shadows``: one shadowed spot among eight spheres, its map re-rendered every frame,
  the ``shadows`` stage's median GPU ms with the faces its cone reaches against all six
  (its occluders culled by the cone in both) and a point light of the same radius (every
  occluder in its sphere, six faces), for ``shadow.path`` gs and sixpass;
* ``spot_faces``: over 4,000 random axes per outer angle, how many cube faces a spot's map
  takes (the mean, the largest and the share of each count) and, at the map's centre, the
  texel angle of one perspective map covering the cone against a cube face's
  (``perspective_texel_ratio``, tan outer); then ``spot_faces_cost``: one 35-degree spot
  among the spheres, its axis through a face's centre, an edge and a corner of the cube, the
  faces its map takes and the ``shadows`` stage's median GPU ms for each (a perspective map would draw the same occluders once: about the
  one-face cost);
* ``sun``: a floor with 48 spheres and boxes under one shadowed sun, the cascades re-drawn
  every frame: the ``sun_shadows`` stage's median GPU ms per ``sun.cascades``, and the
  ``lighting`` stage with the sun shadowed, unshadowed and absent.

Configurations compared in one step keep their own renderers and take their timed frames
in turn, one frame each, so load from elsewhere slows them alike.
"""
from __future__ import annotations

import argparse
import json
import statistics

import numpy as np

import rawk
import timing
from rawk.cones import ALL_FACES
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.stages import shadows as shadow_stage
from rawk.stages.lighting import light_fragments

CAMERA = dict(position=(0.0, 6.0, 9.0), target=(0.0, 0.0, -1.0), fov_y=55.0, near=0.1, far=60.0)


def interleaved(renderers, scenes, frames: int, warmup: int = 2, touch=None) -> list[dict[str, float]]:
    """Median GPU ms per stage of each renderer's scene, frames taken in turn; ``touch``
    (scene, frame index) runs before each frame (to invalidate caches)."""
    times: list[dict[str, list[float]]] = [{} for _ in renderers]
    for i in range(warmup + frames):
        for r, scene, out in zip(renderers, scenes, times):
            if touch is not None:
                touch(scene, i)
            r.draw(scene)
            stages = r.finish()     # waits for the GPU: this frame's own times
            if i >= warmup:
                for k, v in stages.items():
                    out.setdefault(k, []).append(v)
    return [{k: round(statistics.median(v), 3) for k, v in t.items()} for t in times]


def floor(size: float = 24.0) -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(**CAMERA), ambient=(0.02, 0.02, 0.02))
    scene.add_mesh(primitive("plane", size=[size, size]),
                   material=rawk.Material(albedo=(0.7, 0.7, 0.7), specular=0.3))
    return scene


def spot_grid(as_points: bool, seed: int = 3) -> rawk.Scene:
    """64 spots 3 m over the floor, tilted at random, outer angles 10-60 degrees."""
    rng = np.random.default_rng(seed)
    scene = floor()
    for x in np.linspace(-9.0, 9.0, 8):
        for z in np.linspace(-9.0, 9.0, 8):
            outer = float(rng.uniform(10.0, 60.0))
            direction = (float(rng.normal(0, 0.3)), -1.0, float(rng.normal(0, 0.3)))
            colour = tuple(float(c) for c in rng.uniform(0.3, 1.0, 3))
            position = (float(x), 3.0, float(z))
            if as_points:
                scene.add_light(rawk.PointLight(position, colour, 0.4, radius=6.0))
            else:
                scene.add_light(rawk.SpotLight(position, direction, 0.7 * outer, outer, 6.0, colour, 0.4))
    return scene


def bound(args, info) -> None:
    settings = rawk.Settings(light_buffer="rgba32f")
    for outer in (10.0, 20.0, 30.0, 45.0, 60.0, 80.0):
        counts = []
        for as_point in (False, True):
            scene = floor()
            light = (rawk.PointLight((0.5, 3.0, 0.0), radius=6.0) if as_point else
                     rawk.SpotLight((0.5, 3.0, 0.0), (0.2, -1.0, 0.1), 0.7 * outer, outer, 6.0))
            scene.add_light(light)
            with rawk.Renderer(args.width, args.height, settings=settings) as r:
                counts.append(int(light_fragments(r, scene).sum()))
        print(json.dumps({"kind": "bound", "outer_angle": outer, "cone_fragments": counts[0],
                          "sphere_fragments": counts[1], "ratio": round(counts[0] / counts[1], 3),
                          **info}), flush=True)
    scenes = [spot_grid(False), spot_grid(True)]
    counts = []
    for scene in scenes:
        with rawk.Renderer(args.width, args.height, settings=settings) as r:
            counts.append(int(light_fragments(r, scene).sum()))
    # The same two floors through the tiled pass ((light, tile) pairs) and the compute pass.
    renderers = [rawk.Renderer(args.width, args.height, settings=rawk.Settings(light_bounds=bounds))
                 for bounds in ("gs", "tiled", "compute") for _ in scenes]
    try:
        pairs = [r.render(scene, outputs=("color",)).stats["light_tile_pairs"]
                 for r, scene in zip(renderers[2:4], scenes)]
        ms = interleaved(renderers, scenes * 3, args.frames)
    finally:
        for r in renderers:
            r.close()
    print(json.dumps({"kind": "bound", "lights": 64, "cone_fragments": counts[0],
                      "sphere_fragments": counts[1], "ratio": round(counts[0] / counts[1], 3),
                      "cone_lighting_ms": ms[0]["lighting"], "sphere_lighting_ms": ms[1]["lighting"],
                      "cone_tile_pairs": pairs[0], "sphere_tile_pairs": pairs[1],
                      "cone_tiled_lighting_ms": ms[2]["lighting"], "sphere_tiled_lighting_ms": ms[3]["lighting"],
                      "cone_compute_lighting_ms": ms[4]["lighting"], "sphere_compute_lighting_ms": ms[5]["lighting"],
                      **info}), flush=True)


def occluded(light) -> rawk.Scene:
    """The light at 2.5 m with eight spheres round it (six faces' worth), over the floor."""
    scene = floor()
    for k in range(8):
        a = k * np.pi / 4
        scene.add_mesh(primitive("sphere", radius=0.35, segments=48), material=rawk.Material(),
                       transform=transform_matrix((1.3 * np.cos(a), 2.5 + 0.8 * np.sin(2 * a), 1.3 * np.sin(a))))
    scene.add_mesh(primitive("sphere", radius=0.4, segments=48), material=rawk.Material(),
                   transform=transform_matrix((0.3, 1.2, 0.2)))
    scene.add_light(light)
    return scene


def bump(scene, i) -> None:
    for light in scene.lights:        # a new version: the map is rendered again
        light.intensity = 1.0 + 1e-6 * (i % 2)


def spot_shadows(args, info) -> None:
    for path in ("gs", "sixpass"):
        spot_shadows_on(args, info, path)


def spot_shadows_on(args, info, path: str) -> None:
    res = args.resolution
    settings = rawk.Settings(**{"shadow.resolution": res, "shadow.path": path})
    spot = lambda: rawk.SpotLight((0.0, 2.5, 0.0), (0.15, -1.0, 0.1), 25.0, 35.0, 6.0, shadows=True)
    scenes = [occluded(spot()), occluded(spot()), occluded(rawk.PointLight((0.0, 2.5, 0.0), radius=6.0, shadows=True))]
    renderers = [rawk.Renderer(args.width, args.height, settings=settings) for _ in scenes]
    real = shadow_stage.lit_faces
    faces = {}

    def touch(scene, i):
        bump(scene, i)
        shadow_stage.lit_faces = (lambda light, s: ALL_FACES) if scene is scenes[1] else real

    try:
        for r, scene in zip(renderers, scenes):
            touch(scene, 0)
            faces[id(scene)] = r.render(scene).stats["shadow_faces_rendered"]
        ms = interleaved(renderers, scenes, args.frames, touch=touch)
    finally:
        shadow_stage.lit_faces = real
        for r in renderers:
            r.close()
    names = ("spot, faces its cone reaches", "spot, all six faces", "point light")
    for name, scene, t in zip(names, scenes, ms):
        print(json.dumps({"kind": "spot_shadows", "shadow_path": path, "case": name, "faces": faces[id(scene)],
                          "resolution": res, "shadows_ms": t["shadows"], "lighting_ms": t["lighting"],
                          "ratio_to_six": round(t["shadows"] / ms[1]["shadows"], 3), **info}), flush=True)


def spot_faces(args, info) -> None:
    """How many cube faces a spot's map takes, and what each costs: the case for (or against)
    one perspective map per spot, which would draw the cone's occluders once."""
    res = args.resolution
    shadow = rawk.Settings(**{"shadow.resolution": res}).shadow
    rng = np.random.default_rng(9)
    dirs = rng.normal(size=(4000, 3))
    for outer in (15.0, 25.0, 35.0, 45.0, 60.0):
        counts = [bin(shadow_stage.lit_faces(rawk.SpotLight((0, 0, 0), tuple(d), 0.7 * outer, outer, 5.0), shadow)).count("1")
                  for d in dirs]
        print(json.dumps({"kind": "spot_faces", "outer_angle": outer, "directions": len(dirs),
                          "faces_mean": round(float(np.mean(counts)), 3), "faces_max": int(max(counts)),
                          "share": {k: round(counts.count(k) / len(counts), 3) for k in range(1, 7) if k in counts},
                          # texel angle at the map's centre, perspective map of 2 x outer against a cube face
                          "perspective_texel_ratio": round(float(np.tan(np.radians(outer))), 3), **info}),
              flush=True)
    # One spot of 35 degrees among the spheres, its axis at a face's centre, an edge, a corner.
    # (a spot's direction is normalised on input)
    aims = {"face": (0.0, -1.0, 0.0), "edge": (0.0, -1.0, 1.0), "corner": (1.0, -1.0, 1.0)}
    settings = rawk.Settings(**{"shadow.resolution": res, "shadow.path": "gs"})
    scenes = [occluded(rawk.SpotLight((0.0, 2.5, 0.0), d, 25.0, 35.0, 6.0, shadows=True)) for d in aims.values()]
    renderers = [rawk.Renderer(args.width, args.height, settings=settings) for _ in scenes]
    try:
        faces = [r.render(scene).stats["shadow_faces_rendered"] for r, scene in zip(renderers, scenes)]
        ms = interleaved(renderers, scenes, args.frames, touch=bump)
    finally:
        for r in renderers:
            r.close()
    for want, got, t in zip(aims, faces, ms):
        print(json.dumps({"kind": "spot_faces_cost", "axis_at": want, "faces": got, "resolution": res,
                          "shadows_ms": t["shadows"], "ratio_to_one_face": round(t["shadows"] / ms[0]["shadows"], 3),
                          **info}), flush=True)


def sun_scene(shadows: bool | None) -> rawk.Scene:
    scene = floor(40.0)
    rng = np.random.default_rng(5)
    for k in range(48):
        x, z = rng.uniform(-12, 12, 2)
        size = float(rng.uniform(0.3, 0.9))
        shape = primitive("sphere", radius=size, segments=48) if k % 2 else primitive("box", extents=[size * 1.6] * 3)
        scene.add_mesh(shape, material=rawk.Material(albedo=(0.6, 0.6, 0.6)),
                       transform=transform_matrix((float(x), size + 0.05, float(z)), (0, float(rng.uniform(0, 90)), 0)))
    if shadows is not None:
        scene.add_light(rawk.DirectionalLight((0.4, -1.0, -0.3), intensity=1.0, shadows=shadows))
    scene.add_light(rawk.PointLight((0.0, 2.0, 2.0), radius=5.0))
    return scene


def sun(args, info) -> None:
    res = args.resolution
    configs = [({"sun.cascades": n, "sun.resolution": res}, True) for n in (1, 2, 3, 4)]
    configs += [({"sun.resolution": res}, False), ({"sun.resolution": res}, None)]
    scenes = [sun_scene(shadowed) for _, shadowed in configs]
    renderers = [rawk.Renderer(args.width, args.height, settings=rawk.Settings(**keys)) for keys, _ in configs]
    triangles = sum(len(p.geometry.indices) for m in scenes[0].meshes for p in m.parts)
    try:
        ms = interleaved(renderers, scenes, args.frames, touch=bump)
    finally:
        for r in renderers:
            r.close()
    for (keys, shadowed), t in zip(configs, ms):
        print(json.dumps({"kind": "sun", "sun": {True: "shadowed", False: "unshadowed", None: "none"}[shadowed],
                          "cascades": keys.get("sun.cascades"), "resolution": res, "triangles": triangles,
                          "sun_shadows_ms": t.get("sun_shadows", 0.0), "lighting_ms": t["lighting"],
                          "gpu_total_ms": round(sum(t.values()), 3), **info}), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--resolution", type=int, default=1024, help="cube face and cascade side, texels")
    ap.add_argument("--steps", nargs="+", default=["bound", "spot", "faces", "sun"])
    args = ap.parse_args()
    with rawk.Renderer(1, 1) as r:
        info = {"renderer": r.ctx.info["GL_RENDERER"], "commit": timing.commit(),
                "size": [args.width, args.height]}
    for step in args.steps:
        {"bound": bound, "spot": spot_shadows, "faces": spot_faces, "sun": sun}[step](args, info)


if __name__ == "__main__":
    main()
