"""gbuffer=compact (octahedral RG16 normals, 8-bit gamma-2 albedo and specular, 8-bit log power)
against the full fp16 layout, the closed form and the reference: each encoding's error
bound (docs/NUMERICS.md, "G-buffer layouts"), the shading it gives, the material id and
skin mask, the normal and albedo outputs, and every light path."""
from __future__ import annotations

import math
from pathlib import Path

import moderngl
import numpy as np
import pytest
from conftest import light_sums, pixel_rays, plane_hits
from test_outputs import busy_scene
from test_render import ANGLED, bounded_scene, exact_plane, plane_scene
from test_skin import sphere_on_floor

import rawk
from rawk import model, shaders
from rawk.context import compute_available
from rawk.errors import ContextError
from rawk.stages.base import FORMATS
from rawk.stages.geometry import LAYOUTS, MATERIAL_ID

ROOT = Path(__file__).resolve().parent.parent

# -- the encodings' closed-form bounds (docs/NUMERICS.md) -------------------------------------
# Octahedral codes step 1/32767 in [-1, 1]^2, so rounding moves each coordinate by at most
# h = 1/65534; at an octahedron face's centre (|P| = 1/sqrt(3)) the displacement (h, h) moves
# the point by sqrt(6) h at right angles to it: the angle is at most 3 sqrt(2) h.
OCT_MAX_ANGLE = 3.0 * math.sqrt(2.0) / 65534.0
# fp16 stores each component within 2^-11 relative when rounding, 2^-10 when truncating
# (llvmpipe truncates fp32 -> fp16): the renormalised direction turns by at most that.
FP16_MAX_ANGLE = 2.0 ** -10
# 8-bit log2(1 + power) over [0, 12]: half a step is 6/255 in log2(1 + power).
POWER_LOG2_HALF_STEP = 6.0 / 255.0
POWER_MAX = 4095.0


def colour_error(c):
    """Largest |decoded - c| of a compact colour: sqrt(c) is rounded to the nearest of 255
    steps, so it moves by at most half a step, and c by at most (sqrt(c) + 1/510)^2 - c
    (the step above is the larger: the decoding is convex); fp32 adds ~1e-7."""
    c = np.minimum(np.asarray(c, np.float64), 1.0)
    return (np.sqrt(c) + 0.5 / 255) ** 2 - c + 1e-6


def colour_codes(c):
    """The compact layout's stored colour: round(255 sqrt(c)) / 255, squared."""
    g = np.round(np.sqrt(np.clip(c, 0.0, 1.0)) * 255) / 255
    return g * g


def lobe_bound(power, normal_angle, power_rel):
    """Largest change of max(N.H, 0)^n when the normal turns by normal_angle and the power
    n is multiplied by 1 + power_rel: x^n changes by at most x^n * t * power_rel with
    t = -n ln x, at most power_rel / e; d/dtheta cos^n(theta) is at most sqrt(n / e)."""
    return power_rel / math.e + math.sqrt(power / math.e) * normal_angle


def compact_power_rel(power):
    """The compact power's largest relative error: (1 + n) is kept within 2^(6/255)."""
    return (2.0 ** POWER_LOG2_HALF_STEP - 1.0) * (1.0 + power) / max(power, 1e-12)


