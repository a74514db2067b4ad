"""The RawK demo hall lit by a thousand moving lights, rendered headless to numbered frames.

    python examples/many_lights_animation.py [--lights 1000] [--frames 24] [--fps 24]
                                             [--width 640 --height 360] [--out out/frames]

The scene is built once; each frame moves its lights along their orbits
(``rawk.demo.animate``) and swings the camera a little around its target, so only the
light buffer and the camera change between frames. Writes ``OUT/frame_0000.png``, ...
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from tqdm import tqdm

import rawk
from rawk.demo import animate, demo_scene
from rawk.outputs import write_all

SWING_DEG = 12.0   # the camera turns this far either side of its start, once per clip


def swung(camera: rawk.Camera, degrees: float) -> rawk.Camera:
    """``camera`` turned about the vertical axis through its target."""
    a = math.radians(degrees)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    target = np.asarray(camera.target)
    return rawk.Camera(position=target + rot @ (np.asarray(camera.position) - target), target=target,
                       fov_y=camera.fov_y, near=camera.near, far=camera.far)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--lights", type=int, default=1000, help="orbiting point lights")
    p.add_argument("--frames", type=int, default=24)
    p.add_argument("--fps", type=float, default=24.0, help="frames per second of animation time")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--out", default="out/frames", help="folder for the numbered PNG frames "
                   "(default: %(default)s; a checkout's .gitignore covers out/)")
    args = p.parse_args()

    scene = demo_scene(lights=args.lights)
    home = scene.camera
    out = Path(args.out)
    with rawk.Renderer(args.width, args.height) as renderer:
        for i in tqdm(range(args.frames), unit="frame", desc=f"{args.lights} lights"):
            animate(scene, i / args.fps, lights=args.lights)
            camera = swung(home, SWING_DEG * math.sin(2 * math.pi * i / args.frames))
            frame = renderer.render(scene, camera)
            write_all({out / f"frame_{i:04d}.png": frame.color})


if __name__ == "__main__":
    main()
