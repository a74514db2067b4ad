"""Screen-space subsurface scattering: the kernels' derivations (no GL), then small renders
on llvmpipe against what scattering must and must not do."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import pixel_rays

import rawk
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.stages.skin import (DEON_VARIANCES, DEON_WEIGHTS, HABLE_MM, HABLE_TAPS, LUM, gaussian_taps,
                              jittered_kernel)

PLAIN = {"bloom.strength": 0.0, "aa": "none"}
TOP = dict(position=(0.0, 1.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
erf = np.vectorize(math.erf)


# -- kernels, no GL ---------------------------------------------------------------------------
def test_hable_scale_is_the_best_fit_to_deon():
    """HABLE_MM (mm per Hable unit) minimises the luminance-weighted squared difference
    between the 13 taps' response to a straight edge and d'Eon's, over edge orientations."""
    x = np.linspace(-10, 10, 2001)                                   # mm across the edge
    sigma = np.sqrt(DEON_VARIANCES)
    deon = np.array(DEON_WEIGHTS).T @ (0.5 * (1 + erf(x[None] / (sigma[:, None] * math.sqrt(2)))))
    offsets, weights = jittered_kernel(13)
    weights = weights / weights.sum(axis=0)
    angles = np.linspace(0, np.pi * 2, 72, endpoint=False)
    normals = np.stack([np.cos(angles), np.sin(angles)], axis=1)

    def error(mm):
        proj = (normals @ offsets.T) * mm                            # (angles, taps)
        step = (x[None, None, :] + proj[:, :, None] >= 0).astype(float)
        response = np.einsum("atx,tc->acx", step, weights)           # (angles, channels, x)
        return float(np.mean((response - deon[None]) ** 2, axis=(0, 2)) @ LUM)

    lo, hi = 0.30, 0.46                                              # golden-section search
    for _ in range(30):
        a, b = hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo)
        lo, hi = (lo, b) if error(a) < error(b) else (a, hi)
    assert abs((lo + hi) / 2 - HABLE_MM) <= 0.002


def test_jittered_variants_keep_each_rings_energy():
    base_o, base_w = jittered_kernel(13)
    rings = {"direct": slice(0, 1), "mid": slice(1, 7), "wide": slice(7, 13)}
    for n, layout in ((7, {"direct": slice(0, 1), "mid": slice(1, 4), "wide": slice(4, 7)}),
                      (25, {"direct": slice(0, 1), "mid": np.r_[1:7, 13:19], "wide": np.r_[7:13, 19:25]})):
        o, w = jittered_kernel(n)
        assert o.shape == (n, 2) and w.shape == (n, 3)
        for ring, sel in layout.items():
            np.testing.assert_allclose(w[sel].sum(axis=0), base_w[rings[ring]].sum(axis=0), atol=1e-12)
            # Second moment (luminance-weighted) of each ring is kept too.
            m2 = lambda oo, ww: float(np.sum((oo ** 2).sum(axis=1) * (ww @ LUM)))
            assert m2(o[sel], w[sel]) == pytest.approx(m2(base_o[rings[ring]], base_w[rings[ring]]), rel=1e-9)
    o25, w25 = jittered_kernel(25)
    np.testing.assert_allclose(o25.T @ w25, 0, atol=1e-12)           # symmetric: no image shift
    assert np.abs(base_o.T @ base_w).max() > 0.1                     # Hable's own taps are not
    assert len(HABLE_TAPS) == 13


def test_gaussian_taps_are_deons_seven_tap_kernel():
    x, w = gaussian_taps(7)
    np.testing.assert_allclose(x, [-3, -2, -1, 0, 1, 2, 3])
    np.testing.assert_allclose(w, [0.006, 0.061, 0.242, 0.383, 0.242, 0.061, 0.006], atol=6e-4)
    for n in (13, 25):
        x, w = gaussian_taps(n)
        assert x[0] == -3 and x[-1] == 3 and len(x) == n
        # The bins cover +-(3 + half a spacing); the variance stays that of a unit normal.
        assert w.sum() == pytest.approx(math.erf((3 + 3 / (n - 1)) / math.sqrt(2)), rel=1e-12)
        assert abs((w * x * x).sum() / w.sum() - 1) < 0.02


# -- scenes -----------------------------------------------------------------------------------
def sphere_on_floor():
    """A skin sphere (radius 0.5 at (0, 0.5, 0)) on an opaque floor, lit from the side."""
    camera = dict(position=(0.0, 1.0, 3.0), target=(0.0, 0.5, 0.0), fov_y=40.0)
    scene = rawk.Scene(camera=rawk.Camera(**camera), ambient=(0.03, 0.03, 0.03))
    scene.add_mesh(primitive("plane", size=[6, 6]), material=rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.2))
    scene.add_mesh(primitive("sphere", radius=0.5, segments=64),
                   material=rawk.Material(albedo=(0.8, 0.6, 0.5), specular=0.3, specular_power=40, kind="skin"),
                   transform=transform_matrix((0, 0.5, 0)))
    scene.add_light(rawk.PointLight(position=(1.5, 1.5, 1.0), radius=5, intensity=2))
    return scene, camera


