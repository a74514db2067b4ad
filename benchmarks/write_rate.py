"""How fast the GPU writes pixels into the render-target layouts a G-buffer could use: a
constant shader drawn full-screen into 1-4 targets of a format, with no blending, and with
a depth test that every fragment passes and that writes depth (as the geometry pass does).

    python benchmarks/write_rate.py [--width 1920 --height 1080 --frames 10]

One JSON line per layout: Gpixel/s (pixels, not bytes: every target of a layout is written
for each pixel) and the bytes each pixel writes. ``clear_ms``: clearing that layout once.
The geometry pass's own layout is ``rgba16f x3 + r32f``. On Mesa llvmpipe the timer
queries miss the rasteriser threads (rates come out far above what two cores can do):
only a GPU's figures mean anything.
"""
from __future__ import annotations

import argparse
import json
import statistics

import moderngl

import timing
from rawk.context import create_headless

LAYERS = 32   # full-screen triangles per timed draw: long enough for the timer to resolve
FORMAT = {"rgba8": (4, "f1", 4), "rgba16f": (4, "f2", 8), "r32f": (1, "f4", 4),
          "rg16f": (2, "f2", 4), "rgba32f": (4, "f4", 16)}
LAYOUTS = (("rgba8",), ("rgba16f",), ("r32f",), ("rgba32f",),
           ("rgba16f", "rgba16f"), ("rgba16f", "rgba16f", "rgba16f"),
           ("rgba16f", "rgba16f", "rgba16f", "r32f"),          # the geometry pass's
           ("rgba16f", "rgba8", "rgba8", "r32f"), ("rgba32f", "rgba16f", "rgba16f"),
           ("rgba32f", "rgba8", "rgba8"))

VS = """#version 330
uniform int u_layers;
void main() {
    vec2 p = vec2(gl_VertexID & 1, gl_VertexID >> 1) * 4.0 - 1.0;
    // nearer with every layer: each fragment passes the depth test and writes depth
    gl_Position = vec4(p, 1.0 - 2.0 * float(gl_InstanceID + 1) / float(u_layers + 1), 1.0);
}"""


def fragment(n: int) -> str:
    outs = "\n".join(f"layout(location = {i}) out vec4 o{i};" for i in range(n))
    writes = " ".join(f"o{i} = vec4({0.1 * i + 0.1}, 0.2, 0.3, 0.4);" for i in range(n))
    return f"#version 330\n{outs}\nvoid main() {{ {writes} }}"


def rate(ctx, layout, width, height, frames):
    texs = [ctx.texture((width, height), FORMAT[f][0], dtype=FORMAT[f][1]) for f in layout]
    depth = ctx.depth_texture((width, height))
    fbo = ctx.framebuffer(texs, depth)
    prog = ctx.program(vertex_shader=VS, fragment_shader=fragment(len(layout)))
    prog["u_layers"].value = LAYERS
    vao = ctx.vertex_array(prog, [])
    fbo.use()
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.depth_func = "<"
    draws, clears = [], []
    for i in range(frames + 2):
        qc, qd = ctx.query(time=True), ctx.query(time=True)
        with qc:
            fbo.clear(depth=1.0)
        with qd:
            vao.render(moderngl.TRIANGLES, vertices=3, instances=LAYERS)
        ctx.finish()
        if i >= 2:
            draws.append(qd.elapsed * 1e-9)
            clears.append(qc.elapsed * 1e-6)
    ctx.disable(moderngl.DEPTH_TEST)
    for o in (vao, prog, fbo, depth, *texs):
        o.release()
    return width * height * LAYERS / statistics.median(draws) / 1e9, statistics.median(clears)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--frames", type=int, default=10)
    args = ap.parse_args(argv)
    ctx = create_headless()
    for layout in LAYOUTS:
        gpix, clear_ms = rate(ctx, layout, args.width, args.height, args.frames)
        print(json.dumps({"layout": " + ".join(layout), "gpixel_s": round(gpix, 3),
                          "bytes_per_pixel": sum(FORMAT[f][2] for f in layout) + 4,
                          "clear_ms": round(clear_ms, 4), "size": [args.width, args.height],
                          "renderer": ctx.info["GL_RENDERER"], "commit": timing.commit()}))
    ctx.release()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
