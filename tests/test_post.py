"""Post effects on small llvmpipe renders: bloom and anti-aliasing are skipped when off,
leave ``frame.hdr`` alone when on, and do what they are for."""
from __future__ import annotations

import numpy as np
import pytest

import rawk
from rawk.meshes import primitive
from rawk.readback import read
from rawk.scene import transform_matrix
from rawk.stages.bloom import LEVELS
from rawk.stages.resolve import ResolveStage

TOP = dict(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
OFF = {"bloom.strength": 0.0, "aa": "none"}


def hot_spot_scene():
    """A grey floor with a white box under a strong small light: radiance up to ~22."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material(albedo=(0.5, 0.5, 0.5)))
    scene.add_mesh(primitive("box", extents=[0.3, 0.3, 0.3]), material=rawk.Material(albedo=(1, 1, 1)),
                   transform=transform_matrix((0.4, 0.15, -0.3)))
    scene.add_light(rawk.PointLight(position=(0.4, 0.6, -0.3), radius=0.6, intensity=40))
    return scene


def square_scene(angle):
    """A uniformly lit (ambient only) square turned by `angle` about y: hard straight edges."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(1, 1, 1))
    scene.add_mesh(primitive("plane", size=[2.5, 2.5]), material=rawk.Material(albedo=(0.7, 0.7, 0.7)),
                   transform=transform_matrix((0.1, 0, 0.05), (0, angle, 0)))
    return scene


def srgb_decode(c):
    c = np.asarray(c, np.float64) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def plain_renderer(gl_ctx, w, h, settings):
    """A renderer whose pipeline has no bloom or AA stage at all: the plain display."""
    r = rawk.Renderer(w, h, settings=rawk.Settings.from_dict(settings), ctx=gl_ctx)
    r.pipeline.stages = [s for s in r.pipeline.stages if s.name not in ("bloom", "aa")]
    return r


class _SeparateResolve(ResolveStage):
    def absorbs(self, following, settings) -> bool:
        return False


@pytest.mark.parametrize("tonemap", ["linear", "reinhard", "aces"])
def test_resolve_absorbing_display_equals_the_two_passes(gl_ctx, tonemap):
    scene = hot_spot_scene()
    scene.background = (0.3, 0.02, 4.0)
    settings = {"tonemap": tonemap, "exposure": 0.7, **OFF}
    with plain_renderer(gl_ctx, 48, 40, settings) as r:
        one = r.render(scene)
        r.pipeline.stages = [_SeparateResolve() if s.name == "resolve" else s for s in r.pipeline.stages]
        two = r.render(scene)
    assert one.stats["stages"][-1] == "resolve+display" and two.stats["stages"][-2:] == ["resolve", "display"]
    assert "hdr#back" not in one.stats["targets"]
    assert np.array_equal(one.hdr, two.hdr)
    # The absorbed tone map sees the radiance in registers, the display pass the hdr target's
    # fp32 copy of it: equal up to the compilers' arithmetic.
    diff = np.abs(one.color.astype(int) - two.color)
    assert diff.max() <= 1 and (diff > 0).mean() < 0.05


def test_bloom_off_and_aa_none_are_identities(gl_ctx, render):
    scene = hot_spot_scene()
    with plain_renderer(gl_ctx, 48, 40, {"tonemap": "aces"}) as r:
        plain = r.render(scene)
    frame = render(scene, 48, 40, tonemap="aces", **OFF)
    assert frame.stats["stages"] == plain.stats["stages"] == ["geometry", "lighting", "resolve+display"]
    assert not [t for t in frame.stats["targets"] if t.startswith(("bloom.", "aa.")) or t in ("post", "color#back")]
    assert np.array_equal(frame.color, plain.color)
    assert np.array_equal(frame.hdr, plain.hdr)
    # ... and turned on they do change the picture, but never frame.hdr.
    for on in ({"bloom.strength": 0.3, "aa": "none"}, {"bloom.strength": 0.0, "aa": "fxaa"},
               {"bloom.strength": 0.0, "aa": "mlaa"}):
        changed = render(scene, 48, 40, tonemap="aces", **on)
        assert np.array_equal(changed.hdr, plain.hdr)
        assert (changed.color != plain.color).any()
    assert gl_ctx.error == "GL_NO_ERROR"


@pytest.mark.parametrize("threshold", [0.0, 1.0])
@pytest.mark.parametrize("width", [64, 63])
def test_bloom_adds_strength_times_the_bright_energy_far_and_wide(gl_ctx, threshold, width):
    """post = hdr + strength * (sum of the levels' blurs of the bright part) / levels: the
    light added is `strength` times the bright part's energy (within 8 %: border clamping
    and an odd size's dropped column), it reaches pixels far from the bright ones, and it
    falls off with distance."""
    strength = 0.5
    settings = {"bloom.strength": strength, "bloom.threshold": threshold, "aa": "none"}
    with rawk.Renderer(width, 64, settings=rawk.Settings.from_dict(settings), ctx=gl_ctx) as r:
        frame = r.render(hot_spot_scene())
        post = read(r.pipeline, r.texture("post"), 3).astype(np.float64)
    hdr = frame.hdr.astype(np.float64)
    lum = hdr @ [0.2126, 0.7152, 0.0722]
    bright = hdr * (np.maximum(lum - threshold, 0) / np.maximum(lum, 1e-4))[..., None]
    added = post - hdr
    assert bright.sum() > 100
    assert added.sum() == pytest.approx(strength * bright.sum(), rel=0.08)
    assert added.min() > -1e-2                      # fp16 rounding of the sum, nothing taken away
    ys, xs = np.nonzero(bright.max(axis=-1) > 0.5)
    cy, cx = ys.mean(), xs.mean()
    dist = np.hypot(*np.meshgrid(np.arange(64) - cy, np.arange(width) - cx, indexing="ij"))
    ring = lambda r0, r1: added[(dist >= r0) & (dist < r1)].mean()
    assert ring(10, 14) > ring(20, 24) > ring(30, 34) > 1e-3
    assert LEVELS == 6 and len([t for t in frame.stats["targets"] if t.startswith("bloom.")]) == LEVELS
    assert gl_ctx.error == "GL_NO_ERROR"


@pytest.mark.parametrize("aa", ["fxaa", "mlaa"])
@pytest.mark.parametrize("angle", [8, 17, 30])
def test_aa_reduces_the_error_of_a_hard_edge(render, aa, angle):
    """Against a 4x4-supersampled render box-filtered in linear light, the mean error on
    the edge pixels falls well below the aliased render's (measured on llvmpipe: FXAA
    0.23 / 0.33 / 0.48 and MLAA 0.26 / 0.37 / 0.60 of it at 8 / 17 / 30 degrees; both
    work best on long, flat stair steps) and the whole image's error falls too."""
    scene = square_scene(angle)
    settings = {"bloom.strength": 0.0, "tonemap": "linear"}
    hi = srgb_decode(render(scene, 256, 256, aa="none", **settings).color)
    ref = hi.reshape(64, 4, 64, 4, 3).mean(axis=(1, 3))
    edge = (ref.max(axis=-1) > 0.02) & (ref.max(axis=-1) < 0.98 * ref.max())
    assert edge.sum() > 100
    error = {}
    for mode in ("none", aa):
        frame = render(scene, 64, 64, aa=mode, **settings)
        error[mode] = np.abs(srgb_decode(frame.color) - ref).mean(axis=-1)
    assert error[aa][edge].mean() < {8: 0.3, 17: 0.42, 30: 0.65}[angle] * error["none"][edge].mean()
    assert error[aa].mean() < error["none"].mean()


def test_aa_changes_only_edge_pixels(render):
    """Pixels away from any edge are copied bit for bit."""
    scene = square_scene(17)
    settings = {"bloom.strength": 0.0, "tonemap": "linear"}
    base = render(scene, 64, 64, aa="none", **settings).color.astype(int)
    lum = base @ [0.2126, 0.7152, 0.0722]
    pad = np.pad(lum, 2, mode="edge")
    local = np.max([np.abs(pad[2 + dy:66 + dy, 2 + dx:66 + dx] - lum) for dy in range(-2, 3) for dx in range(-2, 3)], axis=0)
    flat = local == 0                        # no change in luma within 2 pixels
    assert flat.sum() > 2000
    for aa in ("fxaa", "mlaa"):
        out = render(scene, 64, 64, aa=aa, **settings)
        assert np.array_equal(out.color[flat], base[flat])
        assert "aa" in out.stats["stages"]
