"""screen_path=compute: the full-screen passes after lighting (resolve, display, the
screen-space materials, bloom, AA) run as compute shaders built from their fragment files,
and write what the fragment passes write; without GL 4.3 the fragment passes run."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import run_under_gl33

import rawk
from rawk.errors import ContextError
from rawk.meshes import primitive
from rawk.scene import transform_matrix
from rawk.shaders import assemble_screen

HEMISPHERE = {"sky": [0.3, 0.35, 0.5], "ground": [0.08, 0.06, 0.04], "up": [0.2, 1.0, -0.1]}


def skin_scene(kind="skin", ambient=(0.03, 0.03, 0.03)):
    """A scattering sphere on an opaque, partly emissive floor, lit from the side and the back."""
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 1.0, 3.0), target=(0.0, 0.5, 0.0), fov_y=40.0),
                       ambient=ambient)
    scene.add_mesh(primitive("plane", size=[6, 6]), material=rawk.Material(albedo=(0.5, 0.5, 0.5), specular=0.2))
    scene.add_mesh(primitive("box", extents=[0.4, 0.4, 0.4]),
                   material=rawk.Material(albedo=(0.2, 0.3, 0.4), emissive=(0.5, 0.2, 0.1)),
                   transform=transform_matrix((-0.9, 0.2, 0.3)))
    scene.add_mesh(primitive("sphere", radius=0.5, segments=48),
                   material=rawk.Material(albedo=(0.8, 0.6, 0.5), specular=0.3, specular_power=40, kind=kind),
                   transform=transform_matrix((0, 0.5, 0)))
    scene.add_light(rawk.PointLight(position=(1.5, 1.5, 1.0), radius=5, intensity=2))
    scene.add_light(rawk.PointLight(position=(-0.6, 0.3, -0.9), radius=1.5, color=(1.0, 0.4, 0.2), intensity=4))
    return scene


def hot_scene():
    """A floor and a white box under a strong small light (radiance up to ~20: bloom)."""
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 4.0, 0.0), target=(0, 0, 0), up=(0, 0, -1), fov_y=60.0),
                       ambient=(0.05, 0.05, 0.05))
    scene.add_mesh(primitive("plane", size=[8, 8]), material=rawk.Material(albedo=(0.5, 0.5, 0.5)))
    scene.add_mesh(primitive("box", extents=[0.3, 0.3, 0.3]), material=rawk.Material(albedo=(1, 1, 1)),
                   transform=transform_matrix((0.4, 0.15, -0.3), (0, 0.5, 0)))
    scene.add_light(rawk.PointLight(position=(0.4, 0.6, -0.3), radius=0.6, intensity=40))
    return scene


# (scene, settings): every full-screen pass and each of its variants.
CASES = {
    "skin jittered, bloom, fxaa": (skin_scene, {"sss.mode": "jittered", "aa": "fxaa"}),
    "skin separable, mlaa": (skin_scene, {"sss.mode": "separable", "aa": "mlaa"}),
    "marble, hemisphere ambient": (lambda: skin_scene("marble", HEMISPHERE), {"sss.mode": "jittered"}),
    "rgb specular, no post": (skin_scene, {"specular": "rgb", "bloom.strength": 0.0, "aa": "none"}),
    "bloom, mlaa": (hot_scene, {"bloom.strength": 0.3, "aa": "mlaa"}),
    "display in resolve": (hot_scene, {"bloom.strength": 0.0, "aa": "fxaa"}),
}


def render_both(ctx, scene, width, height, settings, outputs):
    frames = {}
    for path in ("fragment", "compute"):
        s = rawk.Settings.from_dict({**settings, "screen_path": path})
        with rawk.Renderer(width, height, settings=s, ctx=ctx, strict_gl=True) as r:
            frames[path] = r.render(scene, outputs=outputs)
    return frames


# The same code on the same inputs: llvmpipe writes identical bits. A driver may compile the
# two shader kinds differently (contracting a multiply-add): within an fp16 target's rounding
# (2^-10 relative) and one 8-bit step of the display colour.
HDR_RTOL, HDR_ATOL = 2e-3, 1e-5


@pytest.mark.parametrize("size", [(1, 1), (17, 13), (48, 40)])
@pytest.mark.parametrize("case", list(CASES))
def test_compute_passes_write_what_the_fragment_passes_write(cctx, case, size):
    build, settings = CASES[case]
    scene = build()
    frames = render_both(cctx, scene, *size, settings, ("color", "hdr"))
    a, b = frames["fragment"], frames["compute"]
    assert a.stats["screen_path"] == "fragment" and b.stats["screen_path"] == "compute"
    assert a.stats["stages"] == b.stats["stages"]
    assert np.isfinite(b.hdr).all()
    np.testing.assert_allclose(b.hdr, a.hdr, rtol=HDR_RTOL, atol=HDR_ATOL)
    assert np.abs(b.color.astype(int) - a.color.astype(int)).max() <= 1
    if size == (48, 40):   # the scene is on screen: the comparison compares something
        assert a.hdr.max() > 0.2 and np.ptp(a.color) > 50


def test_display_inside_resolve_writes_only_the_colour(cctx):
    """With no hdr asked for, resolve runs display in its pass and writes only the colour."""
    frames = render_both(cctx, hot_scene(), 40, 32, {"bloom.strength": 0.0, "aa": "none"}, ("color",))
    a, b = frames["fragment"], frames["compute"]
    assert "resolve+display" in b.stats["gpu_ms"]
    assert np.array_equal(a.color, b.color) or np.abs(a.color.astype(int) - b.color.astype(int)).max() <= 1


def test_a_compute_pass_leaves_other_kinds_pixels_as_they_were(cctx):
    """The skin pass runs on skin pixels only: every other pixel is resolve's, bit for bit."""
    scene = skin_scene()
    s = {"bloom.strength": 0.0, "aa": "none", "screen_path": "compute"}
    with rawk.Renderer(48, 40, settings=rawk.Settings.from_dict({**s, "sss.mode": "jittered"}), ctx=cctx) as r:
        on = r.render(scene, outputs=("hdr", "instance"))
    with rawk.Renderer(48, 40, settings=rawk.Settings.from_dict({**s, "sss.mode": "off"}), ctx=cctx) as r:
        off = r.render(scene, outputs=("hdr",))
    skin = on.instance == 2
    assert skin.sum() > 100 and (~skin).sum() > 100
    assert np.array_equal(on.hdr[~skin], off.hdr[~skin])
    assert np.abs(on.hdr[skin] - off.hdr[skin]).max() > 1e-3   # and scattered its own


