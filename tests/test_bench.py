"""`rawk bench`: the configurations, the error measures against the exact reference, the
Pareto front and the command's JSON lines."""
from __future__ import annotations

import json
import math

import numpy as np
from test_cli import write_scene

import rawk
from rawk import bench
from rawk.cli import main
from rawk.meshes import primitive
from rawk.scene import transform_matrix

FIELDS = {"settings", "gpu_ms", "stage_ms", "renderer", "config", "rmse", "max_err", "psnr",
          "shadow_mismatch"}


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
    rows = list(bench.run(shadowed_scene(), 48, 32, frames=1, configs=configs, progress=None))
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
    assert all(np.isfinite(l["rmse"]) and l["gpu_ms"] > 0 for l in lines)
