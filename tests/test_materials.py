"""The screen-space material system (rawk/materials.py): the registry as the one source of a
kind's id, pass, slots and reference model; marble's profile against Jensen et al.'s dipole
(no GL); then small renders on llvmpipe of a skin sphere and a marble sphere on an opaque
floor, and of lit/dark steps, against the closed forms and the CPU reference."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import rawk
from rawk.materials import (HABLE_MM, LUM, SCREEN_SPACE_KINDS, ScreenSpaceKind, jittered_kernel,
                            profile_energy, ring_kernel)
from rawk.meshes import primitive
from rawk.model import (MARBLE_ETA, MARBLE_SIGMA_A, MARBLE_SIGMA_S, MARBLE_VARIANCES, MARBLE_WEIGHTS,
                        PROFILE_RADIUS_MM)
from rawk.reference import render_reference
from rawk.scene import transform_matrix
from rawk.stages import MATERIAL_ID, ScatterStage, default_stages

PLAIN = {"bloom.strength": 0.0, "aa": "none"}
TOP = dict(position=(0.0, 1.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov_y=60.0)
SKIN, MARBLE = SCREEN_SPACE_KINDS["skin"], SCREEN_SPACE_KINDS["marble"]
erf = np.vectorize(math.erf)


# -- the registry is the single source -----------------------------------------------------------
def test_material_ids_stages_and_slots_come_from_the_registry():
    assert list(SCREEN_SPACE_KINDS) == ["skin", "marble"]
    assert MATERIAL_ID == {"opaque": 0, **{k.name: k.id for k in SCREEN_SPACE_KINDS.values()}}
    assert len(set(MATERIAL_ID.values())) == len(MATERIAL_ID)
    scatter = [st for st in default_stages() if isinstance(st, ScatterStage)]
    assert [st.name for st in scatter] == list(SCREEN_SPACE_KINDS)      # one pass per kind
    settings = rawk.Settings(**{"sss.mode": "separable"})
    for st in scatter:
        assert st.kind is SCREEN_SPACE_KINDS[st.name]
        assert set(st.writes(settings)) == {"hdr", *(f"{st.name}.{p}" for p in ("diffuse", "temp", "blur"))}
    # The skin pass keeps its name (timings' key) and its slots.
    assert "skin.diffuse" in scatter[0].writes(settings)
    assert SKIN.radius_mm == PROFILE_RADIUS_MM == pytest.approx(8.166, abs=1e-3)
    assert MARBLE.radius_mm == pytest.approx(3 * math.sqrt(104.8576))
    with pytest.raises(ValueError, match="skin"):
        ScatterStage("granite")


def test_material_kind_choices_are_the_registered_kinds(tmp_path):
    schema = json.loads((Path(rawk.__file__).parent / "schemas" / "scene.schema.json").read_text())
    assert schema["$defs"]["material"]["properties"]["kind"]["enum"] == ["opaque", *SCREEN_SPACE_KINDS,
                                                                         "transparent"]
    with pytest.raises(rawk.SceneError) as info:
        rawk.Material(kind="granite")
    for name in ("opaque", "transparent", *SCREEN_SPACE_KINDS):
        assert f"'{name}'" in str(info.value)
    scene = {"rawk_scene": 1, "camera": {"position": [0, 1, 3], "target": [0, 0.4, 0]},
             "materials": {"stone": {"albedo": [0.85, 0.85, 0.8], "kind": "marble"}},
             "meshes": [{"primitive": "sphere", "radius": 0.4, "material": "stone"}],
             "lights": [{"type": "point", "position": [1, 2, 2], "radius": 8}]}
    path = tmp_path / "marble.json"
    path.write_text(json.dumps(scene))
    loaded = rawk.Scene.load(path)
    assert loaded.meshes[0].material.kind == "marble"
    assert loaded.material_kinds() == {"marble"}
    scene["materials"]["stone"]["kind"] = "granite"
    path.write_text(json.dumps(scene))
    with pytest.raises(rawk.SceneError, match=r"\$\.materials\.stone\.kind.*'marble'"):
        rawk.Scene.load(path)


def test_a_kind_is_checked_when_registered():
    good = dict(name="jade", id=3, variances=(0.1, 1.0), weights=((0.5, 0.5, 0.5), (0.5, 0.5, 0.5)),
                source="test")
    ScreenSpaceKind(**good).check()
    for bad in ({"name": "opaque"}, {"id": 0}, {"id": 256}, {"variances": (1.0, 0.1)},
                {"weights": ((0.5, 0.5, 0.5), (0.4, 0.5, 0.5))}, {"weights": ((0.5, 0.5, 0.5),)}):
        with pytest.raises(ValueError):
            ScreenSpaceKind(**{**good, **bad}).check()


# -- marble's profile: Jensen et al. 2001's dipole, no GL ---------------------------------------
def dipole(r, channel):
    """Jensen, Marschner, Levoy, Hanrahan 2001, the dipole's diffuse reflectance Rd(r) (mm^-2)
    of marble (Fig. 5), written out here from the paper."""
    ss, sa, eta = MARBLE_SIGMA_S[channel], MARBLE_SIGMA_A[channel], MARBLE_ETA
    fdr = -1.440 / eta ** 2 + 0.710 / eta + 0.668 + 0.0636 * eta
    a = (1 + fdr) / (1 - fdr)
    st = sa + ss
    tr = math.sqrt(3 * sa * st)
    zr = 1 / st
    zv = zr * (1 + 4 * a / 3)
    dr, dv = np.sqrt(r * r + zr * zr), np.sqrt(r * r + zv * zv)
    return ss / st / (4 * math.pi) * (zr * (tr * dr + 1) * np.exp(-tr * dr) / dr ** 3
                                       + zv * (tr * dv + 1) * np.exp(-tr * dv) / dv ** 3)


# The fit's radii (mm): 2000 points to 2 mm, 7800 to 80 mm; dE = 2 pi r dr per point.
RADII = np.concatenate([np.linspace(0, 2, 2001)[:-1], np.linspace(2, 80, 7801)])
RING = 2 * np.pi * RADII * np.gradient(RADII)


def normalised_dipole(channel):
    rd = dipole(RADII, channel)
    return rd / np.sum(rd * RING), float(np.sum(rd * RING))


def gaussians(variances):
    v = np.asarray(variances)
    return np.exp(-RADII[:, None] ** 2 / (2 * v)) / (2 * np.pi * v)


def nnls(a, b):
    """Lawson & Hanson's non-negative least squares (Solving Least Squares Problems, 1974)."""
    x, active = np.zeros(a.shape[1]), np.zeros(a.shape[1], bool)
    for _ in range(3 * a.shape[1]):
        grad = a.T @ (b - a @ x)
        if active.all() or grad[~active].max() <= 1e-12 * np.abs(grad).max():
            break
        active[np.argmax(np.where(active, -np.inf, grad))] = True
        while True:
            z = np.zeros_like(x)
            z[active] = np.linalg.lstsq(a[:, active], b, rcond=None)[0]
            if (z[active] > 0).all():
                x = z
                break
            neg = active & (z <= 0)
            x = x + np.min(x[neg] / (x[neg] - z[neg])) * (z - x)
            active &= x > 1e-15
            x[~active] = 0.0
    return x


