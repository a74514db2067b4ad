"""Stages and shaders of the user's own: the colour-grade stage of examples/custom_stage.py
does in the pipeline what numpy does to ``frame.hdr``, its GLSL file is found and its rawk
includes resolve, and the program of examples/shadows_in_your_shader.py, lit through rawk's
shadow lookup, shows the umbra rawk's own frame shows."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import moderngl
import numpy as np
import pytest
from PIL import Image

import rawk
from rawk.errors import ContextError
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.shaders import ProgramCache, source

from test_viewer import ROOT, xvfb

EXAMPLES = ROOT / "examples"
REC709 = np.array([0.2126, 0.7152, 0.0722])


def example(name: str):
    """An example's module, imported from its file (examples/ is no package)."""
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


custom_stage = example("custom_stage")


def graded(stage, hdr: np.ndarray) -> np.ndarray:
    """grade.frag in numpy (float64): matrix, saturation about Rec. 709 luminance, gain, lift."""
    rgb = hdr.astype(np.float64) @ stage.matrix.T
    grey = (rgb @ REC709)[..., None]
    rgb = grey + stage.saturation * (rgb - grey)
    return np.maximum(rgb * np.array(stage.gain) + np.array(stage.lift), 0.0)


def renderer(gl_ctx, **settings) -> rawk.Renderer:
    return rawk.Renderer(64, 36, settings=rawk.Settings(**settings), ctx=gl_ctx, strict_gl=True)


@pytest.mark.parametrize("bloom", [0.04, 0.0], ids=["bloom", "no-bloom"])
def test_the_grade_stage_does_what_numpy_does_to_frame_hdr(gl_ctx, bloom):
    """Tolerance 1e-6 (absolute and relative): ``hdr`` is RGBA32F and the pass computes in
    fp32, so the GPU's result differs from numpy's float64 grade of the same fp32 input by
    the rounding of a 3-term dot product, a luminance, a mix and a multiply-add: a few fp32
    ulps (2^-24 relative each) of values below ~1.5, measured 1.5e-7 on llvmpipe. A stage
    writing an fp16 target (``radiance_target`` under the default light buffer) would need
    ~1e-3 instead: fp16 keeps 11 significant bits."""
    scene = custom_stage.build()
    stage = custom_stage.ColorGrade(gain=(1.1, 1.0, 0.95), lift=(0.004, 0.0, 0.0))
    with renderer(gl_ctx, **{"bloom.strength": bloom}) as r:
        plain = r.render(scene)
        r.add_stage(stage)
        frame = r.render(scene)
    assert plain.hdr.max() > 0.5 and (plain.hdr == 0).mean() < 0.9, "a lit scene"
    np.testing.assert_allclose(frame.hdr, graded(stage, plain.hdr), rtol=1e-6, atol=1e-6)
    assert np.abs(frame.color.astype(int) - plain.color).mean() > 1, "the grade is in the displayed image"
    assert "grade" in frame.stats["gpu_ms"]


@pytest.mark.parametrize("bloom", [0.04, 0.0], ids=["bloom", "no-bloom"])
def test_an_identity_grade_leaves_the_frame_as_it_was(gl_ctx, bloom):
    """The in-place update copies every pixel: with the identity grade, hdr and the display
    colour are those of the frame without the stage (colour within one 8-bit step: mix()
    may round its fp32 result by an ulp)."""
    scene = custom_stage.build()
    with renderer(gl_ctx, **{"bloom.strength": bloom}) as r:
        plain = r.render(scene)
        r.add_stage(custom_stage.ColorGrade(matrix=np.eye(3), saturation=1.0))
        frame = r.render(scene)
    np.testing.assert_allclose(frame.hdr, plain.hdr, rtol=1e-6, atol=1e-7)
    assert np.abs(frame.color.astype(int) - plain.color).max() <= 1


