"""GPU time of the skin pass and the post effects on the RawK demo scene.

    python benchmarks/skin_post.py [--width 1920 --height 1080 --frames 20 --samples 7 13 25]

The skin pass selects skin pixels either by the stencil test (``mask=stencil``, RawK; the
default) or by testing the material id in the shader and discarding (``mask=discard``);
both are run for every ``sss.mode`` and ``sss.samples`` asked for, then bloom and each AA
mode once. Prints one JSON line per configuration: the median GPU ms of each stage over
the frames (the first frames are warm-up), the stages that ran and the renderer.
"""
from __future__ import annotations

import argparse
import json

import rawk
import timing
from rawk.demo import demo_scene
from rawk.stages.skin import MASKS


def measure(r: rawk.Renderer, scene: rawk.Scene, frames: int) -> dict:
    t = timing.frames(r, scene, frames)
    return {"gpu_ms": {k: round(v, 3) for k, v in t.gpu_ms.items()}, "stages": t.stats[-1]["stages"]}


def run(args, scene, settings: dict, mask: str = "stencil") -> dict:
    with rawk.Renderer(args.width, args.height, gpu=args.gpu, settings=rawk.Settings(**settings)) as r:
        r.stage("skin").mask = mask
        result = measure(r, scene, args.frames)
        return {**settings, "mask": mask, "size": [args.width, args.height], **result,
                "renderer": r.ctx.info["GL_RENDERER"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--samples", type=int, nargs="*", default=[13])
    ap.add_argument("--width-sss", type=float, default=0.15, help="sss.width for the demo's bust")
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = timing.commit()
    scene = demo_scene()
    plain = {"bloom.strength": 0.0, "aa": "none", "sss.width": args.width_sss}
    configs = [({**plain, "sss.mode": mode, "sss.samples": n}, mask)
               for mode in ("jittered", "separable") for n in args.samples for mask in MASKS]
    configs += [({**plain, "sss.mode": "off", "bloom.strength": 0.04}, "stencil")]
    configs += [({**plain, "sss.mode": "off", "aa": aa}, "stencil") for aa in ("fxaa", "mlaa")]
    for settings, mask in configs:
        print(json.dumps({**run(args, scene, settings, mask), "commit": commit}), flush=True)


if __name__ == "__main__":
    main()