def test_stored_marble_gaussians_reproduce_the_normalised_dipole():
    """rawk/model.py's table against the dipole: L1 energy error 1.20 / 1.26 / 1.34 %."""
    assert MARBLE_VARIANCES == tuple(0.0256 * 4.0 ** k for k in range(7))
    weights = np.array(MARBLE_WEIGHTS)
    np.testing.assert_allclose(weights.sum(axis=0), 1.0, atol=1e-12)
    fit = gaussians(MARBLE_VARIANCES) @ weights
    for c, stated in enumerate((0.0120, 0.0126, 0.0134)):
        rd, total = normalised_dipole(c)
        err = float(np.sum(np.abs(fit[:, c] - rd) * RING))
        assert abs(err - stated) < 5e-4, (c, err)
        assert total == pytest.approx((0.830, 0.791, 0.753)[c], abs=1e-3)   # the albedo not kept
        # The Gaussians' energy inside r follows the dipole's within that error everywhere.
        assert np.abs(np.cumsum(fit[:, c] * RING) - np.cumsum(rd * RING)).max() < stated


def test_marble_fit_is_rederived_by_non_negative_least_squares():
    """The fit itself, in numpy: the energy per annulus, weighted by sqrt(2 pi r dr),
    renormalised. It matches the stored (rounded) table to 1e-4, and a Gaussian of variance
    0.0064 below the seven gets no weight."""
    w = np.sqrt(RING)
    for variances in (MARBLE_VARIANCES, (0.0064, *MARBLE_VARIANCES)):
        g = gaussians(variances)
        for c in range(3):
            rd, _ = normalised_dipole(c)
            x = nnls(g * w[:, None], rd * w)
            assert x.sum() == pytest.approx(1.0, abs=1e-3)
            x = x / x.sum()
            np.testing.assert_allclose(x[-7:], np.array(MARBLE_WEIGHTS)[:, c], atol=1e-4)
            if len(variances) == 8:
                assert x[0] == 0.0