def test_the_grade_is_placed_by_its_slots_and_among_hdr_editors_by_its_position(gl_ctx):
    """Reading and rewriting hdr puts it after resolve (hdr's maker) and before bloom and
    display (its readers) from anywhere in the list; among the stages that draw over or
    update hdr (transparent) the list's order holds."""
    scene = custom_stage.build()
    glass = rawk.Material(albedo=(0.9, 0.9, 0.9), kind="transparent", opacity=0.5)
    scene.add_mesh(primitive("box", extents=[0.5, 0.5, 0.5]), material=glass,
                   transform=transform_matrix((0, 0.3, 1.5)))
    plans = {}
    for where in ("end", "after=transparent", "before=geometry", "before=transparent"):
        with renderer(gl_ctx) as r:
            r.add_stage(custom_stage.ColorGrade(), **dict([where.split("=")]) if "=" in where else {})
            plans[where] = r.plan(scene)
    last = ["geometry", "shadows", "lighting", "resolve", "transparent", "grade", "bloom", "display", "aa"]
    assert plans["end"] == plans["after=transparent"] == last
    assert plans["before=geometry"] == plans["before=transparent"] == [
        "geometry", "shadows", "lighting", "resolve", "grade", "transparent", "bloom", "display", "aa"]


# -- a user's GLSL file -------------------------------------------------------------------

USER_FRAG = """#include "include/common.glsl"
out vec4 o_color;
void main() { o_color = vec4(vec3(lum(vec3(1.0, 0.0, 0.0))), 1.0); }
"""


def draw_one_pixel(ctx, prog) -> float:
    """The red channel a full-screen pass of ``prog`` writes (the caller's binding kept)."""
    bound = ctx.fbo
    fbo = ctx.simple_framebuffer((1, 1), components=4, dtype="f4")
    vao = ctx.vertex_array(prog, [])
    fbo.use()
    vao.render(moderngl.TRIANGLES, vertices=3)
    red = float(np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32)[0])
    bound.use()
    vao.release()
    fbo.release()
    return red


def test_a_users_glsl_file_builds_with_rawks_includes(gl_ctx, tmp_path, monkeypatch):
    path = tmp_path / "mine.frag"
    path.write_text(USER_FRAG)
    cache = ProgramCache(gl_ctx)
    try:
        for name in (path, str(path)):             # a Path, an absolute str
            prog = cache.get("fullscreen.vert", name)
            assert draw_one_pixel(gl_ctx, prog) == pytest.approx(0.2126)
        monkeypatch.chdir(tmp_path)                # a relative str naming no file of glsl/
        assert draw_one_pixel(gl_ctx, cache.get("fullscreen.vert", "mine.frag")) == pytest.approx(0.2126)
        # rawk's own names still mean rawk's files.
        assert cache.get("fullscreen.vert", "display/tonemap.frag", defines={"TONEMAP": 0})
    finally:
        cache.release()
    assert gl_ctx.error == "GL_NO_ERROR"


def test_a_missing_or_broken_users_file_is_a_context_error_naming_it(gl_ctx, tmp_path):
    cache = ProgramCache(gl_ctx)
    try:
        missing = tmp_path / "nowhere" / "grade.frag"
        for name in (missing, str(missing)):
            with pytest.raises(ContextError, match=f"shader file {missing} is missing"):
                cache.get("fullscreen.vert", name)
        broken = tmp_path / "broken.frag"
        broken.write_text('#include "include/common.glsl"\nout vec4 o;\nvoid main() {\n  o = vec4(nothing_here);\n}\n')
        with pytest.raises(ContextError) as e:
            cache.get("fullscreen.vert", broken)
        assert f"{broken}:4" in str(e.value) and "nothing_here" in str(e.value)
    finally:
        cache.release()
    assert gl_ctx.error in ("GL_NO_ERROR", "GL_INVALID_OPERATION")
    gl_ctx.error   # read the flag: the next test starts clean


# -- rawk's shadow lookup in other programs ---------------------------------------------------

LOOKUP_MAIN = """
uniform vec3 u_light_pos;
out vec4 o_color;
void main() { o_color = vec4(rawk_shadow(vec3(0.0), vec3(0.0, 1.0, 0.0), u_light_pos, 4.0, 0)); }
"""


def test_the_shadow_lookup_source_stands_alone_and_includes_in_rawk_programs(gl_ctx, tmp_path):
    text = source("include/shadow_lookup.glsl")
    directives = [line.split()[0] for line in text.splitlines() if line.startswith("#")]
    assert not {"#include", "#version", "#line"} & set(directives), directives
    assert text.count("float shadow_visibility(") == 1 and text.count("const mat3 CUBE_FACE[6]") == 1
    assert text.index("const mat3 CUBE_FACE") < text.index("float shadow_visibility(") < text.rindex("float rawk_shadow(")
    vertex = "#version 330 core\nvoid main() { gl_Position = vec4(0.0, 0.0, 0.0, 1.0); }\n"
    prog = gl_ctx.program(vertex_shader=vertex, fragment_shader="#version 330 core\n" + text + LOOKUP_MAIN)
    assert {"s_shadow", "u_shadow_res", "u_esm_k", "u_bias", "u_light_pos"} <= set(prog)
    prog.release()
    # In a program rawk builds, the same file is an #include (cube_faces.glsl once).
    path = tmp_path / "lookup.frag"
    path.write_text('#include "include/shadow_lookup.glsl"\n#include "include/cube_faces.glsl"\n' + LOOKUP_MAIN)
    cache = ProgramCache(gl_ctx)
    try:
        assert {"s_shadow", "u_bias"} <= set(cache.get("fullscreen.vert", path))
    finally:
        cache.release()
    assert gl_ctx.error == "GL_NO_ERROR"