# -- the encodings on the GPU, through glsl/include/gbuffer.glsl itself -----------------------
VERT = """
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""
ENCODE = """
uniform sampler2D s_input;    // xyz unit normal, w power
layout(location = 0) out vec4 o_normal;
layout(location = 1) out vec4 o_albedo;
layout(location = 2) out vec4 o_specular;
void main() {
    vec4 v = texelFetch(s_input, ivec2(gl_FragCoord.xy), 0);
    gbuffer_encode(v.xyz, v.w, vec3(0.5), 1.0, vec3(0.5), o_normal, o_albedo, o_specular);
}
"""
DECODE = """
out vec4 o_value;
void main() { o_value = gbuffer_normal_power(ivec2(gl_FragCoord.xy)); }
"""


def _source(compact: bool, body: str) -> str:
    head = "#version 330 core\n" + "".join(f"#define {k} {v}\n" for k, v in model.GLSL.items())
    return head + f"#define GBUFFER_COMPACT {int(compact)}\n" + shaders.read("include/gbuffer.glsl") + body


def roundtrip(ctx, normals: np.ndarray, powers: np.ndarray, layout: str) -> np.ndarray:
    """(normals, powers) through the layout's G-buffer targets: encoded by gbuffer_encode()
    into them, decoded by gbuffer_normal_power(); (N, 4) float32 of xyz normal, w power."""
    compact = layout == "compact"
    n = len(normals)
    w = 1024
    h = -(-n // w)
    data = np.zeros((h * w, 4), np.float32)
    data[:, 2] = 1.0
    data[:n, :3], data[:n, 3] = normals, powers
    src = ctx.texture((w, h), 4, data.tobytes(), dtype="f4")
    targets = []
    for slot in ("gbuffer.normal", "gbuffer.albedo", "gbuffer.specular"):
        fmt = LAYOUTS[layout][slot].format
        comps, dtype, _ = FORMATS[fmt]
        targets.append(ctx.texture((w, h), comps, dtype=dtype))
    out = ctx.texture((w, h), 4, dtype="f4")
    enc = ctx.program(vertex_shader="#version 330 core\n" + VERT, fragment_shader=_source(compact, ENCODE))
    dec = ctx.program(vertex_shader="#version 330 core\n" + VERT, fragment_shader=_source(compact, DECODE))
    fbo_enc, fbo_dec = ctx.framebuffer(targets), ctx.framebuffer([out])
    objects = [src, out, enc, dec, fbo_enc, fbo_dec, *targets]
    # moderngl binds the current framebuffer again after making one: never leave ours bound.
    outer = ctx.fbo if isinstance(ctx.fbo, moderngl.Framebuffer) else ctx.detect_framebuffer(0)
    try:
        for t in targets + [src]:
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
        src.use(0)
        enc["s_input"].value = 0
        fbo_enc.use()
        vao = ctx.vertex_array(enc, [])
        vao.render(moderngl.TRIANGLES, vertices=3)
        vao.release()
        targets[0].use(0)
        targets[2].use(1)
        dec["s_normal"].value = 0
        if "s_specular" in dec:
            dec["s_specular"].value = 1
        fbo_dec.use()
        vao = ctx.vertex_array(dec, [])
        vao.render(moderngl.TRIANGLES, vertices=3)
        vao.release()
        got = np.frombuffer(out.read(), np.float32).reshape(-1, 4)[:n].copy()
    finally:
        outer.use()
        for o in objects:
            o.release()
    assert ctx.error == "GL_NO_ERROR"
    return got


def directions(count: int, seed: int = 0) -> np.ndarray:
    """Uniform random unit vectors, with the axes and the octahedron's face centres."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(count, 3))
    special = [np.eye(3), -np.eye(3), np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                                  for sz in (-1, 1)], np.float64)]
    v = np.concatenate([*special, v])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    b = b.astype(np.float64)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def test_octahedral_normals_stay_within_the_closed_form_bound_and_reach_it(gl_ctx):
    n = directions(1 << 20)
    got = roundtrip(gl_ctx, n.astype(np.float32), np.full(len(n), 16.0, np.float32), "compact")
    err = angles(n, got[:, :3])
    assert np.isfinite(err).all()
    # fp32 inputs and decoding add ~1e-7 rad.
    assert err.max() <= OCT_MAX_ANGLE + 2e-7, (err.max(), OCT_MAX_ANGLE)
    # ... and the bound is tight: a million directions come within 10 % of it.
    assert err.max() >= 0.9 * OCT_MAX_ANGLE, (err.max(), OCT_MAX_ANGLE)
    # -1, 0 and 1 are codes: the axes come back exactly.
    np.testing.assert_array_equal(got[:6, :3], n[:6].astype(np.float32))
    np.testing.assert_allclose(np.linalg.norm(got[:, :3], axis=1), 1.0, atol=1e-6)


