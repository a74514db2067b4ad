"""light_bounds=compute (GL 4.3, llvmpipe offers 4.5): the light buffer the compute pass
writes against the one the per-light boxes (gs) blend, and the fallback without GL 4.3."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import run_under_gl33
from test_render import TOP, bounded_scene, exact_plane, plane_scene, random_lights
from test_shadows import many_shadowed_lights

import rawk
from rawk.stages import compute

ROOT = Path(__file__).resolve().parent.parent


def light_buffers(gl_ctx, scene, width, height, **settings):
    """(frame, {slot: float32 (H, W, 4)}) of the light buffer after one frame; rgba8 as
    0..1."""
    overrides = {k.replace("__", "."): v for k, v in settings.items()}
    assert gl_ctx.error == "GL_NO_ERROR"
    with rawk.Renderer(width, height, settings=rawk.Settings.from_dict(overrides), ctx=gl_ctx,
                       strict_gl=True) as r:
        frame = r.render(scene)
        out = {}
        for slot in ("light", "light.specular"):
            tex = r.pipeline.textures.get(slot)
            if tex is None:
                continue
            dtype = {"f1": np.uint8, "f2": np.float16, "f4": np.float32}[tex.dtype]
            data = np.frombuffer(tex.read(), dtype).reshape(tex.height, tex.width, 4).astype(np.float32)
            out[slot] = data / 255.0 if dtype is np.uint8 else data
    assert gl_ctx.error == "GL_NO_ERROR"
    return frame, out


def assert_same_light(gl_ctx, scene, width, height, **settings):
    """The compute pass against gs: equal within 1e-4 relative in rgba32f. In rgba16f and
    rgba8 the boxes round at every blend and the compute pass once, so it is held to the
    rgba32f sums of gs converted once to the format: one unit in the last place (GL leaves
    the rounding of the conversion to the implementation; llvmpipe truncates to fp16)."""
    settings = {"light_buffer": "rgba32f", **settings}
    fmt = settings["light_buffer"]
    frame, got = light_buffers(gl_ctx, scene, width, height, light_bounds="compute", **settings)
    assert frame.stats["light_path"] == "compute"
    _, exact = light_buffers(gl_ctx, scene, width, height, light_bounds="gs",
                             **{**settings, "light_buffer": "rgba32f"})
    assert got.keys() == exact.keys()
    for slot, want in exact.items():
        have = got[slot]
        assert np.isfinite(have).all()
        if fmt == "rgba32f":
            np.testing.assert_allclose(have, want, rtol=1e-4, atol=1e-7, err_msg=slot)
        elif fmt == "rgba16f":
            # One ulp: 2^-10 relative (2^-24 absolute among the subnormals).
            np.testing.assert_allclose(have, want, rtol=2.0**-10 + 1e-4, atol=2.0**-24, err_msg=slot)
        else:
            # UNORM8 clamps to [0, 1]; one step is 1/255.
            assert np.abs(have - np.clip(want, 0, 1)).max() <= 1 / 255 + 1e-4, slot
    return frame, got, exact


def shadowed_scene():
    scene = bounded_scene()
    scene.add_light(rawk.PointLight(position=(0.5, 1.5, 0.2), radius=3.0, intensity=0.5, shadows=True))
    return scene


@pytest.mark.parametrize("light_buffer", ["rgba32f", "rgba16f", "rgba8"])
@pytest.mark.parametrize("specular", ["luminance", "rgb"])
def test_compute_pass_writes_the_light_buffer_of_the_boxes(cctx, specular, light_buffer):
    """61 unshadowed lights (one around the camera: the whole screen) and one shadowed one,
    on a glossy plane and a sphere; every specular and light-buffer mode."""
    _, got, exact = assert_same_light(cctx, shadowed_scene(), 64, 48, specular=specular,
                                      light_buffer=light_buffer)
    assert exact["light"].max() > 0.1 and exact["light"][..., 3].max() > 0.01   # diffuse and specular
    assert ("light.specular" in got) == (specular == "rgb")


def test_compute_pass_in_rgba32f_sums_in_the_order_the_boxes_blend(cctx):
    """Same per-light values, same order, fp32 registers against fp32 blending: a few fp32
    roundings apart where the compiler contracts differently (bit for bit on llvmpipe)."""
    _, got, exact = assert_same_light(cctx, shadowed_scene(), 64, 48, specular="rgb")
    for slot in exact:
        np.testing.assert_allclose(got[slot], exact[slot], rtol=32 * 2.0**-24, atol=1e-9)
        if "llvmpipe" in cctx.info["GL_RENDERER"]:
            np.testing.assert_array_equal(got[slot], exact[slot])


@pytest.mark.parametrize("kind", ["intrinsics", "orthographic"])
def test_off_centre_and_orthographic_cameras(cctx, kind):
    """The tiles' side planes of an off-centre pinhole (planes through the eye) and of
    parallel rays (planes along the view axis): small lights cull per tile, none is lost."""
    pose = np.linalg.inv(rawk.Camera(position=(0.4, 3.0, 6.0), target=(0.5, 0.0, -0.3)).view_matrix())
    if kind == "intrinsics":
        k = np.array([[70.0, 0.0, 25.3], [0.0, 55.0, 30.7], [0.0, 0.0, 1.0]])
        camera = rawk.Camera.from_intrinsics(k, pose, convention="opengl", near=0.5, far=40)
    else:
        camera = rawk.Camera.orthographic(5.0, cam_to_world=pose, convention="opengl", near=0.5, far=40)
    scene = shadowed_scene()
    scene.camera = camera
    frame, got, exact = assert_same_light(cctx, scene, 64, 48, specular="rgb")
    assert (exact["light"][..., :3].max(axis=-1) > 1e-3).mean() > 0.3
    assert camera.projection == ("perspective" if kind == "intrinsics" else "orthographic")


@pytest.mark.parametrize("size", [(1, 1), (17, 9), (33, 31), (2, 40)])
def test_odd_sizes_and_partial_tiles(cctx, size):
    assert_same_light(cctx, shadowed_scene(), *size, specular="rgb")


def test_shadow_batches_past_the_pool_each_add_a_dispatch(cctx):
    """40 shadowed lights in a 1 MiB pool of 128^2 16-bit cubes (5 a batch): every later
    batch renders its maps and adds onto what the earlier ones wrote."""
    scene = many_shadowed_lights(n=40)
    scene.add_light(rawk.PointLight(position=(1.0, 1.0, 1.0), radius=4.0, intensity=0.7))   # and one unshadowed
    keys = {"shadow.resolution": 128, "shadow.bits": 16, "shadow.cache_mb": 1.0, "specular": "rgb"}
    frame, _, exact = assert_same_light(cctx, scene, 48, 40, **keys)
    assert frame.stats["shadow_batches"] > 2
    assert exact["light"].max() > 0.1


def test_ten_thousand_lights_past_every_chunk(cctx):
    """10,000 small lights: the tile lists take 40 rounds of 256; nothing dropped."""
    lights = random_lights(10000, seed=10000, radius=(0.2, 0.8))
    scene = plane_scene(TOP, albedo=(1, 1, 1), specular=0.5, power=8.0)
    for light in lights:
        light.intensity = light.intensity * 0.03    # the sums stay in a comfortable range
        scene.add_light(light)
    frame, got, _ = assert_same_light(cctx, scene, 32, 32)
    assert frame.stats["lights"] == 10000
    diffuse = exact_plane(TOP, 32, 32, lights, (1, 1, 1))[1]
    assert diffuse.max() > 0.05
    assert np.abs(got["light"][..., :3] - diffuse).max() < 1e-3 * max(1.0, diffuse.max())


def test_lights_over_one_binding_dispatch_in_parts(cctx, monkeypatch):
    """A storage-buffer binding smaller than the frame's lights (at most 32 here): parts that
    start mid-record-block and add onto each other."""
    monkeypatch.setattr(compute, "bind_lights", lambda ctx: 32)
    assert_same_light(cctx, shadowed_scene(), 40, 24, specular="rgb")


def test_no_light_reaching_the_screen_writes_zeros(cctx):
    scene = plane_scene(TOP)
    scene.add_light(rawk.PointLight(position=(0.0, 9.0, 0.0), radius=1.0))    # behind the camera
    scene.add_light(rawk.PointLight(position=(30.0, 0.5, 0.0), radius=1.0))   # off screen
    frame, got, _ = assert_same_light(cctx, scene, 24, 16)
    assert not got["light"].any()
    scene = plane_scene(TOP)
    frame, got = light_buffers(cctx, scene, 8, 8, light_bounds="compute")
    assert "lighting" not in frame.stats["gpu_ms"]     # no light: no pass, as with gs


def test_the_frame_equals_the_boxes_frame(cctx):
    """Resolve reads what the dispatch stored (the memory barrier)."""
    scene = shadowed_scene()
    images = []
    for bounds in ("gs", "compute"):
        with rawk.Renderer(40, 30, settings=rawk.Settings(light_bounds=bounds, light_buffer="rgba32f",
                                                          specular="rgb"), ctx=cctx) as r:
            images.append(r.render(scene).hdr)
    assert images[0].max() > 0.1
    np.testing.assert_allclose(images[1], images[0], rtol=1e-4, atol=1e-6)


def test_without_gl43_compute_falls_back_to_the_boxes():
    """A 3.3 context (Mesa's version override, in a fresh process): no error, the boxes run,
    `rawk info` says so."""
    out, info = run_under_gl33("""
        from test_compute import shadowed_scene
        hdr = {}
        for bounds in ("gs", "compute"):
            with rawk.Renderer(32, 24, settings=rawk.Settings(light_bounds=bounds), ctx=ctx, strict_gl=True) as r:
                frame = r.render(shadowed_scene())
                print("PATH", bounds, frame.stats["light_path"])
                hdr[bounds] = frame.hdr
        print("SAME", bool(np.array_equal(hdr["gs"], hdr["compute"])))
    """)
    assert "PATH compute gs" in out and "PATH gs gs" in out
    assert "SAME True" in out
    assert "compute shaders (GL 4.3): no" in info
    assert "light_bounds=compute runs gs" in info


def test_rawk_info_says_compute_runs(cctx):
    info = subprocess.run([sys.executable, "-m", "rawk", "info"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert info.returncode == 0, info.stderr
    assert "compute shaders (GL 4.3): yes" in info.stdout
    assert "light_bounds=compute runs compute" in info.stdout


def test_headless_context_asks_for_gl43_then_gl33(monkeypatch):
    import moderngl

    from rawk import context

    asked = []

    class Context33:
        version_code = 330
        info = {"GL_VERSION": "3.3 Mesa"}

    def create(**kw):
        asked.append(kw["require"])
        if kw["require"] > 330:
            raise Exception("eglCreateContext failed (0x3009)")
        return Context33()
    monkeypatch.setattr(moderngl, "create_standalone_context", create)
    assert isinstance(context.create_headless(), Context33)
    assert asked == [430, 330]


def test_auto_measures_once_on_a_large_enough_frame_and_remembers(cctx, tmp_path, monkeypatch):
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))
    scene = bounded_scene()
    with rawk.Renderer(16, 16, settings=rawk.Settings(light_bounds="auto"), ctx=cctx, strict_gl=True) as r:
        small = r.render(scene)
        assert small.stats["light_path"] == "gs" and "light_path_ms" not in small.stats
        assert not (tmp_path / "light_path.json").exists()        # too small to tell
        r.resize(256, 256)
        first = r.render(scene)
        measured = first.stats["light_path_ms"]
        assert set(measured) == {"gs", "tiled", "compute"}
        assert first.stats["light_path"] == min(measured, key=measured.get)
        again = r.render(scene)
        assert again.stats["light_path"] == first.stats["light_path"] and "light_path_ms" not in again.stats
    import json
    known = json.loads((tmp_path / "light_path.json").read_text())
    assert list(known.values()) == [first.stats["light_path"]]
    with rawk.Renderer(256, 256, settings=rawk.Settings(light_bounds="auto"), ctx=cctx) as r:
        later = r.render(scene)                              # a new renderer reads the cache
        assert later.stats["light_path"] == first.stats["light_path"] and "light_path_ms" not in later.stats
    with rawk.Renderer(256, 256, settings=rawk.Settings(light_bounds="gs"), ctx=cctx) as r:
        np.testing.assert_allclose(later.hdr, r.render(scene).hdr, atol=2e-3)   # fp16 light buffer


def test_package_data_ships_the_compute_shaders():
    import fnmatch
    import tomllib
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["rawk.glsl"]
    shaders = [p.relative_to(ROOT / "glsl").as_posix() for p in (ROOT / "glsl").rglob("*.comp")]
    assert shaders
    for name in shaders:
        assert any(fnmatch.fnmatch(name, pat) and name.count("/") == pat.count("/") for pat in patterns), name


def test_auto_goes_on_without_tiled_where_its_masks_do_not_fit(cctx, tmp_path, monkeypatch):
    from rawk.stages.tiled import TiledLights
    monkeypatch.setenv("RAWK_CACHE_DIR", str(tmp_path))

    def too_many(*args, **kwargs):
        raise rawk.ContextError("light_bounds=tiled: past this GPU's limit")
    monkeypatch.setattr(TiledLights, "upload", too_many)
    scene = bounded_scene()
    with rawk.Renderer(256, 256, settings=rawk.Settings(light_bounds="auto"), ctx=cctx, strict_gl=True) as r:
        frame = r.render(scene)
    assert set(frame.stats["light_path_ms"]) == {"gs", "compute"}
    assert frame.stats["light_path"] in ("gs", "compute")
    with rawk.Renderer(256, 256, settings=rawk.Settings(light_bounds="gs"), ctx=cctx) as r:
        np.testing.assert_allclose(frame.hdr, r.render(scene).hdr, atol=2e-3)


def test_a_compute_shader_that_fails_names_its_file_and_line(cctx, monkeypatch):
    from rawk import shaders
    source = "layout(local_size_x = 1) in;\nvoid main() {\n    undeclared = 1;\n}\n"
    real = shaders.read
    monkeypatch.setattr(shaders, "read", lambda name: source if name == "lighting/broken.comp" else real(name))
    with pytest.raises(rawk.ContextError, match=r"(?s)compute shader \(lighting/broken.comp\).*glsl/lighting/broken.comp:3"):
        shaders.ProgramCache(cctx).compute("lighting/broken.comp")
    assert cctx.error in ("GL_NO_ERROR", "GL_INVALID_OPERATION", "GL_INVALID_VALUE")


def extreme_scenes():
    """test_extremes.py's corner cases of the box path, for the tiles' culling."""
    from conftest import pixel_rays, plane_hits
    from test_extremes import TOP as TOP_E
    from test_extremes import plane
    from rawk.meshes import primitive
    from rawk.scene import transform_matrix
    scenes = {}
    scene = plane()        # a receiver exactly at a light centre
    rays = pixel_rays(TOP_E["position"], TOP_E["target"], TOP_E["up"], TOP_E["fov_y"], 33, 33)
    p, _ = plane_hits(TOP_E["position"], rays)
    scene.add_light(rawk.PointLight(position=tuple(p[16, 16]), radius=1.0))
    scenes["light_centre_on_a_receiver"] = (scene, 33, 33)
    scene = plane(camera=dict(position=(0.0, 1.0, 3.0), target=(0.0, 0.0, 0.0), up=(0, 1, 0), fov_y=60.0))
    scene.add_mesh(primitive("box", extents=[1, 1, 1]), material=rawk.Material(albedo=(0.8, 0.3, 0.3)),
                   transform=transform_matrix((0, 0.5, 0)))
    scene.add_light(rawk.PointLight(position=(0, 0.5, 0), radius=2.0, intensity=3.0))     # in the box
    scene.add_light(rawk.PointLight(position=(0, 1.0, 3.0), radius=5.0, intensity=0.5))   # around the eye
    scenes["light_in_a_mesh_eye_in_a_light"] = (scene, 48, 36)
    # A 0.5 degree field of view, near 0.01, a wall 100 m away, the light's far side 5 cm
    # behind it: nearly parallel tile planes and a depth range at the edge of the light.
    scene = rawk.Scene(camera=rawk.Camera(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0),
                                          fov_y=0.5, near=0.01, far=1000.0))
    scene.add_mesh(primitive("plane", size=[20, 20]), material=rawk.Material(albedo=(1, 1, 1)),
                   transform=transform_matrix((0.0, 0.0, -100.0), rotation=(90, 0, 0)))
    scene.add_light(rawk.PointLight(position=(0.0, 0.0, -99.05), radius=1.0, intensity=50.0))
    scenes["far_wall_narrow_fov"] = (scene, 32, 32)
    scene = plane(specular=0.3, power=32)
    scene.add_light(rawk.PointLight(position=(0.2, 1.0, 0.0), radius=3.0, intensity=1e4))
    scenes["hdr"] = (scene, 32, 32)
    return scenes


@pytest.mark.parametrize("name", list(extreme_scenes()))
def test_corner_cases_of_the_boxes(cctx, name):
    scene, w, h = extreme_scenes()[name]
    _, _, exact = assert_same_light(cctx, scene, w, h, specular="rgb")
    assert exact["light"].max() > 0.01
