"""Costs of hostile inputs: how long 100,000 job lines take to validate, the peak memory of
loading large junk scene files against their size, and how long a stopped worker takes to
be detected and its frames re-dealt.

    python benchmarks/hostile.py [--lines 100000] [--mib 19 63] [--timeout 5]

Each measurement prints one JSON line. Memory is measured in a fresh process per file
(resource.getrusage's ru_maxrss of that child, minus the same child's RSS before loading).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

SCENE = {"rawk_scene": 1, "camera": {"position": [0, 1.5, 4], "target": [0, 0.5, 0]},
         "meshes": [{"primitive": "sphere", "radius": 0.6}],
         "lights": [{"type": "point", "position": [1, 2, 1], "radius": 6}]}


def validation(lines: int, folder: Path) -> dict:
    from rawk.batch import read_jobs
    (folder / "scene.json").write_text(json.dumps(SCENE))
    jobs = folder / "jobs.jsonl"
    with open(jobs, "w") as f:
        for i in range(lines):
            a = 2 * math.pi * i / lines
            job = {"scene": "scene.json", "out": f"f/{i // 1000:03d}/{i:06d}.png",
                   "depth": f"d/{i // 1000:03d}/{i:06d}.npy",
                   "camera": {"position": [4 * math.sin(a), 1.5, 4 * math.cos(a)]}}
            if i % 10 == 3:
                job["settings"] = {"aa": "none"}
            f.write(json.dumps(job) + "\n")
    # CPU time too: on a machine shared with other work, wall time also counts theirs.
    t0, c0 = time.perf_counter(), time.process_time()
    read_jobs(jobs, width=64, height=48, outputs=folder / "out")
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"what": "validate job lines", "lines": lines, "file_mib": round(jobs.stat().st_size / 2**20, 1),
            "seconds": round(seconds, 2), "cpu_seconds": round(cpu, 2),
            "load_average": round(os.getloadavg()[0], 2)}


_CHILD = """
import resource, sys
from rawk import Scene, SceneError
def rss():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * 4096
before = rss()
try:
    Scene.load(sys.argv[1])
except SceneError as e:
    message = str(e)[:120]
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(before, peak, message, sep='\\n')
"""


def memory(mib: float, folder: Path, kind: str) -> dict:
    """A scene file of ``mib`` MiB under an unknown key: ``lists``, many small lists (the most
    objects per byte), or ``values``, as many small lists as the value cap lets through and
    the rest one long string."""
    path = folder / f"junk{mib}.json"
    from rawk.scene import MAX_JSON_VALUES
    n = int(mib * 2**20 / len("[0.5, 1],")) if kind == "lists" else MAX_JSON_VALUES // 2 - 10
    with open(path, "w") as f:
        f.write('{"rawk_scene": 1, "junk": [')
        f.write(",".join(["[0.5, 1]"] * n))
        if kind == "values":
            f.write(', "' + "x" * max(0, int(mib * 2**20) - 9 * n) + '"')
        f.write("]}")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    before, peak = int(out[0]), int(out[1])
    size = path.stat().st_size
    path.unlink()
    return {"what": f"junk scene file ({kind})", "file_mib": round(size / 2**20, 1),
            "peak_rss_mib": round(peak / 2**20, 1), "load_rss_mib": round((peak - before) / 2**20, 1),
            "load_rss_per_file_byte": round((peak - before) / size, 1),
            "seconds": round(time.perf_counter() - t0, 2), "error": out[2]}


def heartbeat(timeout: float, folder: Path) -> dict:
    """Stop one of two workers after its first frame; time until it is declared dead and
    until every frame is done."""
    from rawk.batch import render_many
    from rawk.errors import RawkWarning
    jobs = [{"scene": SCENE, "out": f"f{i:03d}.png", "width": 32, "height": 24,
             "camera": {"position": [4 * math.sin(i), 1.5, 4 * math.cos(i)]}} for i in range(16)]
    stopped_at = detected = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = render_many(jobs, folder / "hb", workers=2, worker_timeout=timeout)
        count = 0
        for result in results:
            count += 1
            if stopped_at is None:
                os.kill(int(result.worker.split()[1]), signal.SIGSTOP)
                stopped_at = time.monotonic()
            if detected is None and any(issubclass(w.category, RawkWarning) for w in caught):
                detected = time.monotonic()
        finished = time.monotonic()
    return {"what": "stopped worker", "worker_timeout_s": timeout, "frames": count,
            "detected_after_s": None if detected is None else round(detected - stopped_at, 2),
            "all_done_after_s": round(finished - stopped_at, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lines", type=int, default=100_000)
    ap.add_argument("--mib", type=float, nargs="*", default=[19, 63])
    ap.add_argument("--timeout", type=float, default=5.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print(json.dumps(validation(args.lines, folder)), flush=True)
        for mib in args.mib:
            for kind in ("lists", "values"):
                print(json.dumps(memory(mib, folder, kind)), flush=True)
        print(json.dumps(heartbeat(args.timeout, folder)), flush=True)


if __name__ == "__main__":
    main()