def test_marble_scatters_wider_than_skin_closed_form():
    """Energy beyond r of a sum of unit 2-D Gaussians: sum w exp(-r^2 / 2v)."""
    beyond = lambda kind, r: 1.0 - profile_energy(kind.variances, kind.weights, r)
    # Outside skin's radius (8.17 mm) lies 0.09 % of skin's red and 8.5 % of marble's.
    assert beyond(SKIN, SKIN.radius_mm)[0] < 0.001
    assert beyond(MARBLE, SKIN.radius_mm)[0] > 0.08
    for r in (0.5, 1.0, 2.0, 4.0, 8.0, 16.0):
        assert (beyond(MARBLE, r) > beyond(SKIN, r)).all()
    # Marble's own radius holds all but 0.06 % of its red: its widest Gaussian (weight
    # 0.056) keeps 1 - e^-4.5 of itself inside 3 sigma, the next ones all but e^-18.
    assert beyond(MARBLE, MARBLE.radius_mm)[0] == pytest.approx(0.056 * math.exp(-4.5), rel=1e-3)
    assert MARBLE.radius_mm / SKIN.radius_mm == pytest.approx(3.76, abs=0.01)


# -- marble's jittered kernel, no GL -------------------------------------------------------------
RINGS = {7: (2, 3), 13: (2, 6), 25: (4, 6)}   # samples: rings, taps per ring


def edge_error(offsets, weights, kind, mm=1.0):
    """Mean over 72 edge orientations of the L1 difference (mm) between a tap kernel's and
    the profile's response to a straight edge, per channel."""
    x = np.linspace(-4 * kind.radius_mm / 3, 4 * kind.radius_mm / 3, 2001)
    sigma = np.sqrt(kind.variances)
    profile = np.array(kind.weights).T @ (0.5 * (1 + erf(x[None] / (sigma[:, None] * math.sqrt(2)))))
    angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    proj = np.stack([np.cos(angles), np.sin(angles)], axis=1) @ (offsets * mm).T
    step = (x[None, None, :] + proj[:, :, None] >= 0).astype(float)
    response = np.einsum("atx,tc->acx", step, weights / weights.sum(axis=0))
    return np.mean(np.abs(response - profile[None]).sum(axis=2) * (x[1] - x[0]), axis=0)


@pytest.mark.parametrize("samples", [7, 13, 25])
def test_marble_ring_kernel_keeps_each_bands_energy(samples):
    offsets, weights = MARBLE.jittered(samples)
    rings, per_ring = RINGS[samples]
    assert offsets.shape == (samples, 2) and weights.shape == (samples, 3)
    np.testing.assert_allclose(weights.sum(axis=0), 1.0, atol=1e-12)
    np.testing.assert_allclose(offsets.T @ weights, 0.0, atol=1e-12)   # centroid 0: no image shift
    radii = np.hypot(offsets[:, 0], offsets[:, 1])
    assert radii[0] == 0 and (np.diff(radii[1::per_ring]) > 0).all()
    # Band edges at 1/(k+1), 2/(k+1), ... of the luminance energy; each ring holds its band's.
    cum = np.cumsum([weights[0] @ LUM] + [weights[1 + j * per_ring:1 + (j + 1) * per_ring].sum(axis=0) @ LUM
                                          for j in range(rings)])
    np.testing.assert_allclose(cum, np.arange(1, rings + 2) / (rings + 1), atol=1e-9)
    with pytest.raises(ValueError):
        ring_kernel(MARBLE.variances, MARBLE.weights, 9)


