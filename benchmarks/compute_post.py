"""Would the passes after lighting gain from compute shaders? The memory pattern of each,
written once as a full-screen fragment pass (GL 3.3) and once as the same code in a GL 4.3
compute shader, timed side by side with GL time queries.

    python benchmarks/compute_post.py [--width 1920 --height 1080 --reps 20]

Patterns (the work of rawk's pass of that name, not its exact shader):

* ``resolve``: four RGBA16F reads per pixel (albedo, specular, light buffer, emission), a few
  multiply-adds, one RGBA16F write;
* ``skin``: 13 taps of an RGBA16F image along one axis, each weighted by the depth
  difference to the centre (a second R32F read per tap), one RGBA16F write;
* ``bloom_down``: a half-size target, four bilinear reads of the full-size RGBA16F image per
  pixel;
* ``fxaa``: nine RGBA8 reads (the 3x3 neighbourhood's luma), a blend, one RGBA8 write.

Prints one JSON line per pattern, then a Markdown table: GPU ms by time query and wall ms
with the GPU drained before and after, for both paths, and their ratios. A compute variant of a rawk pass is worth building only where this
ratio is well above 1 on the GPU at hand.
"""
from __future__ import annotations

import argparse
import json
import time

import moderngl
import numpy as np

# Each pattern: (output size divisor, output format, GLSL body computing `vec4 result` at
# integer pixel `c` of the output; `size` is the full-size input's size).
PATTERNS = {
    "resolve": (1, "f2", """
        vec4 a = texelFetch(t0, c, 0), s = texelFetch(t1, c, 0);
        vec4 l = texelFetch(t2, c, 0), e = texelFetch(t3, c, 0);
        vec3 spec = l.rgb / (dot(l.rgb, vec3(0.2126, 0.7152, 0.0722)) + 1e-4) * l.a * s.rgb;
        result = vec4(a.rgb * (l.rgb + 0.02) + spec + e.rgb, 1.0);"""),
    "skin": (1, "f2", """
        float d0 = texelFetch(depth, c, 0).r;
        vec3 sum = vec3(0.0); float wsum = 0.0;
        for (int i = -6; i <= 6; ++i) {
            ivec2 q = clamp(c + ivec2(i * 2, 0), ivec2(0), size - 1);
            float w = exp(-float(i * i) * 0.08) / (1.0 + 40.0 * abs(texelFetch(depth, q, 0).r - d0));
            sum += w * texelFetch(t0, q, 0).rgb; wsum += w;
        }
        result = vec4(sum / wsum, 1.0);"""),
    "bloom_down": (2, "f2", """
        vec2 uv = (vec2(c) * 2.0 + 1.0) / vec2(size);
        vec2 px = 1.0 / vec2(size);
        result = 0.25 * (texture(t0, uv + vec2(-px.x, -px.y)) + texture(t0, uv + vec2(px.x, -px.y))
                       + texture(t0, uv + vec2(-px.x, px.y)) + texture(t0, uv + vec2(px.x, px.y)));"""),
    "fxaa": (1, "u1", """
        float lmin = 1.0, lmax = 0.0; vec3 avg = vec3(0.0);
        for (int y = -1; y <= 1; ++y) for (int x = -1; x <= 1; ++x) {
            vec3 v = texelFetch(t4, clamp(c + ivec2(x, y), ivec2(0), size - 1), 0).rgb;
            float l = dot(v, vec3(0.299, 0.587, 0.114));
            lmin = min(lmin, l); lmax = max(lmax, l); avg += v;
        }
        vec3 m = texelFetch(t4, c, 0).rgb;
        result = vec4(mix(m, avg / 9.0, clamp((lmax - lmin) * 4.0, 0.0, 1.0)), 1.0);"""),
}

SAMPLERS = "uniform sampler2D t0, t1, t2, t3, t4, depth;\nuniform ivec2 size;\n"


def inputs(ctx, w: int, h: int) -> list[moderngl.Texture]:
    rng = np.random.default_rng(0)
    out = [ctx.texture((w, h), 4, rng.uniform(0, 1, (h, w, 4)).astype("f2").tobytes(), dtype="f2")
           for _ in range(4)]
    out.append(ctx.texture((w, h), 4, rng.integers(0, 256, (h, w, 4), dtype="u1").tobytes()))
    out.append(ctx.texture((w, h), 1, rng.uniform(3, 9, (h, w)).astype("f4").tobytes(), dtype="f4"))
    for t in out:
        t.filter = (moderngl.LINEAR, moderngl.LINEAR)
        t.repeat_x = t.repeat_y = False
    return out


