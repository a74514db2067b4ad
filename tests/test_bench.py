"""`rawk bench`: the configurations, the error measures against the exact reference, the
Pareto front and the command's JSON lines."""
from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest
from PIL import Image
from test_cli import write_scene

import rawk
from rawk import bench
from rawk.cli import EXIT_OTHER, main
from rawk.meshes import primitive
from rawk.scene import transform_matrix

FIELDS = {"settings", "gpu_ms", "gpu_ms_quartiles", "stage_ms", "renderer", "config", "frames",
          "no_effect", "rmse", "max_err", "psnr", "shadow_mismatch"}


def test_configurations_are_the_presets_then_one_knob_at_a_time():
    configs = bench.configurations()
    assert configs[:3] == [{"preset": "fast"}, {"preset": "balanced"}, {"preset": "reference"}]
    assert len(configs) >= 12
    base = rawk.Settings(preset="balanced")
    for c in configs[3:]:
        (key, value), = [(k, v) for k, v in c.items() if k != "preset"]
        assert c["preset"] == "balanced" and base.get(key) != value
    assert {"pipeline": "forward", "preset": "balanced"} in configs


def test_errors_are_rmse_max_and_psnr_of_linear_radiance():
    truth = np.zeros((4, 5, 3))
    truth[0, 0] = (2.0, 0.0, 0.0)                  # peak 2
    truth[3, 4] = np.inf                           # not finite: left out
    hdr = np.where(np.isfinite(truth), truth + 0.1, 7.0)
    e = bench.errors(hdr, truth)
    assert math.isclose(e["rmse"], 0.1, rel_tol=1e-12) and math.isclose(e["max_err"], 0.1, rel_tol=1e-12)
    assert math.isclose(e["psnr"], 20 * math.log10(2.0 / 0.1), rel_tol=1e-12)
    assert bench.errors(truth, truth)["psnr"] == math.inf


def test_pareto_front_keeps_only_rows_nothing_beats_in_both():
    rows = [{"gpu_ms": 1.0, "rmse": 3.0}, {"gpu_ms": 2.0, "rmse": 1.0},
            {"gpu_ms": 2.5, "rmse": 2.0}, {"gpu_ms": 3.0, "rmse": 1.0}]
    assert bench.pareto(rows) == [True, True, False, False]


def shadowed_scene():
    scene = rawk.Scene(camera=rawk.Camera((0.0, 3.0, 3.0), (0.0, 0.0, 0.0)), ambient=(0.02, 0.02, 0.02))
    scene.add_mesh(primitive("plane", size=[6, 6]), material=rawk.Material(albedo=(0.7, 0.7, 0.7)))
    scene.add_mesh(primitive("sphere", radius=0.4), material=rawk.Material(albedo=(0.6, 0.3, 0.2), specular=0.5),
                   transform=transform_matrix((0.0, 0.6, 0.0)))
    scene.add_light(rawk.PointLight((0.3, 1.8, 0.2), color=(1.0, 0.3, 0.2), radius=4.0, shadows=True))
    scene.add_light(rawk.PointLight((-0.8, 0.9, 0.6), color=(0.2, 0.4, 1.0), radius=3.0))
    return scene


def test_bench_rows_measure_each_configuration_against_the_reference():
    configs = [{"preset": "reference"}, {"preset": "balanced", "light_buffer": "rgba8"}]
    rows = list(bench.run(shadowed_scene(), 48, 32, frames=1, warmup=0, configs=configs, progress=False))
    assert [r["config"] for r in rows] == configs
    for r in rows:
        assert FIELDS <= set(r) and r["gpu_ms"] > 0 and "lighting" in r["stage_ms"]
        assert 0.0 <= r["shadow_mismatch"] < 0.05
    exact, rgba8 = rows
    # The reference preset is within fp32 shading error of the exact model; balanced with
    # rgba8 rounds every light to 1/255 and rebuilds specular colour from luminance.
    assert exact["rmse"] < 2e-4 and rgba8["rmse"] > 5 * exact["rmse"]
    assert rgba8["settings"]["light_buffer"] == "rgba8"


def test_rawk_bench_json_prints_one_line_per_configuration(tmp_path, capsys):
    scene = write_scene(tmp_path)
    assert main(["bench", str(scene), "--json", "--width", "16", "--height", "16", "--frames", "1"]) == 0
    lines = [json.loads(l) for l in capsys.readouterr().out.splitlines() if l.strip()]
    assert [l["config"] for l in lines] == bench.configurations()
    assert all(FIELDS <= set(l) for l in lines)
    assert all(np.isfinite(l["rmse"]) and l["gpu_ms"] > 0 and l["frames"] == 1 for l in lines)
    # The plane lit by one unshadowed light: no shadow, blend or skin setting does anything.
    idle = {bench.label(l["config"]) for l in lines if l["no_effect"]}
    assert {"shadow.resolution=1024", "shadow.bits=32", "transparency=wboit", "sss.mode=separable"} <= idle
    assert not {"preset=balanced", "specular=rgb", "light_buffer=rgba8"} & idle
    assert capsys.readouterr().err == ""       # the progress bar only on a terminal


def plain_scene():
    """No skin, no blended objects, no shadowed light."""
    scene = shadowed_scene()
    for light in scene.lights:
        light.shadows = False
    return scene