def test_marble_ring_kernel_is_as_close_to_its_profile_as_hables_to_deons():
    """Why marble's jittered path is sound: relative to no scattering at all (a single tap),
    the ring kernels' edge responses are as close to marble's profile as skin's kernels
    (Hable's 13 taps and their 7- and 25-tap variants) are to d'Eon's. Luminance-weighted
    L1 ratios: marble 0.56, 0.44, 0.29 for 7, 13, 25 taps; skin 0.52, 0.51, 0.41."""
    ratio = lambda kind, kernel, mm=1.0: float(
        edge_error(*kernel, kind, mm) @ LUM / (edge_error(np.zeros((1, 2)), np.ones((1, 3)), kind) @ LUM))
    skin = {n: ratio(SKIN, jittered_kernel(n), HABLE_MM) for n in (7, 13, 25)}
    marble = {n: ratio(MARBLE, MARBLE.jittered(n)) for n in (7, 13, 25)}
    assert skin[13] == pytest.approx(0.51, abs=0.01)
    assert marble[13] < skin[13] and marble[25] < skin[25] and marble[7] < skin[7] + 0.05, (skin, marble)
    assert marble[25] < marble[13] < marble[7]


# -- scenes -------------------------------------------------------------------------------------
def two_spheres(width=0.1, skin="skin", marble="marble"):
    """A skin sphere (left) and a marble sphere (right), radius 0.4, on an opaque floor, lit
    from the right front and weakly from the left: each has a lit side and a terminator."""
    camera = rawk.Camera(position=(0.0, 1.2, 3.0), target=(0.0, 0.4, 0.0), fov_y=35.0)
    scene = rawk.Scene(camera=camera, ambient=(0.03, 0.03, 0.03), settings={"sss.width": width})
    scene.add_mesh(primitive("plane", size=[6, 6]), material=rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.2))
    scene.add_mesh(primitive("sphere", radius=0.4, segments=64),
                   material=rawk.Material(albedo=(0.8, 0.6, 0.5), specular=0.3, specular_power=40, kind=skin),
                   transform=transform_matrix((-0.5, 0.4, 0)))
    scene.add_mesh(primitive("sphere", radius=0.4, segments=64),
                   material=rawk.Material(albedo=(0.85, 0.85, 0.8), specular=0.3, specular_power=60, kind=marble),
                   transform=transform_matrix((0.5, 0.4, 0)))
    scene.add_light(rawk.PointLight(position=(1.5, 1.5, 1.0), radius=5, intensity=2))
    scene.add_light(rawk.PointLight(position=(-2.0, 1.0, 0.5), radius=5, intensity=0.7))
    return scene


