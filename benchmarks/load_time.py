"""How long a large model takes to load: an icosphere made with trimesh (subdivisions 8:
1,310,720 triangles) written as a PLY without normals, a GLB with normals and an STL.

    python benchmarks/load_time.py [--subdivisions 8] [--repeats 3] [--no-render]

One JSON line per file, times in seconds, the median of the repeats (each with the mesh
cache emptied): ``load`` is ``Scene.for_model``, ``closed`` the first ``Geometry.closed``
(the renderer asks it when it uploads the mesh), ``total`` both. Then, unless
--no-render, one line per file for ``rawk render FILE`` at 64x48 in a fresh process: its
wall time (Python start-up and the llvmpipe frame included) and what it wrote on stderr,
which should be nothing.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

import rawk
from rawk import meshes


def write_models(folder: Path, subdivisions: int) -> list[Path]:
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    ply, glb, stl = folder / "sphere.ply", folder / "sphere.glb", folder / "sphere.stl"
    trimesh.Trimesh(v, f, process=False).export(ply, include_attributes=False)
    trimesh.Trimesh(v, f, vertex_normals=v / np.linalg.norm(v, axis=1, keepdims=True),
                    process=False).export(glb)
    trimesh.Trimesh(v, f, process=False).export(stl)
    return [ply, glb, stl]


def time_load(path: Path, repeats: int) -> dict:
    rows = []
    for _ in range(repeats):
        meshes.clear_file_cache()
        t0 = time.perf_counter()
        scene = rawk.Scene.for_model(path)
        t1 = time.perf_counter()
        closed = [p.geometry.closed for m in scene.meshes for p in m.parts]
        t2 = time.perf_counter()
        rows.append((t1 - t0, t2 - t1, t2 - t0))
    load, close, total = (statistics.median(c) for c in zip(*rows))
    triangles = sum(len(p.geometry.indices) for m in scene.meshes for p in m.parts)
    return {"file": path.name, "triangles": triangles, "closed": all(closed),
            "load": round(load, 3), "closed_s": round(close, 3), "total": round(total, 3),
            "totals": [round(r[2], 3) for r in rows]}


def time_render(path: Path, folder: Path) -> dict:
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "rawk", "render", str(path), "-o",
                          str(folder / "out.png"), "--width", "64", "--height", "48"],
                         capture_output=True, text=True)
    return {"file": path.name, "render_wall": round(time.perf_counter() - t0, 3),
            "rc": run.returncode, "stderr": run.stderr}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--subdivisions", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-render", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = write_models(folder, args.subdivisions)
        for path in paths:
            print(json.dumps(time_load(path, args.repeats)), flush=True)
        if not args.no_render:
            for path in paths:
                print(json.dumps(time_render(path, folder)), flush=True)


if __name__ == "__main__":
    main()