def far_light():
    """A light 50 m up with a 500 m radius: over a few metres its N.L and attenuation vary
    by < 0.1 %, so what it lights is uniformly lit."""
    return rawk.PointLight(position=(0, 50, 0), radius=500, intensity=1.0)


def albedo_step():
    """Two coplanar skin planes seen from 1 m above, bright left of x = 0 and black right
    of it, under a uniform light: the diffuse irradiance steps from 0.8 to 0 at x = 0."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP))
    for x, albedo in ((-1.0, (0.8, 0.8, 0.8)), (1.0, (0.0, 0.0, 0.0))):
        scene.add_mesh(primitive("plane", size=[2, 2]), material=rawk.Material(albedo=albedo, kind="skin"),
                       transform=transform_matrix((x, 0, 0)))
    scene.add_light(far_light())
    return scene


def sss(mode, samples=13, width=0.3, **more):
    return {**PLAIN, "sss.mode": mode, "sss.samples": samples, "sss.width": width, **more}


# -- what scattering must not do ----------------------------------------------------------------
@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_non_skin_pixels_are_bitwise_unchanged(render, mode):
    scene, camera = sphere_on_floor()
    w, h = 96, 64
    off = render(scene, w, h, **sss("off", width=0.1)).hdr
    on = render(scene, w, h, **sss(mode, width=0.1))
    assert "skin" in on.stats["stages"]
    # Pixels whose ray passes the sphere by more than 2 % of its radius cannot be skin.
    rays = pixel_rays(camera["position"], camera["target"], (0, 1, 0), camera["fov_y"], w, h)
    d = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    to_centre = np.array([0.0, 0.5, 0.0]) - np.asarray(camera["position"])
    miss = np.linalg.norm(np.cross(d, to_centre), axis=-1)
    not_skin = miss > 0.5 * 1.02
    skin = miss < 0.5 * 0.98
    assert not_skin.sum() > 3000 and skin.sum() > 500
    assert np.array_equal(on.hdr[not_skin], off[not_skin])
    assert np.abs(on.hdr[skin] - off[skin]).max() > 2e-3            # and skin did scatter


@pytest.mark.parametrize("mode", ["jittered", "separable"])
@pytest.mark.parametrize("size", [4.0, 1.2])
@pytest.mark.parametrize("specular", ["luminance", "rgb"])
def test_uniformly_lit_skin_is_unchanged(render, mode, size, specular):
    """A uniformly lit skin plane (with specular, from either light-buffer layout) comes out
    as it went in, within 2 %, also where the plane ends inside the view (size 1.2 of a
    1.15 m wide view) and at the viewport's borders."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[size, size]),
                   material=rawk.Material(albedo=(0.8, 0.55, 0.45), specular=0.3, specular_power=40, kind="skin"))
    scene.add_light(far_light())
    off = render(scene, 48, 48, **sss("off", specular=specular)).hdr
    on = render(scene, 48, 48, **sss(mode, samples=25 if mode == "separable" else 13, specular=specular))
    lit = off.max(axis=-1) > 0.1
    assert lit.sum() > 1500
    rel = np.abs(on.hdr - off)[lit] / off[lit]
    assert rel.max() < 0.02
    assert np.array_equal(on.hdr[~lit], off[~lit])


@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_no_bleeding_across_a_depth_discontinuity(render, mode):
    """A red skin sphere 1.5 m from the camera in front of a blue skin wall 6 m away. The
    wall is uniformly lit, so scattering must leave it as it is, right up to the sphere's
    silhouette, where a depth-blind kernel would pull the sphere's red in."""
    camera = dict(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), fov_y=40.0)
    scene = rawk.Scene(camera=rawk.Camera(**camera))
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material(albedo=(0.1, 0.2, 0.8), kind="skin"),
                   transform=transform_matrix((0, 0, -6), (90, 0, 0)))
    scene.add_mesh(primitive("sphere", radius=0.3, segments=48),
                   material=rawk.Material(albedo=(0.9, 0.3, 0.2), kind="skin"), transform=transform_matrix((0, 0, -1.5)))
    scene.add_light(rawk.PointLight(position=(0, 0, 50), radius=500, intensity=1.0))
    w = h = 64
    plain = render(scene, w, h, **sss("off"))
    off, depth = plain.hdr, plain.depth
    on = render(scene, w, h, **sss(mode, width=1.0)).hdr   # kernel radius 15 px on the wall, 58 on the sphere
    wall = depth > 5.0
    sphere = depth < 2.0
    assert wall.sum() > 2500 and sphere.sum() > 300
    rel = np.abs(on - off)[wall] / off[wall]
    assert rel.max() < 3e-3
    assert np.abs(on - off)[sphere].max() > 0.01                     # the sphere itself scattered