def albedo_step(kind, width):
    """Two coplanar planes of one kind seen from 1 m above, albedo 0.8 left of x = 0 and 0
    right of it, under a uniform light: the diffuse irradiance steps from 0.8 to 0."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP), settings={"sss.width": width})
    for x, albedo in ((-1.0, (0.8, 0.8, 0.8)), (1.0, (0.0, 0.0, 0.0))):
        scene.add_mesh(primitive("plane", size=[2, 2]), material=rawk.Material(albedo=albedo, kind=kind),
                       transform=transform_matrix((x, 0, 0)))
    scene.add_light(rawk.PointLight(position=(0, 50, 0), radius=500, intensity=1.0))
    return scene


def render_outputs(gl_ctx, scene, w, h, outputs, **settings):
    """A frame with the ``outputs`` named (the render fixture reads colour, hdr, depth)."""
    with rawk.Renderer(w, h, settings=rawk.Settings.from_dict(settings), ctx=gl_ctx, strict_gl=True) as r:
        frame = r.render(scene, outputs=outputs)
    assert gl_ctx.error == "GL_NO_ERROR"
    return frame


def sss(mode, samples=25, **more):
    return {**PLAIN, "light_buffer": "rgba32f", "sss.mode": mode, "sss.samples": samples, **more}


def parts(frame, scene):
    """Boolean masks of the floor, skin-sphere and marble-sphere pixels (by instance id)."""
    return [frame.instance == inst.id for inst in scene.meshes]


# -- what each kind's pass touches -------------------------------------------------------------
@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_each_kinds_pass_changes_only_its_own_pixels(gl_ctx, mode):
    """Against sss.mode=off: the floor and the background are bit-identical; each sphere
    changes; and with either sphere made opaque, that sphere is bit-identical to off while
    the other kind's sphere is bit-identical to the frame with both kinds (no pass writes,
    or reads, another kind's pixels)."""
    w, h = 96, 64
    render = lambda scene, **settings: render_outputs(gl_ctx, scene, w, h, ("hdr", "instance"), **settings)
    both = two_spheres()
    off = render(both, **sss("off"))
    floor, skin, marble = parts(off, both)
    assert skin.sum() > 400 and marble.sum() > 400 and floor.sum() > 2000
    on = render(both, **sss(mode))
    assert {"skin", "marble"} <= set(on.stats["stages"])
    assert np.array_equal(on.instance, off.instance)
    rest = ~(skin | marble)
    assert np.array_equal(on.hdr[rest], off.hdr[rest])
    for mask in (skin, marble):
        assert np.abs(on.hdr[mask] - off.hdr[mask]).max() > 2e-3
    only_skin = render(two_spheres(marble="opaque"), **sss(mode))
    only_marble = render(two_spheres(skin="opaque"), **sss(mode))
    assert "marble" not in only_skin.stats["stages"] and "skin" not in only_marble.stats["stages"]
    assert np.array_equal(only_skin.hdr[skin], on.hdr[skin])
    assert np.array_equal(only_skin.hdr[~skin], off.hdr[~skin])
    assert np.array_equal(only_marble.hdr[marble], on.hdr[marble])
    assert np.array_equal(only_marble.hdr[~marble], off.hdr[~marble])


def test_the_reference_scatters_each_kind_over_its_own_pixels():
    """The CPU reference, likewise: a kind's pixels do not depend on another kind's."""
    w, h = 48, 32
    frames = {name: render_reference(two_spheres(**kinds), w, h)
              for name, kinds in (("both", {}), ("off", {"skin": "opaque", "marble": "opaque"}),
                                  ("skin", {"marble": "opaque"}), ("marble", {"skin": "opaque"}))}
    floor, skin, marble = (frames["off"].instance == inst.id for inst in two_spheres().meshes)
    assert skin.sum() > 100 and marble.sum() > 100
    np.testing.assert_array_equal(frames["both"].hdr[floor], frames["off"].hdr[floor])
    np.testing.assert_array_equal(frames["skin"].hdr[skin], frames["both"].hdr[skin])
    np.testing.assert_array_equal(frames["marble"].hdr[marble], frames["both"].hdr[marble])
    np.testing.assert_array_equal(frames["skin"].hdr[marble], frames["off"].hdr[marble])
    for mask in (skin, marble):
        assert np.abs(frames["both"].hdr[mask] - frames["off"].hdr[mask]).max() > 2e-3


def kind_masks(gl_ctx, mask, mode):
    """Each kind's irradiance mask (its ``<kind>.diffuse`` alpha), the material ids of
    gbuffer.albedo.a and the frame, with both kinds' passes selecting by ``mask``."""
    scene = two_spheres()
    settings = rawk.Settings.from_dict(sss(mode, samples=13))
    with rawk.Renderer(48, 32, settings=settings, ctx=gl_ctx, strict_gl=True) as r:
        for st in r.pipeline.stages:
            if isinstance(st, ScatterStage):
                st.mask = mask
        frame = r.render(scene, outputs=("hdr", "instance"))
        own = {}
        for kind in SCREEN_SPACE_KINDS:
            tex = r.pipeline.textures[f"{kind}.diffuse"]
            dtype = {"f2": np.float16, "f4": np.float32}[tex.dtype]
            own[kind] = np.frombuffer(tex.read(), dtype).reshape(tex.height, tex.width, 4)[..., 3] > 0
        albedo = r.pipeline.textures["gbuffer.albedo"]
        ids = np.frombuffer(albedo.read(), np.float16).reshape(albedo.height, albedo.width, 4)[..., 3]
    assert gl_ctx.error == "GL_NO_ERROR"
    return own, ids.astype(np.float64), frame, scene


