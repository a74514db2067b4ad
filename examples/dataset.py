"""Render a small dataset: colour, depth (16-bit PNG, millimetres), world-space normals and
instance masks, through a camera given by an intrinsic matrix K and OpenCV poses.

    python examples/dataset.py [--width 640 --height 480] [--frames 8] [--out dataset]

Writes ``OUT/NNNN_color.png``, ``OUT/NNNN_depth.png`` (uint16 mm, 0 = no depth),
``OUT/NNNN_normal.npy`` (float32 H x W x 3), ``OUT/NNNN_instance.png`` (the mesh ids as
int16 bits: ``png.astype(np.uint16).view(np.int16)``, -1 = background) and
``OUT/NNNN.json`` (K, cam_to_world and world_to_cam in OpenCV and OpenGL axes, near, far,
the instance and label tables), so the dataset is usable without rawk.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import rawk
import rawk.scene
from rawk.meshes import primitive
from rawk.outputs import for_file, write_all


def look_at_opencv(eye, target) -> np.ndarray:
    """A camera-to-world pose in OpenCV axes (x right, y down, z forward), world y up."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, np.cross(z, x), z, eye
    return pose


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--frames", type=int, default=8)
    p.add_argument("--out", default="dataset")
    args = p.parse_args()
    w, h, out = args.width, args.height, Path(args.out)

    scene = rawk.Scene(ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[10, 10]), rawk.Material(albedo=(0.5, 0.5, 0.5)),
                   id=0, label="floor")
    scene.add_mesh(primitive("sphere", radius=0.6), rawk.Material(albedo=(0.8, 0.2, 0.1)),
                   transform=rawk.scene.transform_matrix((-0.7, 0.6, 0)), id=1, label="ball")
    scene.add_mesh(primitive("box"), rawk.Material(albedo=(0.2, 0.4, 0.8)),
                   transform=rawk.scene.transform_matrix((0.8, 0.5, 0.2), (0, 30, 0)), id=2, label="box")
    scene.add_light(rawk.PointLight((2, 4, 3), radius=12, intensity=1.5))

    # Intrinsics in pixels (OpenCV: the centre of the top-left pixel is (0, 0)).
    fx, fy = 0.9 * w, 0.9 * w * 1.02
    K = np.array([[fx, 0, w / 2 - 0.5 + 3], [0, fy, h / 2 - 0.5 - 2], [0, 0, 1]])
    outputs = ("color", "depth", "normal", "instance")
    with rawk.Renderer(w, h) as renderer:
        for i in range(args.frames):
            angle = 2 * np.pi * i / args.frames
            pose = look_at_opencv((4 * np.sin(angle), 2.0, 4 * np.cos(angle)), (0, 0.5, 0))
            camera = rawk.Camera.from_intrinsics(K, pose, convention="opencv", near=0.1, far=50)
            frame = renderer.render(scene, camera, outputs=outputs)
            files = {"color": f"{i:04d}_color.png", "depth": f"{i:04d}_depth.png",
                     "normal": f"{i:04d}_normal.npy", "instance": f"{i:04d}_instance.png"}
            write_all({out / f: for_file(name, out / f, getattr(frame, name))
                       for name, f in files.items()})
            (out / f"{i:04d}.json").write_text(json.dumps({**frame.meta, "files": files,
                                                           "depth_png_scale": 1000}, indent=1))
    print(f"{args.frames} frames in {out}/")


if __name__ == "__main__":
    main()