def test_a_fragment_file_without_the_named_output_is_a_clear_error(tmp_path):
    frag = tmp_path / "grade.frag"
    frag.write_text("out vec4 o_color;\nvoid main() { o_color = vec4(1.0); }\n")
    source, _ = assemble_screen(frag, {}, (("o_color", "rgba16f", False),))
    assert "imageStore(c_out0, texel, o_color);" in source
    with pytest.raises(ContextError, match=r"grade.frag declares no fragment output o_graded \(it declares o_color\)"):
        assemble_screen(frag, {}, (("o_graded", "rgba16f", False),))


def test_without_gl43_screen_compute_runs_the_fragment_passes():
    """A 3.3 context (Mesa's version override, in a fresh process): no error, the fragment
    passes run and `rawk info` says so."""
    out, info = run_under_gl33("""
        from test_screen_compute import skin_scene
        hdr = {}
        for path in ("fragment", "compute", "auto"):
            s = rawk.Settings(screen_path=path)
            with rawk.Renderer(256, 256, settings=s, ctx=ctx, strict_gl=True) as r:
                frame = r.render(skin_scene(), outputs=("hdr",))
                print("PATH", path, frame.stats["screen_path"], "screen_path_ms" in frame.stats)
                hdr[path] = frame.hdr
        print("SAME", bool(np.array_equal(hdr["fragment"], hdr["compute"])
                           and np.array_equal(hdr["fragment"], hdr["auto"])))
    """)
    assert "PATH compute fragment False" in out and "PATH fragment fragment False" in out
    assert "PATH auto fragment False" in out          # nothing to measure: no compute shaders
    assert "SAME True" in out
    assert "screen_path=compute runs fragment" in info


def test_auto_measures_each_stage_once_and_remembers(cctx, tmp_path, monkeypatch):
    """screen_path=auto: on the first frame of 256x256 each stage of full-screen passes runs
    both ways, the faster is kept per stage and remembered; the frame is what the chosen
    ways draw, and what the fragment passes draw."""
    import json
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))
    scene = skin_scene()
    s = rawk.Settings(screen_path="auto", **{"sss.mode": "separable", "aa": "fxaa"})
    with rawk.Renderer(16, 16, settings=s, ctx=cctx, strict_gl=True) as r:
        small = r.render(scene, outputs=("hdr",))
        assert small.stats["screen_path"] == "fragment" and "screen_path_ms" not in small.stats
        assert not (tmp_path / "screen_path.json").exists()         # too small to tell
        r.resize(256, 256)
        first = r.render(scene, outputs=("hdr", "color"))
        measured, chosen = first.stats["screen_path_ms"], first.stats["screen_paths"]
        assert set(measured) == set(chosen) == {"resolve", "skin", "bloom", "display", "aa"}
        for step, times in measured.items():
            assert set(times) == {"fragment", "compute"} and chosen[step] == min(times, key=times.get)
        again = r.render(scene, outputs=("hdr", "color"))
        assert "screen_path_ms" not in again.stats and again.stats["screen_paths"] == chosen
        # Running a stage again draws the same frame: the measured frame is the next one.
        assert np.array_equal(first.hdr, again.hdr) and np.array_equal(first.color, again.color)
    key, = json.loads((tmp_path / "screen_path.json").read_text())
    assert json.loads((tmp_path / "screen_path.json").read_text())[key] == chosen
    with rawk.Renderer(256, 256, settings=s, ctx=cctx) as r:
        later = r.render(scene, outputs=("hdr",))              # a new renderer reads the cache
        assert "screen_path_ms" not in later.stats and later.stats["screen_paths"] == chosen
    with rawk.Renderer(256, 256, settings=s.replace({"screen_path": "fragment"}), ctx=cctx) as r:
        np.testing.assert_allclose(first.hdr, r.render(scene, outputs=("hdr",)).hdr,
                                   rtol=HDR_RTOL, atol=HDR_ATOL)