def test_fake_timer_shows_the_median_of_the_timed_frames_after_the_warm_up():
    configs = [{"preset": "balanced"}, {"preset": "fast"}]
    timed = [{"a": 9.0, "b": 0.0}, {"a": 4.0, "b": 10.0}, {"a": 100.0, "b": 0.0},
             {"a": 1.0, "b": 0.0}, {"a": 3.0, "b": 0.0}]      # totals 9 14 100 1 3
    calls = []

    def timer(renderer, scene):
        mine = [c for c in calls if c is renderer]
        calls.append(renderer)
        return {"a": 1e6} if len(mine) < 3 else timed[len(mine) - 3]   # 3 warm-up frames
    rows = list(bench.run(plain_scene(), 16, 16, frames=5, warmup=3, configs=configs,
                          reference=False, progress=False, timer=timer))
    first, second = calls[0], calls[3]
    assert calls[:6] == [first] * 3 + [second] * 3
    assert calls[6:] == [first, second] * 5, "timed frames go round the configurations"
    for row in rows:
        assert row["frames"] == 5
        assert row["gpu_ms"] == 9.0, "the median frame total (not a sum of stage medians, 4)"
        assert row["stage_ms"] == {"a": 4.0, "b": 0.0}
        assert row["gpu_ms_quartiles"] == [3.0, 14.0]
        assert "rmse" not in row


def test_what_changes_nothing_is_read_from_the_frames_the_pipeline_runs(gl_ctx, render):
    scene = plain_scene()
    configs = [{"preset": "balanced"}, {"preset": "balanced", "transparency": "wboit"},
               {"preset": "balanced", "sss.mode": "separable"}, {"preset": "balanced", "sss.samples": 25},
               {"preset": "balanced", "shadow.resolution": 64}, {"preset": "balanced", "shadow.path": "vs"},
               {"preset": "balanced", "specular": "rgb"}, {"preset": "balanced", "light_buffer": "rgba8"},
               {"preset": "balanced", "bloom.strength": 0.0}, {"preset": "fast"}]
    with rawk.Renderer(32, 24, settings=rawk.Settings(preset="balanced"), ctx=gl_ctx) as r:
        base = bench.dependence(r, scene)
        idle = [bench.no_effect(r, scene, base, c) for c in configs]
    assert "shadows" not in base.stages and "transparent" not in base.stages and "skin" not in base.stages
    assert idle == [True] * 6 + [False] * 4
    # What is called no effect renders bit for bit what balanced renders; the others do not.
    plain = render(scene, 32, 24)
    for config, same in zip(configs, idle):
        frame = render(scene, 32, 24, **{k.replace(".", "__"): v for k, v in config.items()})
        if same:
            assert np.array_equal(frame.hdr, plain.hdr) and np.array_equal(frame.color, plain.color), config
    # With a shadowed light the shadow settings count again; blending still does nothing.
    scene = shadowed_scene()
    with rawk.Renderer(32, 24, settings=rawk.Settings(preset="balanced"), ctx=gl_ctx) as r:
        base = bench.dependence(r, scene)
        assert "shadows" in base.stages and {"shadow.resolution", "shadow.esm_k"} <= base.reads
        assert not bench.no_effect(r, scene, base, {"preset": "balanced", "shadow.resolution": 64})
        assert bench.no_effect(r, scene, base, {"preset": "balanced", "transparency": "wboit"})


def test_rows_of_no_effect_are_not_ranked():
    rows = [{"config": {"preset": "balanced"}, "gpu_ms": 2.0, "rmse": 1.0, "no_effect": False},
            {"config": {"preset": "balanced", "transparency": "wboit"}, "gpu_ms": 1.0, "rmse": 1.0,
             "no_effect": True},
            {"config": {"preset": "fast"}, "gpu_ms": 1.5, "rmse": 2.0, "no_effect": False}]
    assert bench.pareto(rows) == [True, False, True]
    for r in rows:
        r.update(stage_ms={"lighting": r["gpu_ms"]}, max_err=0.1, psnr=40.0, shadow_mismatch=0.0)
    lines = bench.table(rows).splitlines()
    assert lines[0].endswith("| Pareto |")
    assert lines[2].endswith("| * |") and lines[3].endswith("| no effect here |") and lines[4].endswith("| * |")


def test_rawk_bench_without_reference_tables_and_plots_times_only(tmp_path, monkeypatch, capsys):
    scene = write_scene(tmp_path)
    configs = [{"preset": "balanced"}, {"preset": "balanced", "transparency": "wboit"}]
    monkeypatch.setattr(bench, "configurations", lambda: configs)
    plot = tmp_path / "t.png"
    args = ["bench", str(scene), "--no-reference", "--width", "16", "--height", "16", "--frames", "1"]
    have_matplotlib = True
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        have_matplotlib = False
    assert main(args + (["--plot", str(plot)] if have_matplotlib else [])) == 0
    out = capsys.readouterr().out.splitlines()
    assert "RMSE" not in out[1] and out[1].endswith("| note |")
    assert out[3].startswith("| preset=balanced |") and out[3].endswith("|  |")
    assert out[4].startswith("| transparency=wboit |") and out[4].endswith("| no effect here |")
    if not have_matplotlib:
        pytest.skip("matplotlib is missing: the plot is not checked")
    img = np.asarray(Image.open(plot))
    assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 1


@pytest.mark.parametrize("plot,message", [
    ("t.png", "--plot needs matplotlib: pip install 'rawk-render[plot]'"),
    ("t.pdf", "--plot t.pdf: expected a .png file")])
def test_a_plot_that_cannot_be_made_fails_before_anything_renders(tmp_path, monkeypatch, capsys,
                                                                   plot, message):
    monkeypatch.setitem(sys.modules, "matplotlib", None)      # import matplotlib fails
    monkeypatch.setattr(bench, "run", lambda *a, **k: pytest.fail("rendered before failing"))
    monkeypatch.chdir(tmp_path)
    # A missing scene too: the plot is checked first (else this were a scene error, exit 2).
    assert main(["bench", "missing.json", "--plot", plot]) == EXIT_OTHER
    assert capsys.readouterr().err.splitlines() == [f"rawk: error: {message}"]
    assert list(tmp_path.iterdir()) == []
