"""The stage contract: the pipeline orders stages from their declared slots, refuses
stages that do not fit together with a message naming them, charges deferred shadow maps
to the shadow stage, and lets a caller compose, read and present what the stages wrote."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import rawk
from rawk.errors import PipelineError
from rawk.meshes import primitive
from rawk.graph import order
from rawk.stages import OVER, Stage, Target, Value, default_stages
from rawk.timers import GpuTimers

STAGES = Path(rawk.__file__).parent / "stages"


class Fake(Stage):
    """A stage that is nothing but a declaration."""

    def __init__(self, name, reads=(), writes=(), optional=(), over=()):
        self.name = name
        self._reads, self._optional = tuple(reads), tuple(optional)
        self._writes = {**{s: Target("rgba8") for s in writes}, **{s: OVER for s in over}}

    def reads(self, settings):
        return self._reads

    def optional_reads(self, settings):
        return self._optional

    def writes(self, settings):
        return self._writes


def names(stages):
    return [st.name for st in stages]


def test_the_default_stages_run_in_the_order_given_when_that_order_fits(gl_ctx):
    settings = rawk.Settings(**{"sss.mode": "jittered", "bloom.strength": 0.5, "aa": "fxaa"})
    stages = [st for st in default_stages() if st.name != "forward"]
    assert names(order(stages, settings)) == names(stages)
    # Reversed, the declarations alone put every stage after what it reads; only the
    # stages drawing over hdr (transparent, one per screen-space kind) keep the order they
    # were given in.
    assert names(order(stages[::-1], settings)) == ["sun_shadows", "shadows", "geometry", "lighting",
                                                    "resolve", "transparent", "marble", "skin", "bloom",
                                                    "display", "aa"]


def test_a_stage_runs_after_the_writers_of_what_it_reads_wherever_it_was_put():
    s = rawk.Settings()
    stages = [Fake("tint", reads=["hdr"], writes=["graded"]), Fake("resolve", writes=["hdr"]),
              Fake("over", over=["hdr"]), Fake("display", reads=["graded"], optional=["post"])]
    assert names(order(stages, s)) == ["resolve", "over", "tint", "display"]
    # Stages drawing over one slot keep the order they were given in.
    two = [Fake("resolve", writes=["hdr"]), Fake("b", over=["hdr"]), Fake("a", over=["hdr"]),
           Fake("reader", reads=["hdr"])]
    assert names(order(two, s)) == ["resolve", "b", "a", "reader"]


def test_a_missing_producer_two_writers_and_a_cycle_are_named():
    s = rawk.Settings()
    with pytest.raises(PipelineError, match=r"'lighting' stage reads slot 'depth', which no stage"):
        order([Fake("lighting", reads=["depth"], writes=["light"])], s)
    with pytest.raises(PipelineError, match=r"slot 'hdr' is written by both the 'resolve' and the 'forward'"):
        order([Fake("resolve", writes=["hdr"]), Fake("forward", writes=["hdr"])], s)
    with pytest.raises(PipelineError, match=r"the stages a, b wait on each other's slots"):
        order([Fake("a", reads=["y"], writes=["x"]), Fake("b", reads=["x"], writes=["y"]),
               Fake("c", writes=["z"])], s)
    # An optional read with no writer is no error: the stage runs without it.
    assert names(order([Fake("display", optional=["post"], writes=["color"])], s)) == ["display"]


def test_a_renderer_with_a_stage_missing_fails_before_drawing(gl_ctx):
    scene = rawk.Scene()
    scene.add_mesh(primitive("plane", size=[2, 2]))
    scene.add_light(rawk.PointLight(position=(0, 1, 0), radius=2))
    with rawk.Renderer(16, 16, ctx=gl_ctx) as r:
        r.remove_stage("geometry")
        with pytest.raises(PipelineError, match="'lighting' stage reads slot"):
            r.plan(scene)
        with pytest.raises(PipelineError, match="'lighting' stage reads slot"):
            r.render(scene)
        with pytest.raises(PipelineError, match="no stage named 'nope'; the stages are shadows, sun_shadows, lighting"):
            r.stage("nope")
        with pytest.raises(PipelineError, match="two stages are named 'lighting'"):
            r.add_stage(type(r.stage("lighting"))())


class _Recorder:
    """The GL time-query calls GpuTimers makes, and fixed answers."""

    def __init__(self):
        self.calls, self.n = [], 0

    def gen_query(self):
        self.n += 1
        return self.n

    def begin_timer(self, q):
        self.calls.append(("begin", q))

    def end_timer(self):
        self.calls.append(("end",))

    def query_ready(self, q):
        return True

    def query_ns(self, q):
        return 1_000_000 * q      # query q took q ms

    def delete_query(self, q):
        pass


def test_work_timed_as_another_stage_is_charged_to_it_and_the_outer_stage_resumes():
    gl = _Recorder()
    timers = GpuTimers(gl)
    with timers.time("lighting"):          # query 1
        with timers.time_as("shadows"):    # query 2; lighting resumes as query 3
            pass
    with timers.time("resolve"):           # query 4
        pass
    timers.end_frame()
    # GL queries never nest: each begin has its end before the next begin.
    kinds = [c[0] for c in gl.calls]
    assert kinds == ["begin", "end"] * 4
    assert timers.last == {"lighting": 1 + 3, "shadows": 2, "resolve": 4}


def test_deferred_shadow_maps_are_timed_under_shadows(gl_ctx):
    """More shadowed lights than the pool holds: the later batches' maps are rendered in the
    light pass but charged to the shadow stage, which the lighting stage no longer counts."""
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 6, 0.01), target=(0, 0, 0), fov_y=60))
    scene.add_mesh(primitive("plane", size=[8, 8]))
    scene.add_mesh(primitive("sphere", radius=0.3))
    for x in (-2, 2):
        scene.add_light(rawk.PointLight(position=(x, 1, 0), radius=3, shadows=True))
    settings = rawk.Settings(**{"shadow.resolution": 256, "shadow.bits": 32, "shadow.cache_mb": 2})   # one cube
    with rawk.Renderer(32, 32, settings=settings, ctx=gl_ctx) as r:
        frame = r.render(scene)
        assert frame.stats["shadow_batches"] == 2
        calls = []
        real = r.pipeline.timers.time_as

        def spy(name):
            calls.append(name)
            return real(name)

        r.pipeline.timers.time_as = spy
        r.render(scene)
    assert calls == ["shadows"]               # the second batch's maps, inside the light pass
    assert set(frame.stats["gpu_ms"]) >= {"shadows", "lighting"}


def test_no_stage_imports_another_stage():
    """Stages share only the contract (base) and the shared slots (slots): any stage can be
    replaced without touching another."""
    modules = {p.stem: ast.parse(p.read_text()) for p in STAGES.glob("*.py")}

    def defines_stage(tree):
        return any(getattr(b, "id", "").endswith("Stage") for n in tree.body
                   if isinstance(n, ast.ClassDef) for b in n.bases)

    stage_modules = {name for name, tree in modules.items() if defines_stage(tree)}
    assert {"geometry", "lighting", "shadows", "skin"} <= stage_modules
    for name in stage_modules:
        for node in ast.walk(modules[name]):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                assert node.module not in stage_modules, f"stages/{name}.py imports stages/{node.module}.py"


def lit_scene():
    scene = rawk.Scene(camera=rawk.Camera(position=(0, 3, 2), target=(0, 0, 0), fov_y=50))
    scene.add_mesh(primitive("plane", size=[4, 4]), material=rawk.Material(albedo=(0.6, 0.5, 0.4)))
    scene.add_mesh(primitive("sphere", radius=0.5))
    scene.add_light(rawk.PointLight(position=(0.5, 1.5, 0.5), radius=3, intensity=2, shadows=True))
    return scene


def test_slots_are_readable_as_numpy_and_as_textures(gl_ctx):
    scene = lit_scene()
    with rawk.Renderer(24, 20, ctx=gl_ctx, settings=rawk.Settings(light_buffer="rgba32f")) as r:
        frame = r.render(scene, outputs=("hdr", "light", "gbuffer.normal", "shadows"))
        light = frame.slots["light"]
        assert light.shape == (20, 24, 4) and light.dtype == np.float32
        tex = r.texture("light")
        assert np.array_equal(np.frombuffer(tex.read(), np.float32).reshape(20, 24, 4), light)
        # The light buffer's RGB is the diffuse sum: lit floor pixels have some, the hdr is
        # albedo x (ambient + that) there, so where the light is 0 the hdr is ambient only.
        assert light[..., :3].max() > 0.1
        maps = r.value("shadows")
        assert frame.slots["shadows"].shape == (maps.texture.layers, maps.resolution, maps.resolution, 1)
        assert np.isfinite(frame.slots["shadows"]).all()
        with pytest.raises(rawk.SettingsError, match="unknown 'wboit.accum'.* or a slot this frame wrote"):
            r.render(scene, outputs=("wboit.accum",))
        with pytest.raises(PipelineError, match="slot 'wboit.accum' was not written by the last frame"):
            r.texture("wboit.accum")


def test_a_frame_presented_into_a_callers_texture_is_its_color_bottom_row_first(gl_ctx):
    scene = lit_scene()
    with rawk.Renderer(24, 20, ctx=gl_ctx) as r:
        color = r.render(scene).color
        tex = gl_ctx.texture((24, 20), 4)
        fbo = gl_ctx.framebuffer([tex])
        r.draw(scene, target=fbo)
        got = np.frombuffer(tex.read(), np.uint8).reshape(20, 24, 4)
        fbo.release()
        tex.release()
    assert np.array_equal(got[::-1, :, :3], color)
