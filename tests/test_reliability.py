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
        broken = real("display/tonemap.frag").replace("o_color = display(", "o_color = vec5(")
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


def test_no_egl_and_no_gl33_are_one_line_context_errors(monkeypatch):
    import moderngl

    from rawk import context

    def no_egl(**kw):
        raise Exception("libEGL.so.1 not loaded")
    monkeypatch.setattr(moderngl, "create_standalone_context", no_egl)
    with pytest.raises(rawk.ContextError, match=r"^EGL is missing: .*libegl1 and libgl1-mesa-dri") as e:
        context.create_headless()
    assert "\n" not in str(e.value)

    class OldContext:
        version_code = 310
        info = {"GL_VERSION": "3.1 Mesa"}
        def release(self):
            pass
    monkeypatch.setattr(moderngl, "create_standalone_context", lambda **kw: OldContext())
    with pytest.raises(rawk.ContextError, match=r"OpenGL 3.3 is required but the driver offers 3.1 Mesa"):
        context.create_headless()


@pytest.mark.parametrize("failure", ["texture", "framebuffer"])
def test_out_of_memory_and_incomplete_framebuffers_leave_the_renderer_usable(gl_ctx, monkeypatch, failure):
    """Allocation failures (out of GPU memory on a huge viewport) and incomplete framebuffers
    are ContextErrors; the next render with sane settings works."""
    import moderngl
    scene = small_scene()
    with rawk.Renderer(16, 16, ctx=gl_ctx) as r:
        good = r.render(scene).hdr
        r.resize(24, 16)                                 # new targets must be made
        real = getattr(type(gl_ctx), failure)

        def fail(self, *a, **kw):
            raise moderngl.Error("GL_OUT_OF_MEMORY" if failure == "texture" else "the framebuffer is not complete")
        monkeypatch.setattr(type(gl_ctx), failure, fail)
        with pytest.raises(rawk.ContextError, match="could not allocate|incomplete"):
            r.render(scene)
        monkeypatch.setattr(type(gl_ctx), failure, real)
        r.resize(16, 16)
        np.testing.assert_array_equal(r.render(scene).hdr, good)
    assert gl_ctx.error == "GL_NO_ERROR"


def test_a_shadow_pool_that_cannot_be_allocated_is_a_context_error(gl_ctx, monkeypatch):
    import moderngl
    scene = small_scene()
    scene.lights[0].shadows = True
    with rawk.Renderer(16, 16, ctx=gl_ctx) as r:
        real = type(gl_ctx).texture_array

        def fail(self, *a, **kw):
            raise moderngl.Error("GL_OUT_OF_MEMORY")
        monkeypatch.setattr(type(gl_ctx), "texture_array", fail)
        with pytest.raises(rawk.ContextError, match="could not allocate 1 cube shadow maps.*lower shadow.cache_mb"):
            r.render(scene)
        monkeypatch.setattr(type(gl_ctx), "texture_array", real)
        assert r.render(scene).stats["shadow_maps_rendered"] == 1
    assert gl_ctx.error == "GL_NO_ERROR"


def test_a_failed_frame_leaves_the_callers_framebuffer_and_gl_state(gl_ctx, monkeypatch):
    from rawk.stages import shadows
    scene = small_scene()
    scene.lights[0].shadows = True
    tex = gl_ctx.texture((4, 4), 4)
    mine = gl_ctx.framebuffer([tex])
    mine.use()
    real_pool = shadows.ShadowPool

    def no_memory(*args, **kwargs):
        raise rawk.ContextError("could not allocate the cube shadow maps")
    with rawk.Renderer(16, 16, ctx=gl_ctx) as r:
        monkeypatch.setattr(shadows, "ShadowPool", no_memory)
        with pytest.raises(rawk.ContextError):
            r.render(scene)                        # fails in the shadow stage, after geometry
        assert gl_ctx.fbo is mine
        monkeypatch.setattr(shadows, "ShadowPool", real_pool)
        r.render(scene)
        assert gl_ctx.fbo is mine
    gl_ctx.detect_framebuffer(0).use()
    mine.release()
    tex.release()
    assert gl_ctx.error == "GL_NO_ERROR"


def test_a_new_light_never_inherits_a_removed_lights_map(gl_ctx):
    scene = small_scene()
    old = scene.lights[0]
    old.shadows = True
    settings = rawk.Settings(**{"shadow.updates_per_frame": 0})   # re-renders wait for ever
    with rawk.Renderer(16, 16, settings=settings, ctx=gl_ctx) as r:
        r.render(scene)
        scene.remove(old)
        del old                                   # its id is free for the new light
        scene.add_light(rawk.PointLight(position=(1.5, 1, 0), radius=3, shadows=True))
        frame = r.render(scene)
    assert frame.stats["shadow_maps_rendered"] == 1        # a first render is never deferred
    with rawk.Renderer(16, 16, settings=settings, ctx=gl_ctx) as fresh:
        np.testing.assert_array_equal(frame.hdr, fresh.render(scene).hdr)