def test_compact_normals_beat_the_full_layouts_fp16_normals(gl_ctx):
    n = directions(1 << 18, seed=1)
    powers = np.full(len(n), 16.0, np.float32)
    full = angles(n, roundtrip(gl_ctx, n.astype(np.float32), powers, "full")[:, :3])
    compact = angles(n, roundtrip(gl_ctx, n.astype(np.float32), powers, "compact")[:, :3])
    assert full.max() <= FP16_MAX_ANGLE
    assert compact.max() < full.max() / 4, (compact.max(), full.max())


def test_specular_power_round_trip(gl_ctx):
    powers = np.concatenate([[0.0, 1e-3, 0.5, 1.0, 2048.0, POWER_MAX, 5000.0, 1e5],
                             np.geomspace(0.01, 2048.0, 4000)])
    up = np.tile([[0.0, 0.0, 1.0]], (len(powers), 1)).astype(np.float32)
    got = roundtrip(gl_ctx, up, powers.astype(np.float32), "compact")[:, 3].astype(np.float64)
    assert got[0] == 0.0                                 # power 0 stays 0: pow(x, 0) = 1
    kept = powers <= POWER_MAX
    err = np.abs(np.log2(1 + got[kept]) - np.log2(1 + powers[kept]))
    assert err.max() <= POWER_LOG2_HALF_STEP * (1 + 1e-4), err.max()
    assert err.max() >= 0.9 * POWER_LOG2_HALF_STEP         # the bound is the one reached
    np.testing.assert_allclose(got[~kept], POWER_MAX, rtol=1e-5)   # clamped
    # The full layout: fp16, within one unit in the last place (2^-10 relative).
    full = roundtrip(gl_ctx, up, powers.astype(np.float32), "full")[:, 3].astype(np.float64)
    small = powers <= 2048
    np.testing.assert_allclose(full[small], powers[small], rtol=2.0 ** -10, atol=2.0 ** -24)


# -- what the layouts hold ---------------------------------------------------------------------
def colour_bytes(layout: str) -> int:
    return sum(FORMATS[t.format][2] for t in LAYOUTS[layout].values()) + FORMATS["r32f"][2]


def test_compact_writes_16_bytes_of_colour_a_pixel_against_28(render):
    assert colour_bytes("full") == 28 and colour_bytes("compact") == 16
    scene = plane_scene(ANGLED)
    with rawk.Renderer(16, 16, settings=rawk.Settings(gbuffer="compact")) as r:
        r.render(scene)
        formats = {slot: r.pipeline._specs[slot][0].format for slot in LAYOUTS["compact"]}
        assert formats == {slot: t.format for slot, t in LAYOUTS["compact"].items()}
        assert r.pipeline.textures["gbuffer.normal"].components == 2


def test_every_gbuffer_fetch_is_the_includes():
    """Readers decode through include/gbuffer.glsl: no other shader fetches its targets."""
    offenders = []
    for path in (ROOT / "glsl").rglob("*"):
        if path.suffix in (".frag", ".comp", ".glsl", ".vert", ".geom") and path.name != "gbuffer.glsl":
            text = path.read_text()
            for sampler in ("s_normal", "s_albedo", "s_specular"):
                # (forward.frag's s_albedo is its material's texture, sampled with texture())
                if f"texelFetch({sampler}" in text:
                    offenders.append(f"{path.relative_to(ROOT)}: {sampler}")
    assert not offenders, offenders


def test_a_reader_built_without_the_layout_fails_by_name(gl_ctx):
    cache = shaders.ProgramCache(gl_ctx)
    with pytest.raises(ContextError, match="GBUFFER_COMPACT"):
        cache.get("fullscreen.vert", "resolve/resolve.frag", defines={"HAS_LIGHT": True, "SPECULAR_RGB": False,
                                                                       "DISPLAY": False, "HDR": True})
    cache.release()


