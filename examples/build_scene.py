"""Build a scene in code, render it headless, change it, and render it again.

    python examples/build_scene.py [--width 640 --height 360] [--out out/scene]

Writes ``OUT/first.png`` and ``OUT/second.png`` (the lamp moved and brighter, the ball gone).
"""
from __future__ import annotations

import argparse
from pathlib import Path

import rawk
from rawk.meshes import primitive
from rawk.outputs import write_all
from rawk.scene import transform_matrix


def build() -> tuple[rawk.Scene, rawk.MeshInstance, rawk.PointLight]:
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 2, 6), target=(0, 0.8, 0), fov_y=50),
                       ambient=(0.02, 0.02, 0.02))
    floor = rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.2, specular_power=32)
    paint = rawk.Material(albedo=(0.2, 0.4, 0.8), specular=0.6, specular_power=64)
    scene.add_mesh(primitive("plane", size=[20, 20]), material=floor)
    scene.add_mesh(primitive("box", extents=[1, 1, 1]), material=paint,
                   transform=transform_matrix((-1.2, 0.5, 0), rotation=(0, 25, 0)))
    ball = scene.add_mesh(primitive("sphere", radius=0.6), material=paint,
                          transform=transform_matrix((1.2, 0.6, 0)))
    lamp = scene.add_light(rawk.PointLight(position=(0, 3, 1), color=(1, 0.9, 0.8), intensity=1.2, radius=8))
    # An ellipsoidal light: a long, flat glow along the back of the floor.
    scene.add_light(rawk.EllipsoidLight(position=(0, 0.3, -2), radii=(4, 0.8, 1), rotation=(0, 10, 0),
                                        color=(1, 0.4, 0.2), intensity=1.0))
    return scene, ball, lamp


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--out", default="out/scene", help="folder for first.png and second.png "
                   "(default: %(default)s; a checkout's .gitignore covers out/)")
    args = p.parse_args()

    scene, ball, lamp = build()
    out = Path(args.out)
    with rawk.Renderer(args.width, args.height, settings=rawk.Settings(preset="balanced")) as r:
        first = r.render(scene)
        lamp.position, lamp.intensity = (2, 2.5, 1), 2    # scenes change between frames:
        scene.remove(ball)                                # unchanged GPU data is kept
        second = r.render(scene)
    write_all({out / "first.png": first.color, out / "second.png": second.color})
    print(f"{out}/first.png, second.png: stages {', '.join(second.stats['stages'])}")


if __name__ == "__main__":
    main()
