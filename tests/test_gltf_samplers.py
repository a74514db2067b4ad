"""glTF samplers: wrapS/wrapT (REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT) per axis and
NEAREST magnification, on the GPU and in the reference, against closed forms.

A 2 x 2 plane seen straight down by an orthographic camera fills the image, with texcoords
running from -1 to 2 on both axes (three periods of a 4 x 4 texture of distinct texels,
about 5 pixels a texel at 64 px: magnified, so mip level 0 is what both read). Pixel
(c, r) then sees U = 3 (c + 1/2) / W - 1, V = 2 - 3 (r + 1/2) / H, and the albedo output
shows the sRGB-decoded texel (glTF material: metallic 0, base colour factor 1).
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_gltf_materials import prim_of, write_glb

import rawk
from rawk.errors import RawkWarning
from rawk.meshes import load_mesh_file, primitive
from rawk.reference import render_reference
from rawk.reference_materials import srgb_decode
from rawk.scene import transform_matrix
from rawk.scene.material import Sampler

SIZE = 64
REPEAT, CLAMP, MIRROR, NEAREST, LINEAR = 10497, 33071, 33648, 9728, 9729
TEXELS = np.random.default_rng(7).permutation(256)[:48].reshape(4, 4, 3)   # all distinct
IMAGE = np.concatenate([TEXELS, np.full((4, 4, 1), 255)], axis=2).astype(np.uint8)
COLOURS = srgb_decode(IMAGE[:, :, :3] / 255.0)          # what the albedo output shows
# A texel's colour on the GPU: GL's sRGB decode (llvmpipe approximates it, 1.6e-3 off at
# most here) in the fp16 albedo target (5e-4 at 1).
EXACT = 2.5e-3


def wide_plane(material: int = 0) -> dict:
    """The plane as a GLB primitive, its texcoords stretched from [0, 1] to [-1, 2]."""
    plane = prim_of(primitive("plane", size=[2.0, 2.0]), material=material)
    return {**plane, "texcoords": plane["texcoords"] * 3.0 - 1.0}


def model(tmp_path, sampler: dict | None, name: str = "plane.glb"):
    """The plane in a GLB whose one texture has ``sampler`` (None: no sampler)."""
    texture = {"source": 0} if sampler is None else {"source": 0, "sampler": 0}
    return write_glb(tmp_path / name, [wide_plane()],
                     [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}}],
                     images=[IMAGE], textures=[texture], samplers=None if sampler is None else [sampler])


def scene_of(path) -> rawk.Scene:
    camera = rawk.Camera.orthographic(2.0, position=(0, 5, 0), target=(0, 0, 0), up=(0, 0, -1), far=10)
    scene = rawk.Scene(camera=camera)
    scene.add_mesh(path)
    return scene


def albedo(gl_ctx, scene: rawk.Scene) -> np.ndarray:
    with rawk.Renderer(SIZE, SIZE, ctx=gl_ctx, strict_gl=True) as r:
        return r.render(scene, outputs=("albedo",)).albedo


def pixel_uv():
    centre = (np.arange(SIZE) + 0.5) / SIZE
    return np.meshgrid(3.0 * centre - 1.0, 2.0 - 3.0 * centre)    # U (columns), V (rows)


# The closed forms, on integer texel coordinates (written apart from the reference's).
CLOSED = {"repeat": lambda i: i % 4, "clamp_to_edge": lambda i: np.clip(i, 0, 3),
          "mirrored_repeat": lambda i: np.where(i % 8 < 4, i % 8, 7 - i % 8)}
NAMES = {REPEAT: "repeat", CLAMP: "clamp_to_edge", MIRROR: "mirrored_repeat"}


@pytest.mark.parametrize("wrap_s, wrap_t", [(REPEAT, REPEAT), (CLAMP, CLAMP), (MIRROR, MIRROR),
                                            (CLAMP, MIRROR), (MIRROR, REPEAT)])
def test_nearest_magnification_shows_the_wrapped_texel_exactly(tmp_path, gl_ctx, wrap_s, wrap_t):
    """At texel interiors (a fifth of a texel from its edges), the GPU and the reference
    show exactly the texel the closed form of each axis's wrap names, no blending."""
    path = model(tmp_path, {"wrapS": wrap_s, "wrapT": wrap_t, "magFilter": NEAREST})
    (part,) = load_mesh_file(path)
    assert part.material.sampler("texture") == Sampler(NAMES[wrap_s], NAMES[wrap_t], "nearest")
    u, v = pixel_uv()
    x, y = u * 4, (1.0 - v) * 4                        # texel coordinates; rows top-first
    interior = (np.abs(x - np.floor(x) - 0.5) < 0.3) & (np.abs(y - np.floor(y) - 0.5) < 0.3)
    col = CLOSED[NAMES[wrap_s]](np.floor(x).astype(int))
    row = CLOSED[NAMES[wrap_t]](np.floor(y).astype(int))
    expected = COLOURS[row, col][interior]
    scene = scene_of(path)
    gpu, ref = albedo(gl_ctx, scene)[interior], render_reference(scene, SIZE, SIZE).albedo[interior]
    assert interior.mean() > 0.25
    np.testing.assert_allclose(gpu, expected, atol=EXACT)
    np.testing.assert_allclose(ref, expected, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("wrap_s, wrap_t", [(REPEAT, REPEAT), (CLAMP, CLAMP), (MIRROR, MIRROR),
                                            (CLAMP, MIRROR)])
def test_bilinear_wrapping_matches_the_reference(tmp_path, gl_ctx, wrap_s, wrap_t):
    """Linear magnification: GPU and reference agree everywhere within what GL leaves to
    the implementation (the filter weights' precision: 2^-8 per axis on NVIDIA and
    Direct3D's minimum, times the largest step between neighbouring texels) plus the
    albedo target's rounding; clamped, the corner beyond half a texel is the corner texel."""
    path = model(tmp_path, {"wrapS": wrap_s, "wrapT": wrap_t, "magFilter": LINEAR, "minFilter": 9987})
    scene = scene_of(path)
    gpu, ref = albedo(gl_ctx, scene), render_reference(scene, SIZE, SIZE).albedo
    step = max(np.abs(np.diff(COLOURS, axis=a)).max() for a in (0, 1))
    error = np.abs(gpu - ref).max(axis=-1)
    assert error.max() < 2 * step / 256 + EXACT, error.max()
    if wrap_s == wrap_t == CLAMP:
        u, v = pixel_uv()
        corner = (u < 0.1) & (v > 0.9)                  # past the top-left texel's centre
        assert corner.sum() > 50
        np.testing.assert_allclose(gpu[corner], np.broadcast_to(COLOURS[0, 0], gpu[corner].shape),
                                   atol=EXACT)


def test_mirroring_reflects_the_texture_about_its_edges(tmp_path):
    """The reference's mirrored repeat is symmetric about 0 and 1 (what it reads at -u and
    at 2 - v is what it reads at u and v) and repeat is periodic: bilinear, texel centres
    and edges included."""
    from rawk.reference_materials import sample
    t = np.linspace(0.0, 1.0, 97)[:, None]
    uv = np.hstack([t, 1.0 - t * 0.7])
    mirrored = Sampler("mirrored_repeat", "mirrored_repeat")
    inside = sample(IMAGE, uv, sampler=mirrored)
    np.testing.assert_allclose(sample(IMAGE, uv * [-1, 1], sampler=mirrored), inside, atol=1e-12)
    np.testing.assert_allclose(sample(IMAGE, uv * [1, -1] + [0, 2], sampler=mirrored), inside, atol=1e-12)
    # Inside [1/8, 7/8] (half a texel from the edges) no wrap reaches any texel.
    middle = (t[:, 0] > 0.125) & (t[:, 0] < 0.875) & (uv[:, 1] > 0.125) & (uv[:, 1] < 0.875)
    np.testing.assert_allclose(inside[middle], sample(IMAGE, uv)[middle], atol=1e-12)
    np.testing.assert_allclose(sample(IMAGE, uv + [1, -1]), sample(IMAGE, uv), atol=1e-12)


def test_explicit_repeat_and_an_invalid_wrap_render_as_no_sampler(tmp_path, gl_ctx):
    """REPEAT spelt out is the default (bit-identical frames); a wrap value glTF does not
    define gets one warning naming the file and reads as REPEAT / LINEAR."""
    plain = albedo(gl_ctx, scene_of(model(tmp_path, None)))
    explicit = model(tmp_path, {"wrapS": REPEAT, "wrapT": REPEAT, "magFilter": LINEAR}, "explicit.glb")
    assert load_mesh_file(explicit)[0].material.samplers is None
    np.testing.assert_array_equal(albedo(gl_ctx, scene_of(explicit)), plain)
    bad = write_glb(tmp_path / "bad.glb", [wide_plane(), wide_plane()],
                    [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}}],
                    images=[IMAGE], textures=[{"source": 0, "sampler": 0}],
                    samplers=[{"wrapS": 12345, "wrapT": "CLAMP", "magFilter": NEAREST}])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parts = load_mesh_file(bad)
    mine = [w for w in caught if issubclass(w.category, RawkWarning)]
    assert len(mine) == 1 and "bad.glb" in str(mine[0].message), [str(w.message) for w in mine]
    assert "wrapS 12345" in str(mine[0].message) and "REPEAT" in str(mine[0].message)
    # The valid key is kept; the invalid ones read as REPEAT.
    assert parts[0].material.sampler("texture") == Sampler(mag="nearest")
    linear = write_glb(tmp_path / "bad_linear.glb", [wide_plane()],
                       [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0}}],
                       images=[IMAGE], textures=[{"source": 0, "sampler": 3}], samplers=[{}])
    with pytest.warns(RawkWarning, match="bad_linear.glb"):
        scene = scene_of(linear)
    np.testing.assert_array_equal(albedo(gl_ctx, scene), plain)


