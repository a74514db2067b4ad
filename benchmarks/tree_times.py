"""Per-stage GPU time of the demo under two (or more) checkouts of rawk, rounds interleaved so
that load on the machine falls on all of them alike: to hold a refactor to unchanged stage
times.

    python benchmarks/tree_times.py BASE_TREE HEAD_TREE [--size 320x180] [--frames 10]
                                    [--rounds 4] [--set KEY=VALUE ...]

Each tree is a source checkout (its ``rawk/`` and ``glsl/``); every round renders the demo in a
fresh process per tree (three warm-up frames, then ``--frames``) and takes each stage's median
``gpu_ms``. Prints the median over rounds per stage and tree, with the range.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

CHILD = r"""
import json, statistics, sys
sys.path.insert(0, sys.argv[1])
import rawk
from rawk import demo
w, h, n = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
settings = json.loads(sys.argv[5])
scene = demo.demo_scene()
times = {}
with rawk.Renderer(w, h, settings=rawk.Settings.from_dict(settings)) as r:
    for i in range(n + 3):
        frame = r.render(scene, outputs=("color",))
        for k, v in frame.stats["gpu_ms"].items():
            if i >= 3:
                times.setdefault(k, []).append(v)
print(json.dumps({"rawk": rawk.__file__, "stages": frame.stats["stages"],
                  "median_ms": {k: statistics.median(v) for k, v in times.items()}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("trees", nargs="+")
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    w, h = map(int, args.size.split("x"))
    settings = {}
    for kv in args.set:
        key, value = kv.split("=", 1)
        settings[key] = json.loads(value) if value[:1].isdigit() or value[:1] in "-[{" else value
    runs: dict[str, list[dict]] = {t: [] for t in args.trees}
    for round_ in range(args.rounds):
        for tree in args.trees[::-1] if round_ % 2 else args.trees:   # neither always first
            out = subprocess.run([sys.executable, "-c", CHILD, os.path.abspath(tree), str(w), str(h),
                                  str(args.frames), json.dumps(settings)], cwd=os.path.abspath(tree),
                                 capture_output=True, text=True, check=True)
            runs[tree].append(json.loads(out.stdout.strip().splitlines()[-1]))
    stages = list(runs[args.trees[-1]][0]["median_ms"])
    print(f"{args.size}, {args.frames} frames x {args.rounds} rounds, settings {settings}")
    print("| stage | " + " | ".join(args.trees) + " |")
    print("|---|" + "---|" * len(args.trees))
    for stage in stages:
        cells = []
        for tree in args.trees:
            v = [r["median_ms"].get(stage, 0.0) for r in runs[tree]]
            cells.append(f"{statistics.median(v):.2f} ({min(v):.2f}–{max(v):.2f})")
        print(f"| {stage} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