# -- what scattering must do ---------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_red_spreads_farther_into_the_dark_than_blue(render, mode):
    w, h = 64, 32
    frame = render(albedo_step(), w, h, **sss(mode, samples=25))
    profile = frame.hdr[4:-4].mean(axis=0)            # per column, across the step at column 32
    lit = profile[:16].mean(axis=0)
    dark = profile[32:] / lit                         # share of the lit level in the dark half
    red, blue = dark[:, 0], dark[:, 2]
    # Red carries d'Eon's wide Gaussians, blue almost only the narrow ones.
    assert red.sum() > 2.5 * blue.sum()
    reach = lambda c: int(np.nonzero(c > 0.005)[0].max(initial=-1))
    assert reach(red) >= reach(blue) + 2
    assert blue[2:].max() < 0.005 < red[2]


def test_jittered_is_close_to_separable(render):
    """The error of the jittered kernel against the separable reference (25 taps), as a
    fraction of what scattering changes, over the pixels it changes at the edge. Measured on
    llvmpipe: 0.43 with 13 taps, 0.36 with 25, 0.62 with 7: the jittered disc is sparse,
    Hable's 13 taps are lopsided, and its bilinear taps blur sub-pixel lobes that the
    separable path (sampling the profile per pixel, as the reference) leaves sharp."""
    ref = render(albedo_step(), 64, 32, **sss("separable", samples=25)).hdr
    off = render(albedo_step(), 64, 32, **sss("off")).hdr
    band = np.abs(ref - off).max(axis=-1) > 1e-3
    assert band.sum() > 100
    for n, bound in ((13, 0.47), (25, 0.40), (7, 0.68)):
        jit = render(albedo_step(), 64, 32, **sss("jittered", samples=n)).hdr
        err = np.linalg.norm((jit - ref)[band]) / np.linalg.norm((off - ref)[band])
        assert err < bound, (n, err)


def test_stencil_and_discard_select_the_same_pixels(gl_ctx):
    scene, _ = sphere_on_floor()
    out = {}
    for mask in ("stencil", "discard"):
        for mode in ("jittered", "separable"):
            with rawk.Renderer(48, 32, settings=rawk.Settings.from_dict(sss(mode, width=0.1)), ctx=gl_ctx) as r:
                next(s for s in r.pipeline.stages if s.name == "skin").mask = mask
                out[mask, mode] = r.render(scene).hdr
    for mode in ("jittered", "separable"):
        assert np.array_equal(out["stencil", mode], out["discard", mode])
    assert gl_ctx.error == "GL_NO_ERROR"


# -- what runs -----------------------------------------------------------------------------------
def test_no_skin_runs_no_skin_stage_and_allocates_no_skin_target(render):
    scene, _ = sphere_on_floor()
    with_skin = render(scene, 32, 32, **sss("separable"))
    assert "skin" in with_skin.stats["stages"]
    assert {"skin.diffuse", "skin.temp", "skin.blur"} <= set(with_skin.stats["targets"])
    for inst in scene.meshes:
        inst.material = rawk.Material(albedo=(0.8, 0.6, 0.5))
    for mode in ("jittered", "separable"):
        stats = render(scene, 32, 32, **sss(mode)).stats
        assert "skin" not in stats["stages"]
        assert not [t for t in stats["targets"] if t.startswith("skin.")]
    scene, _ = sphere_on_floor()
    stats = render(scene, 32, 32, **sss("off")).stats
    assert "skin" not in stats["stages"] and not [t for t in stats["targets"] if t.startswith("skin.")]


def test_skin_scene_changes_between_frames(gl_ctx):
    """Skin removed and added back on one renderer: the stage and its targets follow."""
    scene, _ = sphere_on_floor()
    with rawk.Renderer(32, 32, settings=rawk.Settings.from_dict(sss("jittered")), ctx=gl_ctx) as r:
        first = r.render(scene)
        sphere = scene.meshes[1]
        material = sphere.material
        sphere.material = rawk.Material(albedo=(0.8, 0.6, 0.5))
        plain = r.render(scene)
        sphere.material = material
        again = r.render(scene)
    assert "skin" in first.stats["stages"] and "skin" not in plain.stats["stages"]
    assert "skin.diffuse" not in plain.stats["targets"]
    assert np.array_equal(first.hdr, again.hdr)
    assert gl_ctx.error == "GL_NO_ERROR"
