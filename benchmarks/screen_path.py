"""The full-screen passes after lighting as fragment passes, as compute shaders and as
``auto`` chooses per stage (setting ``screen_path``): per-stage GPU ms and the frame's wall
ms of the RawK demo, the three renderers open at once and their frames alternating, so a
shared machine's load hits them alike. ``auto`` measures on its first frame (or takes what
the user's cache remembers for this GPU); the ways it chose are printed.

    python benchmarks/screen_path.py [--size 1920x1080] [--frames 20] [--rounds 3]
                                     [--set light_bounds=compute ...]

Prints one JSON line per round and path, then a Markdown table of medians over rounds.
Read the wall ms where time queries miss compute dispatches (llvmpipe times none of them:
its compute stages show ~0 GPU ms).
"""
from __future__ import annotations

import argparse
import datetime
import json
import statistics

import rawk
import timing
from rawk.demo import demo_scene

PATHS = ("fragment", "compute", "auto")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--preset", default="balanced")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    w, h = map(int, args.size.split("x"))
    base = {"preset": args.preset, "shadow.cache_mb": 256}
    for kv in args.overrides:
        key, value = kv.split("=", 1)
        base[key] = value
    scene = demo_scene()
    renderers = {p: rawk.Renderer(w, h, settings=rawk.Settings.from_dict({**base, "screen_path": p}))
                 for p in PATHS}
    rows = {p: [] for p in PATHS}
    try:
        for p, r in renderers.items():
            timing.frames(r, scene, 1, warmup=3)   # shadow maps cached, programs built
        for _ in range(args.rounds):
            for p, r in renderers.items():
                t = timing.frames(r, scene, args.frames, warmup=1)
                row = {"path": p, "ran": t.stats[-1].get("screen_path"),
                       "ways": t.stats[-1].get("screen_paths"), "wall_ms": round(t.wall_ms, 3),
                       "gpu_total_ms": round(t.gpu_total_ms, 3),
                       "gpu_ms": {k: round(v, 3) for k, v in t.gpu_ms.items()}}
                rows[p].append(row)
                print(json.dumps({**row, "size": [w, h], "set": base, "commit": timing.commit()}), flush=True)
        renderer = renderers["fragment"].ctx.info["GL_RENDERER"]
    finally:
        for r in renderers.values():
            r.close()
    med = lambda xs: statistics.median(xs)
    stages = list(rows["fragment"][0]["gpu_ms"])
    print(f"\n{renderer}, commit {timing.commit()}, {datetime.date.today().isoformat()}, {w}x{h}, "
          f"settings {base}, {args.frames} frames x {args.rounds} rounds (medians)")
    print("| | " + " | ".join(f"{s} ms" for s in stages) + " | GPU ms | wall ms |")
    print("|---|" + "---|" * (len(stages) + 2))
    for p in PATHS:
        cells = [f"{med([r['gpu_ms'].get(s, 0.0) for r in rows[p]]):.3f}" for s in stages]
        cells += [f"{med([r['gpu_total_ms'] for r in rows[p]]):.3f}", f"{med([r['wall_ms'] for r in rows[p]]):.2f}"]
        print(f"| {p} (ran {rows[p][0]['ran']}) | " + " | ".join(cells) + " |")
    print(f"auto's ways: {rows['auto'][0]['ways']}")


if __name__ == "__main__":
    main()