@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_stencil_and_discard_select_each_kinds_pixels_by_its_registered_id(gl_ctx, mode):
    """The geometry pass writes each kind's registered id (gbuffer.albedo.a; the stencil
    the same); each pass's own target covers exactly its sphere whether it selects by the
    stencil test (ref = the id) or in the shader (gbuffer_material == KIND_ID, the define
    built from the registry), and the two frames are identical."""
    out = {mask: kind_masks(gl_ctx, mask, mode) for mask in ("stencil", "discard")}
    own, ids, frame, scene = out["stencil"]
    _, skin, marble = parts(frame, scene)
    assert set(np.unique(ids)) == set(MATERIAL_ID.values())
    for kind, sphere in (("skin", skin), ("marble", marble)):
        np.testing.assert_array_equal(ids == SCREEN_SPACE_KINDS[kind].id, sphere)
        np.testing.assert_array_equal(own[kind], sphere)
        np.testing.assert_array_equal(out["discard"][0][kind], sphere)
    np.testing.assert_array_equal(out["discard"][2].hdr, frame.hdr)


# -- what marble's pass computes ----------------------------------------------------------------
def edge_response(kind, width, w, h, px_per_m):
    """The closed-form response across the step of :func:`albedo_step`, per column (rows,
    channels): sum_i w_i Phi(-d / sigma_i), d the column centre's signed distance (pixels)
    into the dark half, sigma_i the Gaussian's in pixels."""
    d = np.arange(w) + 0.5 - w / 2
    sigma = np.sqrt(kind.variances) * width / PROFILE_RADIUS_MM * px_per_m
    return (np.array(kind.weights).T @ (0.5 * (1 - erf(d[None] / (sigma[:, None] * math.sqrt(2)))))).T


def test_marble_edge_response_is_its_profile_and_reaches_farther_than_skins(render):
    """Separable, both kinds on the same step at the same sss.width (marble's widest sigma
    5.2 px, skin's 1.4 px): each column's share of the lit level is the closed-form edge
    response of the kind's Gaussians within 0.025 (measured on llvmpipe: 0.011 skin, 0.021
    marble, both beside the step, where the profile sampled per pixel and the continuous one
    differ most), and marble carries 3.2 times skin's red into the dark (0.43 against 0.13
    of a column's lit level), five more columns out."""
    w, h, width = 96, 32, 0.15
    px_per_m = h / (2 * math.tan(math.radians(TOP["fov_y"] / 2)))
    dark = {}
    for kind in (SKIN, MARBLE):
        frame = render(albedo_step(kind.name, width), w, h, **sss("separable"))
        profile = frame.hdr[4:-4].mean(axis=0)
        share = profile / profile[:8].mean(axis=0)          # 40+ px from the step: fully lit
        closed = edge_response(kind, width, w, h, px_per_m)
        assert np.abs(share - closed).max() < 0.025, (kind.name, np.abs(share - closed).max())
        dark[kind.name] = share[w // 2:]
    red = {name: d[:, 0] for name, d in dark.items()}
    assert red["marble"].sum() > 2.5 * red["skin"].sum()
    reach = lambda c: int(np.nonzero(c > 0.005)[0].max(initial=-1))
    assert reach(red["marble"]) >= reach(red["skin"]) + 5


def reference_step(kind, width=0.3):
    """tests/test_reference.py's skin step with another kind: two planes, white and dark,
    under one broad light, seen from 4 m."""
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 4.0, 0.0), target=(0.0, 0.0, 0.0),
                                          up=(0.0, 0.0, -1.0), fov_y=60.0), settings={"sss.width": width})
    for x, albedo in ((-1.5, (0.9, 0.9, 0.9)), (1.5, (0.05, 0.05, 0.05))):
        scene.add_mesh(primitive("plane", size=[3.0, 6.0]), transform=transform_matrix((x, 0.0, 0.0)),
                       material=rawk.Material(albedo=albedo, kind=kind))
    scene.add_light(rawk.PointLight(position=(0.0, 3.0, 0.0), radius=20.0, intensity=1.0))
    return scene


