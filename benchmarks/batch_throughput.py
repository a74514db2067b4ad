"""Batch throughput: frames/s of an orbiting-camera job at 256x256 and 1280x720.

Modes (one JSON line each):
- ``render`` / ``submit``: one Renderer in this process writing PNG + HDR + depth per frame,
  reading back with ``render()`` (waits for the GPU) or ``submit()``/``result()`` (frame i+1
  renders while frame i is read back and written): the in-process batch without and with
  the non-stalling readback.
- ``batch1`` / ``batch2`` / ``ray``: ``rawk.batch.render_many`` with 1 worker, 2 local worker
  processes, and Ray actors (one per CPU, or per GPU) on a local Ray instance started first.
  ``fps`` counts from the call (worker start-up included), ``fps_warm`` from the first result.

Modes take turns ``--repeat`` times (a shared machine's load then hits them alike); each line
reports the median run and every run's fps.

    python benchmarks/batch_throughput.py --frames 64 [--sizes 256x256,1280x720] [--modes ...]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from pathlib import Path

import rawk
from rawk.batch import render_many
from rawk.outputs import write_all

# The scene of the batch tests, a camera orbit around it.
SCENE = json.loads((Path(__file__).resolve().parent.parent / "examples" / "orbit_scene.json").read_text())


def orbit(i: int, n: int) -> list[float]:
    a = 2 * math.pi * i / n
    return [5 * math.sin(a), 2, 5 * math.cos(a)]


def jobs(n: int) -> list[dict]:
    return [{"scene": SCENE, "out": f"f{i:04d}.png", "hdr": f"h{i:04d}.npy", "depth": f"d{i:04d}.npy",
             "camera": {"position": orbit(i, n)}} for i in range(n)]


def in_process(n: int, width: int, height: int, out: Path, overlap: bool) -> tuple[float, str]:
    """Seconds for n frames rendered and written by one Renderer (context creation excluded)."""
    scene = rawk.Scene.from_dict(SCENE)
    cams = [rawk.Camera(position=orbit(i, n), target=(0, 0.5, 0), fov_y=45) for i in range(n)]

    def write(i: int, frame: rawk.Frame) -> None:
        write_all({out / f"f{i:04d}.png": frame.color, out / f"h{i:04d}.npy": frame.hdr,
                   out / f"d{i:04d}.npy": frame.depth})

    with rawk.Renderer(width, height) as r:
        r.render(scene, cams[0])   # programs compiled, targets allocated, shadow path chosen
        t0 = time.perf_counter()
        if overlap:
            for i, cam in enumerate(cams):
                r.submit(scene, cam)
                if i:
                    write(i - 1, r.result())
            write(n - 1, r.result())
        else:
            for i, cam in enumerate(cams):
                write(i, r.render(scene, cam))
        return time.perf_counter() - t0, r.ctx.info["GL_RENDERER"]


def batch(n: int, width: int, height: int, out: Path, **kwargs) -> tuple[float, float, str]:
    """Seconds for the whole batch and from its first result on, and the GL renderer."""
    t0 = time.perf_counter()
    first = None
    for result in render_many(jobs(n), out, width=width, height=height, **kwargs):
        first = first or time.perf_counter()
    return time.perf_counter() - t0, time.perf_counter() - first, result.renderer


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=64)
    p.add_argument("--sizes", default="256x256,1280x720")
    p.add_argument("--modes", default="render,submit,batch1,batch2,ray")
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args()
    modes = args.modes.split(",")
    if "ray" in modes:
        import ray
        ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    n = args.frames
    for size in args.sizes.split(","):
        width, height = map(int, size.split("x"))
        runs: dict[str, list[dict]] = {m: [] for m in modes}
        for _ in range(args.repeat):
            for mode in modes:
                with tempfile.TemporaryDirectory() as tmp:
                    if mode in ("render", "submit"):
                        seconds, gl = in_process(n, width, height, Path(tmp), mode == "submit")
                        run = {"fps": n / seconds}
                    else:
                        kwargs = {"ray": True} if mode == "ray" else {"workers": int(mode[-1])}
                        seconds, warm, gl = batch(n, width, height, Path(tmp), **kwargs)
                        run = {"fps": n / seconds, "fps_warm": (n - 1) / warm}
                runs[mode].append(run)
        for mode in modes:
            median = sorted(runs[mode], key=lambda r: r["fps"])[len(runs[mode]) // 2]
            row = {"mode": mode, "width": width, "height": height, "frames": n,
                   **{k: round(v, 3) for k, v in median.items()},
                   "fps_runs": [round(r["fps"], 3) for r in runs[mode]], "renderer": gl}
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
