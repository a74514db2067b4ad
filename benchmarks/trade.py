"""The speed/accuracy table of the README: `rawk.bench` on the demo scene (with its shadowed
lights) as JSON lines, one per configuration.

    python benchmarks/trade.py [--width 320 --height 180] [--plot trade.png] [--table]
"""
from __future__ import annotations

import argparse
import json

from rawk import bench
from rawk.demo import demo_scene


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--plot")
    ap.add_argument("--table", action="store_true")
    args = ap.parse_args()
    rows = []
    for row in bench.run(demo_scene(), args.width, args.height, frames=args.frames):
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.table:
        print(bench.table(rows))
    if args.plot:
        bench.plot(rows, args.plot)


if __name__ == "__main__":
    main()