def test_auto_measures_again_what_the_cache_does_not_hold(cctx, tmp_path, monkeypatch):
    """A stage whose remembered way is not one (a hand-edited file) is measured again; the
    other GPUs' entries and the other stages' choices stay."""
    import json
    from rawk.cache import gpu_key
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))
    path = tmp_path / "screen_path.json"
    path.write_text(json.dumps({gpu_key(cctx): {"resolve": "bogus", "aa": "compute", "bloom": "fragment"},
                                "another GPU | 4.6": {"resolve": "compute"}}))
    s = rawk.Settings(screen_path="auto", aa="fxaa")
    with rawk.Renderer(256, 256, settings=s, ctx=cctx, strict_gl=True) as r:
        frame = r.render(hot_scene(), outputs=("hdr", "color"))
    assert set(frame.stats["screen_path_ms"]) == {"resolve", "display"}
    assert frame.stats["screen_paths"]["aa"] == "compute" and frame.stats["screen_paths"]["bloom"] == "fragment"
    stored = json.loads(path.read_text())
    assert stored["another GPU | 4.6"] == {"resolve": "compute"}
    assert stored[gpu_key(cctx)] == {**frame.stats["screen_paths"]}


def test_auto_keeps_the_fragment_passes_where_compute_ones_fail_to_build(cctx, tmp_path, monkeypatch):
    """A driver that cannot build a stage's compute shader: auto measures the fragment way
    only, with no error, and the frame is the fragment passes'."""
    from rawk.shaders import ProgramCache
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))

    def refuse(*args, **kwargs):
        raise ContextError("compute shader: refused by this driver")
    monkeypatch.setattr(ProgramCache, "screen", refuse)
    s = rawk.Settings(screen_path="auto", aa="fxaa")
    with rawk.Renderer(256, 256, settings=s, ctx=cctx, strict_gl=True) as r:
        frame = r.render(hot_scene(), outputs=("hdr",))
    assert set(frame.stats["screen_path_ms"]) == {"resolve", "bloom", "display", "aa"}
    assert all(set(t) == {"fragment"} for t in frame.stats["screen_path_ms"].values())
    assert frame.stats["screen_path"] == "fragment"
    assert not (tmp_path / "screen_path.json").exists()     # measured again once it may build
    with rawk.Renderer(256, 256, settings=s.replace({"screen_path": "fragment"}), ctx=cctx) as r:
        assert np.array_equal(frame.hdr, r.render(hot_scene(), outputs=("hdr",)).hdr)


def test_auto_measures_a_stage_that_adds_over_another_stages_slot_without_adding_twice(cctx, tmp_path, monkeypatch):
    """A stage adding onto ``hdr`` (declared OVER: resolve made it) runs several times on the
    measuring frame; each run starts from what resolve left, so the glow is added once."""
    from rawk.stages import OVER, Stage
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))
    frag = tmp_path / "glow.frag"
    frag.write_text("out vec4 o_color;\nvoid main() { o_color = vec4(0.1, 0.2, 0.3, 0.0); }\n")

    class Glow(Stage):
        name = "glow"

        def writes(self, settings):
            return {"hdr": OVER}

        def execute(self, io):
            io.screen_pass(frag, {"o_color": "hdr"}, add=True).draw()

    hdr = {}
    for path in ("fragment", "auto"):
        s = rawk.Settings(screen_path=path, **{"bloom.strength": 0.0, "aa": "none"})
        with rawk.Renderer(256, 256, settings=s, ctx=cctx, strict_gl=True) as r:
            r.add_stage(Glow(), after="resolve")
            frame = r.render(hot_scene(), outputs=("hdr",))
            hdr[path] = frame.hdr
            if path == "auto":
                assert "glow" in frame.stats["screen_path_ms"]
                assert np.array_equal(frame.hdr, r.render(hot_scene(), outputs=("hdr",)).hdr)
        with rawk.Renderer(256, 256, settings=s, ctx=cctx) as r:    # without the glow
            hdr[path + " plain"] = r.render(hot_scene(), outputs=("hdr",)).hdr
    np.testing.assert_allclose(hdr["fragment"] - hdr["fragment plain"], np.broadcast_to((0.1, 0.2, 0.3), (256, 256, 3)),
                               atol=1e-6)
    np.testing.assert_allclose(hdr["auto"], hdr["fragment"], rtol=HDR_RTOL, atol=HDR_ATOL)
