"""GPU failures are ContextErrors with a clear message, and the renderer stays usable."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

import rawk
import rawk.shaders as shaders
from rawk.meshes import primitive
from rawk.stages.resolve import ResolveStage


def small_scene():
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 2, 4), target=(0, 0, 0)))
    scene.add_mesh(primitive("plane", size=[4, 4]), material=rawk.Material())
    scene.add_light(rawk.PointLight(position=(0, 1, 0), radius=3))
    return scene


def test_strict_gl_names_the_stage_and_the_next_frame_works(gl_ctx, monkeypatch):
    scene = small_scene()
    with rawk.Renderer(16, 16, ctx=gl_ctx, strict_gl=True) as r:
        good = r.render(scene).hdr
        real = ResolveStage.execute

        def broken(self, io):
            real(self, io)
            io.gl._fn("glBindFramebuffer", ctypes.c_uint, ctypes.c_uint)(0x8D40, 987654)  # no such name
        monkeypatch.setattr(ResolveStage, "execute", broken)
        with pytest.raises(rawk.ContextError, match="GL_INVALID_OPERATION raised by the resolve stage"):
            r.render(scene)
        monkeypatch.setattr(ResolveStage, "execute", real)
        np.testing.assert_array_equal(r.render(scene).hdr, good)


def test_a_shader_that_fails_to_build_names_file_and_line_and_leaves_the_renderer_usable(gl_ctx, monkeypatch):
    scene = small_scene()
    real = shaders.read
    with rawk.Renderer(16, 16, ctx=gl_ctx, settings=rawk.Settings(tonemap="reinhard")) as r:
        good = r.render(scene).color
        broken = real("display/tonemap.frag").replace("o_color = vec4(", "o_color = vec5(")
        monkeypatch.setattr(shaders, "read", lambda n: broken if n == "display/tonemap.frag" else real(n))
        r.settings = rawk.Settings(tonemap="linear")          # a define set not compiled yet
        with pytest.raises(rawk.ContextError, match=r"glsl/display/tonemap.frag:\d+"):
            r.render(scene)
        monkeypatch.setattr(shaders, "read", real)
        r.settings = rawk.Settings(tonemap="reinhard")
        np.testing.assert_array_equal(r.render(scene).color, good)
    assert gl_ctx.error in ("GL_NO_ERROR", "GL_INVALID_OPERATION")   # the failed link's error


def test_missing_egl_device_is_a_context_error():
    with pytest.raises(rawk.ContextError, match="EGL"):
        rawk.Renderer(8, 8, gpu=64)


def test_renderer_close_frees_everything(gl_ctx):
    scene = small_scene()
    scene.lights[0].shadows = True
    r = rawk.Renderer(32, 32, ctx=gl_ctx)
    assert r.render(scene).stats["gpu_bytes"] > 0
    r.close()
    r.close()                                              # idempotent
    assert gl_ctx.error == "GL_NO_ERROR"