# -- shading: the closed form ------------------------------------------------------------------
def glossy_plane(power):
    lights = [rawk.PointLight(position=(-0.6, 0.8, 0.0), color=(1.0, 0.1, 0.05), intensity=1.5, radius=3.0),
              rawk.PointLight(position=(0.7, 1.2, 0.3), color=(0.1, 0.2, 1.0), intensity=1.5, radius=3.0),
              rawk.PointLight(position=(0.0, 0.6, 1.2), color=(0.9, 0.9, 0.8), intensity=1.0, radius=3.0)]
    albedo, specular = (0.3, 0.45, 0.2), (0.8, 0.7, 0.5)
    scene = plane_scene(ANGLED, albedo, specular=specular, power=power)
    for light in lights:
        scene.add_light(light)
    return scene, lights, albedo, specular


def shading_bound(layout, diffuse, spec_rgb, albedo, specular, power):
    """Per pixel, the largest |radiance - exact| the layout's encodings allow (rgba32f light
    buffer, exact RGB specular), plus the 2e-3 the full layout's closed-form tests allow."""
    albedo, specular = np.asarray(albedo), np.asarray(specular)
    if layout == "compact":
        d_albedo, d_spec = colour_error(albedo), colour_error(specular)
        lobe = lobe_bound(power, OCT_MAX_ANGLE, compact_power_rel(power))
    else:
        d_albedo, d_spec = albedo * 2.0 ** -10, specular * 2.0 ** -10
        lobe = lobe_bound(power, FP16_MAX_ANGLE, 2.0 ** -10)
    return diffuse * d_albedo + spec_rgb * d_spec + diffuse * specular * lobe + 2e-3


@pytest.mark.parametrize("power", [16.0, 256.0, 2048.0])
def test_glossy_plane_within_each_layouts_bound_of_the_closed_form(render, power):
    scene, lights, albedo, specular = glossy_plane(power)
    w, h = 128, 96
    exact, diffuse, spec_rgb, _, _ = exact_plane(ANGLED, w, h, lights, albedo, np.asarray(specular), power)
    on = np.isfinite(exact).all(axis=-1)
    assert (spec_rgb[on].max(axis=-1) > 0.05).sum() > 20          # a highlight on screen
    frames = {}
    for layout in ("full", "compact"):
        frame = render(scene, w, h, gbuffer=layout, specular="rgb", light_buffer="rgba32f")
        frames[layout] = frame.hdr
        bound = shading_bound(layout, diffuse, spec_rgb, albedo, specular, power)
        err = np.abs(frame.hdr - np.nan_to_num(exact))
        assert (err[on] <= bound[on]).all(), (layout, (err - bound)[on].max())
    # The layouts differ (the compact one is really in use) but within both bounds.
    gap = np.abs(frames["compact"] - frames["full"])[on]
    assert gap.max() > 1e-4
    both = (shading_bound("compact", diffuse, spec_rgb, albedo, specular, power)
            + shading_bound("full", diffuse, spec_rgb, albedo, specular, power))[on]
    assert (gap <= both).all()


def test_glossy_scene_against_the_reference(gl_ctx):
    """The reference (rawk.reference, as rawk bench measures) of a sphere and plane at power
    2048: compact's RMSE stays within 1.5x of the full layout's plus an 8-bit step's share."""
    from rawk.bench import errors
    from rawk.reference import render_reference
    scene, _, _, _ = glossy_plane(2048.0)
    scene.add_mesh(rawk.meshes.primitive("sphere", radius=0.4, segments=48),
                   material=rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.9, specular_power=2048.0),
                   transform=rawk.scene.transform_matrix((0.0, 0.4, 0.3)))
    w, h = 96, 64
    truth = render_reference(scene, w, h).hdr.astype(np.float64)
    keys = {"specular": "rgb", "light_buffer": "rgba32f", "aa": "none", "bloom.strength": 0.0}
    out = {}
    for layout in ("full", "compact"):
        with rawk.Renderer(w, h, ctx=gl_ctx, settings=rawk.Settings(gbuffer=layout, **keys)) as r:
            out[layout] = errors(r.render(scene).hdr.astype(np.float64), truth)
    # 8-bit albedo and specular: about 1 % of the radiance, so the RMSE grows by at most that.
    scale = float(np.sqrt(np.mean(truth[np.isfinite(truth)] ** 2)))
    assert out["compact"]["rmse"] <= 1.5 * out["full"]["rmse"] + 0.01 * scale, out
    assert out["compact"]["max_err"] <= out["full"]["max_err"] + 0.05 * float(np.nanmax(truth)), out


