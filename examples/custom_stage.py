"""A post effect written against rawk's stage contract: a colour grade of ``hdr``.

    python examples/custom_stage.py [--width 320 --height 180] [--out out/graded.png]

The stage reads ``hdr`` and writes it back (an in-place update), so it runs after resolve
(which makes ``hdr``) and before the stages that read it (bloom, display), wherever it is
added: the grade is in ``frame.hdr`` and in the displayed colour. Its fragment shader is a file of
its own, ``examples/grade.frag``, that includes rawk's ``include/common.glsl``.
docs/stages.md walks through it.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import rawk
from rawk.meshes import primitive
from rawk.outputs import write_all
from rawk.scene import transform_matrix
from rawk.stages import HDR, Stage

GRADE = Path(__file__).with_name("grade.frag")
WARM = [[1.10, 0.05, 0.00],    # rgb' = WARM @ rgb: reds up, blues down
        [0.02, 1.00, 0.00],
        [0.00, 0.05, 0.85]]


class ColorGrade(Stage):
    """A 3x3 colour matrix, a saturation, then gain and lift, applied to ``hdr`` in place."""
    name = "grade"

    def __init__(self, matrix=WARM, saturation=0.8, gain=(1.0, 1.0, 1.0), lift=(0.0, 0.0, 0.0)):
        self.matrix = np.asarray(matrix, np.float64).reshape(3, 3)
        self.saturation, self.gain, self.lift = float(saturation), tuple(gain), tuple(lift)

    def reads(self, settings):
        return ("hdr",)

    def writes(self, settings):
        return {"hdr": HDR}          # read and written: updated in place, same format

    def execute(self, io) -> None:
        grade = io.screen_pass(GRADE, {"o_color": "hdr"})   # the shader's output -> the slot
        io.bind(grade.program, s_hdr="hdr")   # the contents so far: the pass draws into a second texture
        io.uniforms(grade.program, u_matrix=self.matrix, u_saturation=self.saturation,
                    u_gain=self.gain, u_lift=self.lift)
        grade.draw()


def build() -> rawk.Scene:
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 2, 6), target=(0, 0.8, 0)), ambient=(0.03,) * 3)
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material(albedo=(0.6, 0.6, 0.6)))
    scene.add_mesh(primitive("box", extents=[1, 1, 1]), material=rawk.Material(albedo=(0.2, 0.4, 0.8)),
                   transform=transform_matrix((-1.0, 0.5, 0), rotation=(0, 25, 0)))
    scene.add_mesh(primitive("sphere", radius=0.6), material=rawk.Material(albedo=(0.8, 0.3, 0.2)),
                   transform=transform_matrix((1.2, 0.6, 0)))
    scene.add_light(rawk.PointLight(position=(0, 3, 1.5), intensity=1.5, radius=9, shadows=True))
    return scene


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=180)
    p.add_argument("--out", default="out/graded.png", help="the graded picture (default: %(default)s)")
    args = p.parse_args()

    scene = build()
    with rawk.Renderer(args.width, args.height) as r:
        plain = r.render(scene)
        r.add_stage(ColorGrade(gain=(1.1, 1.0, 0.95), lift=(0.004, 0.0, 0.0)), before="bloom")
        graded = r.render(scene)
        print("stages:", ", ".join(r.plan(scene)))
    out = Path(args.out)
    write_all({out: graded.color, out.with_name(out.stem + "_plain" + out.suffix): plain.color})
    change = np.abs(graded.color.astype(int) - plain.color).mean()
    print(f"{out}: graded ({change:.1f}/255 mean change from {out.stem}_plain{out.suffix})")


if __name__ == "__main__":
    main()