shadows_example = example("shadows_in_your_shader")
W, H, FRAMES = 160, 90, 3


@pytest.fixture(scope="module")
def window_shots(tmp_path_factory) -> dict[str, np.ndarray]:
    """The example's last frame (FRAMES - 1: the light has moved twice), with and without
    the shadow lookup, as linear floats in [0, 1]."""
    folder = tmp_path_factory.mktemp("shadows_in_your_shader")
    shots = {}
    for name, flags in (("shadowed", ()), ("unshadowed", ("--no-shadows",))):
        run = xvfb([sys.executable, str(EXAMPLES / "shadows_in_your_shader.py"), "--width", str(W),
                    "--height", str(H), "--frames", str(FRAMES), "--screenshot", f"{name}.png", *flags],
                   cwd=folder)
        assert run.returncode == 0, run.stderr
        shots[name] = np.asarray(Image.open(folder / f"{name}.png").convert("RGB")).astype(np.float64) / 255
    return shots


def test_your_shader_shows_the_umbra_rawk_shows(window_shots, gl_ctx):
    """Shadowed floor pixels (visibility < 1/2, visibility = direct light shadowed over
    direct light unshadowed, each picture against its own unshadowed twin) agree with
    rawk's frame of the same scene: IoU > 0.95 and under 1 % of the floor classed
    differently. Both look up the same maps through the same shadow.glsl code, but rawk
    rebuilds each receiver from its fp32 linear depth and fp16 G-buffer normal in view
    space while the example interpolates world positions and normals, and the example's
    picture is 8-bit: only pixels whose visibility lies within a hair of 1/2, on the
    umbra's one-texel-wide filtered edge, can differ (measured: none at 256x144)."""
    scene, light = shadows_example.build()
    light.position = shadows_example.orbit(FRAMES - 1)
    with rawk.Renderer(W, H, ctx=gl_ctx, strict_gl=True) as r:
        lit = r.render(scene, outputs=("hdr", "instance"))
        light.shadows = False
        bare = r.render(scene, outputs=("hdr",))
    floor = lit.instance == 0
    ambient = scene.ambient[0] * 0.8                 # the floor's albedo: red channel, grey floor
    direct_rawk, direct_mine = bare.hdr[..., 0] - ambient, window_shots["unshadowed"][..., 0] - ambient
    # Where the light reaches well (its falloff is rawk's in both) and the floor is seen.
    judged = floor & (direct_rawk > 0.1) & (direct_mine > 0.1)
    assert judged.sum() > 0.5 * floor.sum() > 0.2 * W * H
    np.testing.assert_allclose(direct_mine[judged], direct_rawk[judged], atol=3 / 255)   # same light
    vis_rawk = (lit.hdr[..., 0] - ambient) / np.where(judged, direct_rawk, 1)
    vis_mine = (window_shots["shadowed"][..., 0] - ambient) / np.where(judged, direct_mine, 1)
    rawk_umbra, my_umbra = judged & (vis_rawk < 0.5), judged & (vis_mine < 0.5)
    assert rawk_umbra.sum() > 100, "the box and the sphere cast shadows onto the floor"
    iou = (rawk_umbra & my_umbra).sum() / (rawk_umbra | my_umbra).sum()
    mismatch = (rawk_umbra != my_umbra).sum() / judged.sum()
    assert iou > 0.95 and mismatch < 0.01, (iou, mismatch)
    # The shadowed picture is the unshadowed one outside the shadows (a lookup, not a tint).
    outside = judged & ~my_umbra & (vis_rawk > 0.99)
    np.testing.assert_allclose(window_shots["shadowed"][outside], window_shots["unshadowed"][outside],
                               atol=1.5 / 255)