# -- the material id and skin --------------------------------------------------------------------
def skin_masks(gl_ctx, layout, mask):
    scene, _ = sphere_on_floor()
    keys = {"sss.mode": "jittered", "sss.width": 0.1, "aa": "none", "bloom.strength": 0.0}
    with rawk.Renderer(48, 32, ctx=gl_ctx, strict_gl=True,
                       settings=rawk.Settings(gbuffer=layout, **keys)) as r:
        next(s for s in r.pipeline.stages if s.name == "skin").mask = mask
        frame = r.render(scene)
        tex = r.pipeline.textures["skin.diffuse"]
        dtype = {"f2": np.float16, "f4": np.float32}[tex.dtype]
        skin = np.frombuffer(tex.read(), dtype).reshape(tex.height, tex.width, 4)[..., 3] > 0
        albedo = r.pipeline.textures["gbuffer.albedo"]
        if layout == "compact":
            ids = np.frombuffer(albedo.read(), np.uint8).reshape(albedo.height, albedo.width, 4)[..., 3]
        else:
            ids = np.frombuffer(albedo.read(), np.float16).reshape(albedo.height, albedo.width, 4)[..., 3]
    assert gl_ctx.error == "GL_NO_ERROR"
    return skin, ids.astype(np.float64), frame


@pytest.mark.parametrize("mask", ["stencil", "discard"])
def test_skin_mask_and_material_ids_are_the_full_layouts(gl_ctx, mask):
    full_skin, full_ids, _ = skin_masks(gl_ctx, "full", mask)
    skin, ids, frame = skin_masks(gl_ctx, "compact", mask)
    assert "skin" in frame.stats["stages"]
    assert full_skin.sum() > 100 and (~full_skin).sum() > 100
    np.testing.assert_array_equal(skin, full_skin)
    np.testing.assert_array_equal(ids, full_ids)           # the 8-bit code is the id itself
    assert set(np.unique(ids)) == {MATERIAL_ID["opaque"], MATERIAL_ID["skin"]}
    np.testing.assert_array_equal(skin, ids == MATERIAL_ID["skin"])


# -- the dataset outputs ---------------------------------------------------------------------------
def test_normal_and_albedo_outputs_agree_within_the_encodings(gl_ctx):
    scene = busy_scene()
    out = {}
    for layout in ("full", "compact"):
        with rawk.Renderer(96, 64, ctx=gl_ctx, strict_gl=True, settings=rawk.Settings(gbuffer=layout)) as r:
            out[layout] = r.render(scene, outputs=("normal", "albedo", "depth", "instance"))
    full, compact = out["full"], out["compact"]
    hit = np.isfinite(full.depth)
    assert hit.sum() > 1000 and (~hit).sum() > 100
    np.testing.assert_array_equal(np.isfinite(compact.depth), hit)
    np.testing.assert_array_equal(compact.instance, full.instance)
    for name in ("normal", "albedo"):
        assert getattr(compact, name).dtype == np.float32
        assert (getattr(compact, name)[~hit] == 0).all()
    n_full, n_compact = full.normal[hit].astype(np.float64), compact.normal[hit].astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(n_compact, axis=1), 1.0, atol=1e-6)
    turn = angles(n_full / np.linalg.norm(n_full, axis=1, keepdims=True), n_compact)
    assert turn.max() <= OCT_MAX_ANGLE + FP16_MAX_ANGLE + 1e-6, turn.max()
    a_full, a_compact = full.albedo[hit].astype(np.float64), compact.albedo[hit].astype(np.float64)
    assert (np.abs(a_compact - a_full) <= colour_error(a_full) + 2.0 ** -10 * a_full).all()
    assert np.abs(a_compact - a_full).max() > 1e-4         # 8 bits, not fp16