def bind(prog, textures, w, h) -> None:
    for unit, (name, tex) in enumerate(zip(("t0", "t1", "t2", "t3", "t4", "depth"), textures)):
        tex.use(unit)
        if name in prog:
            prog[name] = unit
    if "size" in prog:       # dropped by the compiler where a pattern never reads it
        prog["size"] = (w, h)


def timed(ctx, go, reps: int) -> tuple[float, float]:
    """Median GPU ms (time query) and wall ms (drained before and after) of ``go``."""
    go()
    ctx.finish()
    gpu, wall = [], []
    for _ in range(reps):
        q = ctx.query(time=True)
        t0 = time.perf_counter()
        with q:
            go()
        ctx.finish()
        wall.append((time.perf_counter() - t0) * 1e3)
        gpu.append(q.elapsed / 1e6)
    return float(np.median(gpu)), float(np.median(wall))


def fragment_ms(ctx, textures, body, div, dtype, w, h, reps) -> tuple[float, float]:
    prog = ctx.program(
        vertex_shader="#version 330\nin vec2 p; void main() { gl_Position = vec4(p, 0.0, 1.0); }",
        fragment_shader="#version 330\n" + SAMPLERS + "out vec4 o;\nvoid main() {\n"
                        "    ivec2 c = ivec2(gl_FragCoord.xy); vec4 result;" + body + "\n    o = result;\n}")
    vao = ctx.vertex_array(prog, [(ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], "f4")), "2f", "p")])
    fbo = ctx.framebuffer([ctx.texture((w // div, h // div), 4, dtype=dtype)])

    def go():
        fbo.use()
        bind(prog, textures, w, h)
        vao.render()
    return timed(ctx, go, reps)


def compute_ms(ctx, textures, body, div, dtype, w, h, reps) -> tuple[float, float]:
    fmt = "rgba16f" if dtype == "f2" else "rgba8"
    ow, oh = w // div, h // div
    cs = ctx.compute_shader(
        "#version 430\nlayout(local_size_x = 16, local_size_y = 8) in;\n" + SAMPLERS +
        f"layout({fmt}, binding = 0) writeonly uniform image2D o;\nvoid main() {{\n"
        f"    ivec2 c = ivec2(gl_GlobalInvocationID.xy);\n    if (c.x >= {ow} || c.y >= {oh}) return;\n"
        "    vec4 result;" + body + "\n    imageStore(o, c, result);\n}")
    out = ctx.texture((ow, oh), 4, dtype=dtype)

    def go():
        bind(cs, textures, w, h)
        out.bind_to_image(0, read=False, write=True)
        cs.run((ow + 15) // 16, (oh + 7) // 8)
    return timed(ctx, go, reps)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--reps", type=int, default=20)
    args = ap.parse_args()
    w, h = args.width, args.height
    ctx = moderngl.create_context(standalone=True, backend="egl", require=430)
    textures = inputs(ctx, w, h)     # the same inputs for every pattern and path
    rows = []
    for name, (div, dtype, body) in PATTERNS.items():
        frag = fragment_ms(ctx, textures, body, div, dtype, w, h, args.reps)
        comp = compute_ms(ctx, textures, body, div, dtype, w, h, args.reps)
        rows.append((name, frag, comp))
        print(json.dumps({"pattern": name, "w": w, "h": h, "fragment_gpu_ms": round(frag[0], 4),
                          "compute_gpu_ms": round(comp[0], 4), "fragment_wall_ms": round(frag[1], 4),
                          "compute_wall_ms": round(comp[1], 4), "renderer": ctx.info["GL_RENDERER"]}),
              flush=True)
    print(f"\n{ctx.info['GL_RENDERER']}, {w}x{h}, median of {args.reps}; GPU ms (time queries) and "
          "wall ms (drained before and after; the one to read where time queries miss compute "
          "dispatches, as on llvmpipe)")
    print("| pattern | fragment GPU / wall ms | compute GPU / wall ms | fragment / compute (GPU, wall) |")
    print("|---|---|---|---|")
    for name, (fg, fw), (cg, cw) in rows:
        print(f"| {name} | {fg:.3f} / {fw:.3f} | {cg:.3f} / {cw:.3f} | "
              f"{fg / max(cg, 1e-6):.2f}, {fw / cw:.2f} |")


if __name__ == "__main__":
    main()
