"""Render a model headless (EGL) and write its display colour, HDR radiance and depth.

    python examples/render_model.py [MODEL] [--width 640 --height 360] [--out out/render]

MODEL is any file trimesh reads (glTF/GLB with textures, OBJ+MTL, PLY, STL), for example
/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf; ``Scene.for_model``
frames it and lights it with a key, a fill and a rim light. Without MODEL a small still
life of built-in primitives is rendered. Writes ``OUT/color.png`` (display-ready sRGB),
``OUT/hdr.npy`` (linear float32 radiance, H x W x 3) and ``OUT/depth.npy`` (linear view
depth, inf where nothing was hit), each whole or not at all.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import rawk
from rawk.outputs import write_all

# The same thing a scene file holds (see docs/scene-format.md), as a Python dict.
STILL_LIFE = {
    "rawk_scene": 1,
    "camera": {"position": [2.2, 1.6, 3.2], "target": [0, 0.45, 0], "fov_y": 45},
    "ambient": [0.03, 0.03, 0.035],
    "materials": {"table": {"albedo": [0.45, 0.42, 0.4], "specular": 0.1, "specular_power": 16},
                  "clay": {"albedo": [0.75, 0.3, 0.2], "specular": 0.4, "specular_power": 48},
                  "china": {"albedo": [0.85, 0.85, 0.9], "specular": 0.8, "specular_power": 128}},
    "meshes": [{"primitive": "plane", "size": [20, 20], "material": "table"},
               {"primitive": "box", "extents": [0.8, 0.8, 0.8], "material": "clay",
                "transform": {"translation": [-0.5, 0.4, 0], "rotation": [0, 30, 0]}},
               {"primitive": "sphere", "radius": 0.45, "material": "china",
                "transform": {"translation": [0.6, 0.45, 0.3]}},
               {"primitive": "cylinder", "radius": 0.2, "height": 1.2, "material": "clay",
                "transform": {"translation": [0.3, 0.6, -0.8]}}],
    "lights": [{"type": "point", "position": [2, 3, 2], "color": [1, 0.95, 0.85], "intensity": 1.0, "radius": 7},
               {"type": "point", "position": [-2.5, 1.5, 1], "color": [0.6, 0.7, 1], "intensity": 0.35, "radius": 6},
               {"type": "ellipsoid", "position": [0, 0.05, 0], "radii": [2, 0.5, 1.2],
                "rotation": [0, 30, 0], "color": [1, 0.6, 0.3], "intensity": 0.4}],
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model", nargs="?", help="a model file (default: built-in primitives)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--out", default="out/render", help="folder for color.png, hdr.npy, depth.npy "
                   "(default: %(default)s; a checkout's .gitignore covers out/)")
    args = p.parse_args()

    scene = rawk.Scene.for_model(args.model) if args.model else rawk.Scene.from_dict(STILL_LIFE)
    with rawk.Renderer(args.width, args.height) as renderer:   # headless EGL
        frame = renderer.render(scene)
    out = Path(args.out)
    write_all({out / "color.png": frame.color, out / "hdr.npy": frame.hdr,
               out / "depth.npy": frame.depth})
    gpu_ms = sum(frame.stats["gpu_ms"].values())
    print(f"{out}/color.png, hdr.npy, depth.npy: {args.width}x{args.height}, "
          f"{gpu_ms:.1f} ms on the GPU ({frame.stats['renderer']})")


if __name__ == "__main__":
    main()