def test_compact_normal_output_of_a_plane_is_within_the_octahedral_bound(gl_ctx):
    scene = plane_scene(ANGLED, size=6.0)
    with rawk.Renderer(64, 48, ctx=gl_ctx, settings=rawk.Settings(gbuffer="compact")) as r:
        frame = r.render(scene, outputs=("normal", "depth"))
    hit = np.isfinite(frame.depth)
    assert hit.sum() > 500 and (~hit).sum() > 100
    turn = angles(np.tile([[0.0, 1.0, 0.0]], (hit.sum(), 1)), frame.normal[hit])
    assert turn.max() <= OCT_MAX_ANGLE + 1e-6, turn.max()
    assert (frame.normal[~hit] == 0).all()


# -- every light path and specular mode ------------------------------------------------------------
def shadowed_bounded_scene():
    scene = bounded_scene()
    scene.add_light(rawk.PointLight(position=(0.5, 1.5, 0.2), radius=3.0, intensity=0.5, shadows=True))
    return scene


@pytest.mark.parametrize("specular", ["luminance", "rgb"])
@pytest.mark.parametrize("bounds", ["gs", "tiled", "fullscreen", "compute"])
def test_every_light_path_reads_the_compact_layout(render, gl_ctx, bounds, specular):
    if bounds == "compute" and not compute_available(gl_ctx):
        pytest.skip("this driver offers no GL 4.3")
    scene = shadowed_bounded_scene()
    keys = dict(specular=specular, light_buffer="rgba32f", aa="none", bloom__strength=0.0)
    compact = render(scene, 64, 48, gbuffer="compact", light_bounds=bounds, **keys)
    assert compact.stats["light_path"] == bounds
    boxes = render(scene, 64, 48, gbuffer="compact", light_bounds="gs", **keys)
    full = render(scene, 64, 48, gbuffer="full", light_bounds=bounds, **keys)
    assert compact.hdr.max() > 0.1
    # The same G-buffer, another light path: as close as the full layout's paths are.
    assert np.abs(compact.hdr - boxes.hdr).max() < 1e-3
    # Against the full layout: 8-bit albedo (>= 0.4 here: half a step is <= 0.7 % of it), the
    # specular colour and the power's lobe (<= 0.7 %), and the fp16 normals.
    gap = np.abs(compact.hdr - full.hdr)
    assert (gap <= 0.025 * np.abs(full.hdr) + 2e-3).all(), (gap - 0.025 * np.abs(full.hdr)).max()
    assert gap.max() > 1e-4


def test_compact_albedo_output_is_the_stored_code(gl_ctx):
    """Colours are rounded by the include, not the hardware: the albedo read back is
    round(255 sqrt(a))^2 / 255^2 exactly (to fp32), whichever GPU wrote it; > 1 clamps."""
    for albedo in ((0.3, 0.45, 0.2), (0.0123, 0.5, 1.0), (2.0, 0.999, 0.0)):
        scene = plane_scene(ANGLED, albedo=albedo, size=6.0)
        with rawk.Renderer(32, 24, ctx=gl_ctx, settings=rawk.Settings(gbuffer="compact")) as r:
            frame = r.render(scene, outputs=("albedo", "depth"))
        hit = np.isfinite(frame.depth)
        assert hit.sum() > 100
        want = colour_codes(np.asarray(albedo))
        np.testing.assert_allclose(frame.albedo[hit], np.broadcast_to(want, (hit.sum(), 3)), rtol=1e-6, atol=1e-7)
        assert (np.abs(want - np.minimum(albedo, 1.0)) <= colour_error(albedo)).all()
