"""The GLSL loader: includes once, defines first, errors mapped back to file and line."""
import pytest

from rawk import model
from rawk.errors import ContextError
from rawk.shaders import ProgramCache, assemble


def test_includes_are_inlined_once_after_version_and_defines():
    src, files = assemble("lighting/light.frag", {"SPECULAR_RGB": True, "B": 2})
    lines = src.splitlines()
    assert lines[0] == "#version 330 core"
    # The shading model's shared constants come with every program's own defines, sorted.
    defines = sorted([("B", "2"), ("SPECULAR_RGB", "1"), *model.GLSL.items()])
    assert lines[1:1 + len(defines)] == [f"#define {k} {v}" for k, v in defines]
    assert "#define HEAD_ON 1.000000000e-05" in lines
    # Includes inside #if blocks are inlined too; the compiler drops the disabled text.
    assert files == ["lighting/light.frag", "include/lighting.glsl", "include/common.glsl",
                     "include/view.glsl", "include/gbuffer.glsl", "include/shadow.glsl",
                     "include/cube_faces.glsl"]
    assert src.count("float lum(vec3 c)") == 1
    assert "#include" not in src


def test_compile_errors_name_the_file_and_line(gl_ctx, tmp_path, monkeypatch):
    import rawk.shaders as shaders
    real = shaders.read
    broken = '#include "common.glsl"\nout vec4 o;\nvoid main() {\n  o = vec4(undefined_thing);\n}\n'
    monkeypatch.setattr(shaders, "read", lambda name: broken if name == "broken.frag" else real(name))
    cache = ProgramCache(gl_ctx)
    with pytest.raises(ContextError) as e:
        cache.get("fullscreen.vert", "broken.frag")
    assert "glsl/broken.frag:4" in str(e.value)
    assert "undefined_thing" in str(e.value)
    assert gl_ctx.error in ("GL_NO_ERROR", "GL_INVALID_OPERATION")
