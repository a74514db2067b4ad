"""One home for each fact: rawk/model.py's constants reach the GLSL as the literals the shaders
had, the settings, stages and reference take theirs from it, and the CPU reference (with
rawk.frame) needs no OpenGL."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

import rawk
from rawk import model
from rawk.shaders import assemble

ROOT = Path(__file__).resolve().parent.parent

_NO_GL = """
import sys
import numpy as np
import rawk.reference
from rawk.meshes import primitive
assert "moderngl" not in sys.modules, "import rawk.reference loaded moderngl"
import rawk
scene = rawk.Scene(ambient=(0.1, 0.1, 0.1))
scene.add_mesh(primitive("plane", size=(20.0, 20.0)), material=rawk.Material(albedo=(0.8, 0.6, 0.4)))
scene.add_light(rawk.PointLight(position=(0.0, 1.0, 0.0), radius=3.0, shadows=True))
scene.camera = rawk.Camera(position=(0.0, 2.0, 2.0), target=(0.0, 0.0, 0.0))
frame = rawk.reference.render_reference(scene, 8, 6)
assert isinstance(frame, rawk.Frame)
assert frame.color.shape == (6, 8, 3) and frame.color.dtype == np.uint8
assert np.isfinite(frame.depth).all() and frame.hdr.max() > 0.1
assert (frame.instance >= 0).all() and (frame.semantic >= 0).all()
assert "moderngl" not in sys.modules, "rendering with rawk.reference loaded moderngl"
print("ok")
"""


def test_the_reference_imports_and_renders_without_opengl():
    run = subprocess.run([sys.executable, "-c", _NO_GL], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok"


def test_the_gl_names_load_on_first_use():
    code = ("import sys, rawk\nassert 'moderngl' not in sys.modules\n"
            "from rawk import Renderer\nassert 'moderngl' in sys.modules\n"
            "import rawk.renderer\nassert rawk.Renderer is Renderer is rawk.renderer.Renderer\n"
            "assert rawk.renderer.Frame is rawk.Frame\nprint('ok')")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr


def test_the_package_names_resolve():
    import rawk.frame
    import rawk.renderer
    for name in rawk.__all__:
        assert getattr(rawk, name) is not None
    assert set(rawk.__all__) <= set(dir(rawk))
    assert rawk.renderer.Frame is rawk.frame.Frame is rawk.Frame
    assert rawk.renderer.ALL_OUTPUTS == rawk.frame.ALL_OUTPUTS
    assert rawk.renderer.OUTPUTS == rawk.frame.OUTPUTS == ("color", "hdr", "depth")
    assert rawk.renderer.frame_meta is rawk.frame.frame_meta
    assert rawk.renderer.semantic_from_instance is rawk.frame.semantic_from_instance
    fields = [f for f in rawk.Frame.__dataclass_fields__ if f not in ("stats", "meta", "slots")]
    assert tuple(fields) == rawk.frame.ALL_OUTPUTS
    try:
        rawk.no_such_name
    except AttributeError:
        pass
    else:
        raise AssertionError("rawk.no_such_name resolved")


def test_glsl_gets_the_literals_the_shaders_were_written_with():
    """Each float goes to GLSL as the text it was written as, so float32 sees the same value."""
    assert model.GLSL["LUM_WEIGHTS"] == "vec3(0.2126, 0.7152, 0.0722)"
    assert [model.GLSL[f"ACES_{k}"] for k in "ABCDE"] == ["2.51", "0.03", "2.43", "0.59", "0.14"]
    assert {k: v for k, v in model.GLSL.items() if k.startswith("SRGB_")} == {
        "SRGB_SLOPE": "12.92", "SRGB_SCALE": "1.055", "SRGB_OFFSET": "0.055", "SRGB_GAMMA": "2.4",
        "SRGB_ENCODE_KNEE": "0.0031308", "SRGB_DECODE_KNEE": "0.04045"}
    assert (model.GLSL["TONEMAP_LINEAR"], model.GLSL["TONEMAP_REINHARD"],
            model.GLSL["TONEMAP_ACES"]) == ("0", "1", "2")
    assert model.GLSL["HEAD_ON"] == "1.000000000e-05"
    for text in re.findall(r"[0-9][0-9.e+-]*", " ".join(model.GLSL.values())):
        assert float(text) == float(np.float64(text))
    assert model.glsl_float(1.0) == "1.0" and model.glsl_float(1e-30) == "1e-30"


def test_model_names_collide_with_nothing_the_shaders_define():
    names = set(model.GLSL)
    for path in (ROOT / "glsl").rglob("*"):
        if path.suffix not in (".glsl", ".vert", ".frag", ".geom", ".comp"):
            continue
        text = path.read_text()
        defined = set(re.findall(r"#define\s+(\w+)", text))
        defined |= set(re.findall(r"\bconst\s+\w+\s+(\w+)", text))
        defined |= set(re.findall(r"\b(?:uniform|in|out)\s+\w+\s+(\w+)", text))
        assert not names & defined, (path, names & defined)


def test_the_shaders_use_the_model_names():
    src, _ = assemble("display/tonemap.frag", {"TONEMAP": model.TONEMAPS["aces"]})
    for name in ("LUM_WEIGHTS", "SRGB_SLOPE", "TONEMAP_ACES", "ACES_A"):
        assert f"#define {name} {model.GLSL[name]}" in src
    body = src.split("#line 1 0", 1)[1]
    assert "TONEMAP == TONEMAP_ACES" in body and "2.51" not in body and "0.2126" not in body


def test_tone_maps_and_skin_profile_have_one_home():
    from rawk.reference_screen import DEON_VARIANCES, DEON_WEIGHTS
    from rawk.settings import options
    from rawk.stages import display, skin
    assert dict(options())["tonemap"]["choices"] == tuple(model.TONEMAPS)
    assert display.TONEMAPS is model.TONEMAPS
    for name, code in model.TONEMAPS.items():
        assert display.DisplayStage.defines(rawk.Settings(tonemap=name)) == {"TONEMAP": code}
    assert skin.DEON_VARIANCES is model.DEON_VARIANCES and skin.DEON_WEIGHTS is model.DEON_WEIGHTS
    assert skin.PROFILE_RADIUS_MM == model.PROFILE_RADIUS_MM == 3.0 * np.sqrt(7.41)
    assert np.array_equal(DEON_VARIANCES, model.DEON_VARIANCES)
    assert np.array_equal(DEON_WEIGHTS, model.DEON_WEIGHTS)
    assert np.allclose(np.sum(model.DEON_WEIGHTS, axis=0), 1.0, atol=2e-3)
    assert np.array_equal(skin.LUM, model.LUMINANCE)
    assert sum(model.LUMINANCE) == 1.0