def test_marble_separable_matches_the_reference_on_a_step(render):
    """On a flat step the separable passes are the reference's convolution but for sampling
    (taps on the pixel grid, fp32 light buffer): over the columns scattering changes, the
    RMSE against the reference is under 15 % of that of no scattering (measured on
    llvmpipe: 8.6 % for marble, 10 % for skin, whose test_reference.py bound is 50 %), and
    the jittered path's is under that of no scattering (0.38 marble, 0.54 skin). The
    kernel reaches 12 pixels (skin's 3)."""
    band = (slice(None), slice(8, 40))
    for kind in ("skin", "marble"):
        scene = reference_step(kind)
        ref = render_reference(scene, 48, 48).hdr
        err = {m: np.sqrt(np.mean((render(scene, 48, 48, **sss(m)).hdr - ref)[band] ** 2))
               for m in ("off", "separable", "jittered")}
        assert err["separable"] < 0.15 * err["off"], (kind, err)
        assert err["jittered"] < err["off"], (kind, err)


def test_marble_separable_approaches_the_reference_on_a_sphere(gl_ctx):
    """On the spheres the GPU's screen-space passes and tangent-plane guard differ from the
    reference's world-distance kernel where the surface curves away; per sphere, over the
    pixels whose depth agrees, the RMSE against the reference is under half that of no
    scattering (the bound test_reference.py holds skin to; measured on llvmpipe: 0.43
    marble, 0.44 skin)."""
    w, h = 96, 64
    scene = two_spheres()
    ref = render_reference(scene, w, h)
    off = render_outputs(gl_ctx, scene, w, h, ("hdr", "depth", "instance"), **sss("off"))
    on = render_outputs(gl_ctx, scene, w, h, ("hdr",), **sss("separable"))
    same = np.isclose(off.depth, ref.depth, rtol=1e-4)
    for mask in parts(off, scene)[1:]:
        sel = mask & same
        rmse = lambda a: float(np.sqrt(np.mean((a - ref.hdr)[sel] ** 2)))
        assert rmse(on.hdr) < 0.5 * rmse(off.hdr), (rmse(on.hdr), rmse(off.hdr))


def test_marble_jittered_is_close_to_separable(render):
    """As tests/test_skin.py measures Hable's taps: marble's ring kernels against its
    separable passes on a step, as a fraction of what scattering changes, at 2.2 pixels a
    millimetre of profile. Measured on llvmpipe: 0.57 with 7 taps, 0.38 with 13, 0.24 with
    25 (skin's Hable taps at 2.0 pixels a mm, test_jittered_is_close_to_separable: 0.62,
    0.43, 0.37). At a quarter of the scale marble's inner bands (the first holds a third of
    the energy within 0.67 mm) fall under a pixel and bilinear taps blur them: 0.94, 0.51,
    0.50."""
    w, h, width = 128, 32, 0.16
    scene = albedo_step("marble", width)
    ref = render(scene, w, h, **sss("separable")).hdr
    off = render(scene, w, h, **sss("off")).hdr
    band = np.abs(ref - off).max(axis=-1) > 1e-3
    assert band.sum() > 600
    for n, bound in ((7, 0.62), (13, 0.42), (25, 0.28)):
        jit = render(scene, w, h, **sss("jittered", samples=n)).hdr
        err = np.linalg.norm((jit - ref)[band]) / np.linalg.norm((off - ref)[band])
        assert err < bound, (n, err)


@pytest.mark.parametrize("mode", ["jittered", "separable"])
def test_uniformly_lit_marble_is_unchanged(render, mode):
    """A uniformly lit marble plane comes out as it went in, up to the viewport's borders,
    with a kernel reaching 23 px, half the view: within 1e-3 (measured on llvmpipe:
    1.1e-5; the renormalisation over the taps that count keeps a constant constant)."""
    scene = rawk.Scene(camera=rawk.Camera(**TOP), ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[4.0, 4.0]),
                   material=rawk.Material(albedo=(0.85, 0.85, 0.8), specular=0.3, specular_power=40,
                                          kind="marble"))
    scene.add_light(rawk.PointLight(position=(0, 50, 0), radius=500, intensity=1.0))
    off = render(scene, 48, 48, **sss("off", **{"sss.width": 0.15})).hdr
    on = render(scene, 48, 48, **sss(mode, **{"sss.width": 0.15}))
    assert "marble" in on.stats["stages"]
    rel = np.abs(on.hdr - off) / off
    assert rel.max() < 1e-3
