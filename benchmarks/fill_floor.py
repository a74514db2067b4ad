"""The light pass against the GPU's own floor: the additive RGBA16F blend rate of a trivial
full-screen shader, the pixels each light's box covers, and the light pass's time over the
time those pixels cost at that rate.

    python benchmarks/fill_floor.py [--width 1920 --height 1080 --lights 1024 --frames 10]

Prints JSON lines: ``floor`` (Gpixel/s of a constant shader blending into RGBA16F, median of
``--frames`` timed draws of 32 full-screen triangles each), then per ``light_bounds`` the
median GPU ms of the ``lighting`` stage, the fragments its boxes send to the shader (those
that pass the far-side depth test; counted by the light shader's COUNT_PIXELS variant into
an RGBA32F light buffer), and ``over_floor`` = lighting ms / (fragments / floor rate). The scene is the RawK demo with ``--lights`` point
lights; every stage but the light pass is left as it is.
"""
from __future__ import annotations

import argparse
import json
import statistics

import moderngl
import numpy as np

import rawk
import timing
from rawk.demo import demo_scene
from rawk.stages.lighting import light_fragments

LAYERS = 32   # full-screen triangles per timed draw: long enough for the timer to resolve

FLOOR_VS = """#version 330
void main() {
    vec2 p = vec2(gl_VertexID & 1, gl_VertexID >> 1) * 4.0 - 1.0;
    gl_Position = vec4(p, 0.0, 1.0);
}"""
FLOOR_FS = """#version 330
out vec4 o;
void main() { o = vec4(1e-3, 2e-3, 3e-3, 4e-3); }"""


def blend_floor(ctx: moderngl.Context, width: int, height: int, frames: int) -> float:
    """Gpixel/s of additive blending into an RGBA16F target by a constant shader."""
    tex = ctx.texture((width, height), 4, dtype="f2")
    fbo = ctx.framebuffer([tex])
    prog = ctx.program(vertex_shader=FLOOR_VS, fragment_shader=FLOOR_FS)
    vao = ctx.vertex_array(prog, [])
    fbo.use()
    ctx.enable(moderngl.BLEND)
    ctx.blend_func = moderngl.ONE, moderngl.ONE
    times = []
    for i in range(frames + 2):
        fbo.clear()
        q = ctx.query(time=True)
        with q:
            vao.render(moderngl.TRIANGLES, vertices=3, instances=LAYERS)
        ctx.finish()
        if i >= 2:
            times.append(q.elapsed * 1e-9)
    ctx.disable(moderngl.BLEND)
    for o in (vao, prog, fbo, tex):
        o.release()
    return LAYERS * width * height / statistics.median(times) / 1e9


def covered_pixels(r: rawk.Renderer, scene: rawk.Scene) -> int:
    """Fragments the light pass's boxes send to the shader in one frame (after the depth
    test, before any discard)."""
    return int(light_fragments(r, scene).astype(np.float64).sum().round())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--lights", type=int, default=1024)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--gpu", type=int)
    args = ap.parse_args()
    commit = timing.commit()
    w, h = args.width, args.height
    scene = demo_scene(lights=args.lights)
    with rawk.Renderer(w, h, gpu=args.gpu) as r:
        rate = blend_floor(r.ctx, w, h, args.frames)
        info = {"renderer": r.ctx.info["GL_RENDERER"], "gl_version": r.ctx.info["GL_VERSION"], "commit": commit}
    print(json.dumps({"kind": "floor", "size": [w, h], "gpixel_per_s": round(rate, 3), **info}), flush=True)
    for bounds in ("gs", "fullscreen"):
        settings = rawk.Settings(light_bounds=bounds, light_buffer="rgba16f")
        with rawk.Renderer(w, h, gpu=args.gpu, settings=settings) as r:
            ms = timing.frames(r, scene, args.frames).gpu_ms["lighting"]
        count_settings = rawk.Settings(light_bounds=bounds, light_buffer="rgba32f")
        with rawk.Renderer(w, h, gpu=args.gpu, settings=count_settings) as r:
            pixels = covered_pixels(r, scene)
        floor_ms = pixels / (rate * 1e9) * 1e3
        print(json.dumps({"kind": "light_pass", "light_bounds": bounds, "lights": len(scene.lights),
                          "size": [w, h], "lighting_ms": round(ms, 3), "covered_pixels": pixels,
                          "covered_per_screen": round(pixels / (w * h), 2),
                          "floor_ms": round(floor_ms, 3), "over_floor": round(ms / floor_ms, 2),
                          **info}), flush=True)


if __name__ == "__main__":
    main()
