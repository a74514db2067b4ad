"""The light pre-pass (per-light boxes, and ``light_bounds=tiled``) against the forward
baseline (``pipeline=forward``) as the light count grows: the count past which the pre-pass wins.

    python benchmarks/crossover.py [--width 1280 --height 720 --lights 8 32 128 512 2048]
                                   [--scene peer|demo] [--scenario local|same]
                                   [--frames 10] [--plot crossover.png]

Scenes (``--scene``): ``peer`` is peer.py's plane with 64 spheres and boxes and N point lights of
its ``local`` scenario (radius 2 m; ``--scenario same``: 40 m, every light on every pixel),
unshadowed; ``demo`` is the RawK demo with N point lights (its shadowed and ellipsoidal lights
stay). No skin scattering, bloom or AA, so only the lighting differs. Per mode (``prepass``,
``tiled``, ``forward``) and N, one JSON line: median GPU ms of the whole frame (sum of the
stage timers) and median wall ms of ``draw`` + ``finish``.
"""
from __future__ import annotations

import argparse
import json

import peer
import rawk
import timing
from rawk.demo import demo_scene


MODES = {"prepass": {}, "tiled": {"light_bounds": "tiled"}, "forward": {"pipeline": "forward"}}


def build(kind: str, scenario: str, n: int) -> rawk.Scene:
    if kind == "demo":
        return demo_scene(lights=n)
    items, palette = peer.layout(0)
    return peer.rawk_scene(peer.build_geometry(), items, palette, scenario, n, 0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1280)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument("--lights", type=int, nargs="+", default=[1, 4, 16, 64, 256, 1024])
    ap.add_argument("--scene", choices=("peer", "demo"), default="peer")
    ap.add_argument("--scenario", choices=("local", "same"), default="local")
    ap.add_argument("--modes", nargs="+", choices=tuple(MODES), default=list(MODES))
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--plot")
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = timing.commit()
    rows = []
    for n in args.lights:
        scene = build(args.scene, args.scenario, n)
        for mode in args.modes:
            settings = rawk.Settings(aa="none", **MODES[mode], **{"sss.mode": "off", "bloom.strength": 0.0})
            with rawk.Renderer(args.width, args.height, gpu=args.gpu, settings=settings) as r:
                t = timing.frames(r, scene, args.frames)
                gpu_ms, wall_ms = t.gpu_total_ms, t.wall_ms
                row = {"scene": args.scene, "scenario": args.scenario, "mode": mode, "lights": len(scene.lights),
                       "size": [args.width, args.height],
                       "gpu_ms": round(gpu_ms, 3), "wall_ms": round(wall_ms, 3),
                       "renderer": r.ctx.info["GL_RENDERER"], "commit": commit}
            rows.append(row)
            print(json.dumps(row), flush=True)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        for mode in args.modes:
            pts = [(r["lights"], r["gpu_ms"]) for r in rows if r["mode"] == mode]
            ax.loglog(*zip(*pts), "o-", label=mode)
        ax.set_xlabel("lights")
        ax.set_ylabel("GPU ms per frame")
        ax.set_title(f"{rows[0]['renderer']}, {args.width}x{args.height}")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)


if __name__ == "__main__":
    main()