def test_one_image_under_two_samplers_is_read_both_ways(tmp_path, gl_ctx):
    """Two materials share the image through textures with different samplers: each part
    shows its own wrap (the GPU keeps a texture per image and sampler)."""
    prims = [wide_plane(i) for i in (0, 1)]
    path = write_glb(tmp_path / "two.glb", prims,
                     [{"pbrMetallicRoughness": {"baseColorTexture": {"index": i}, "metallicFactor": 0.0}}
                      for i in (0, 1)], images=[IMAGE],
                     textures=[{"source": 0, "sampler": 0}, {"source": 0, "sampler": 1}],
                     samplers=[{"wrapS": CLAMP, "wrapT": CLAMP, "magFilter": NEAREST},
                               {"wrapS": MIRROR, "wrapT": MIRROR, "magFilter": NEAREST}])
    parts = load_mesh_file(path)
    assert parts[0].material.texture is parts[1].material.texture
    u, v = pixel_uv()
    x, y = u * 4, (1.0 - v) * 4
    interior = (np.abs(x - np.floor(x) - 0.5) < 0.3) & (np.abs(y - np.floor(y) - 0.5) < 0.3)
    camera = rawk.Camera.orthographic(2.0, position=(0, 5, 0), target=(0, 0, 0), up=(0, 0, -1), far=10)
    with rawk.Renderer(SIZE, SIZE, ctx=gl_ctx, strict_gl=True) as r:
        assert {p.material.sampler("texture").wrap_s for p in parts} == {"clamp_to_edge", "mirrored_repeat"}
        for shown, hidden in ((0, 1), (1, 0)):
            wrap = parts[shown].material.sampler("texture").wrap_s
            scene = rawk.Scene(camera=camera)       # both textures on the GPU at once
            scene.add_mesh(parts[shown].geometry, material=parts[shown].material)
            scene.add_mesh(parts[hidden].geometry, material=parts[hidden].material,
                           transform=transform_matrix((0.0, -3.0, 0.0)))      # behind it
            frame = r.render(scene, outputs=("albedo",)).albedo
            expected = COLOURS[CLOSED[wrap](np.floor(y).astype(int)), CLOSED[wrap](np.floor(x).astype(int))]
            np.testing.assert_allclose(frame[interior], expected[interior], atol=EXACT)
