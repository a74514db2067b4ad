"""Every script in examples/ runs as written (small size, few frames) and writes real pictures."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from test_viewer import ROOT, rawk_env, xvfb

EXAMPLES = ROOT / "examples"
BOX = Path("/usr/share/assimp/models/glTF2/BoxTextured-glTF/BoxTextured.gltf")
SIZE = ["--width", "64", "--height", "36"]


def run_example(name: str, *args: str, cwd: Path) -> None:
    run = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=rawk_env(),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr


def picture(path: Path) -> np.ndarray:
    img = np.asarray(Image.open(path).convert("RGB")).astype(np.float64)
    assert img.shape == (36, 64, 3)
    return img


def assert_lit(img: np.ndarray) -> None:
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    assert lum.max() > 100 and lum.std() > 10, "expected a lit picture, not a flat one"


@pytest.mark.parametrize("model", [None, BOX], ids=["primitives", "BoxTextured.gltf"])
def test_render_model_writes_colour_hdr_and_depth(tmp_path, model):
    if model is not None and not model.exists():
        pytest.skip(f"{model} is missing (Debian: apt-get install assimp-testmodels)")
    run_example("render_model.py", *([str(model)] if model else []), *SIZE, "--out", "out", cwd=tmp_path)
    out = tmp_path / "out"
    assert_lit(picture(out / "color.png"))
    hdr, depth = np.load(out / "hdr.npy"), np.load(out / "depth.npy")
    assert hdr.shape == (36, 64, 3) and hdr.dtype == np.float32 and np.isfinite(hdr).all()
    assert depth.shape == (36, 64)
    hit = np.isfinite(depth)
    assert hit.mean() > 0.2 and (depth[hit] > 0).all()
    assert hdr[hit].max() > 0.2, "the surfaces should be lit"
    assert (hdr[~hit] == 0).all(), "pixels that hit nothing show the black background"


def test_many_lights_animation_writes_distinct_frames(tmp_path):
    run_example("many_lights_animation.py", "--lights", "1000", "--frames", "3", *SIZE,
                "--out", "frames", cwd=tmp_path)
    frames = [picture(tmp_path / "frames" / f"frame_{i:04d}.png") for i in range(3)]
    assert sorted(p.name for p in (tmp_path / "frames").iterdir()) == [f"frame_{i:04d}.png" for i in range(3)]
    for img in frames:
        assert_lit(img)
    for a, b in zip(frames, frames[1:]):
        assert np.abs(a - b).mean() > 1, "consecutive frames should differ"


def test_build_scene_renders_and_changes_the_scene(tmp_path):
    run_example("build_scene.py", *SIZE, "--out", "scene", cwd=tmp_path)
    first, second = picture(tmp_path / "scene" / "first.png"), picture(tmp_path / "scene" / "second.png")
    assert_lit(first)
    assert_lit(second)
    assert np.abs(first - second).mean() > 1, "moving the lamp and removing the ball shows"


def test_window_demo_runs_the_viewer(tmp_path):
    run = xvfb([sys.executable, str(EXAMPLES / "window_demo.py"), "--frames", "2", "--screenshot",
                "shot.png", "--no-overlay", *SIZE], cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert_lit(picture(tmp_path / "shot.png"))


def test_dataset_writes_colour_depth_normals_instances_and_intrinsics(tmp_path):
    run_example("dataset.py", *SIZE, "--frames", "2", "--out", "ds", cwd=tmp_path)
    out = tmp_path / "ds"
    for i in range(2):
        assert_lit(picture(out / f"{i:04d}_color.png"))
        meta = json.loads((out / f"{i:04d}.json").read_text())
        k = np.array(meta["camera"]["K"])
        assert k[0, 0] != k[1, 1] and meta["labels"] == {"": 0, "ball": 1, "box": 2, "floor": 3}
        ids = np.asarray(Image.open(out / f"{i:04d}_instance.png")).astype(np.uint16).view(np.int16)
        assert set(np.unique(ids)) == {-1, 0, 1, 2}
        depth_mm = np.asarray(Image.open(out / f"{i:04d}_depth.png"))
        assert depth_mm.dtype == np.uint16 and ((depth_mm > 0) == (ids >= 0)).all()
        normal = np.load(out / f"{i:04d}_normal.npy")
        floor = ids == 0
        np.testing.assert_allclose(normal[floor], np.broadcast_to([0, 1, 0], normal[floor].shape), atol=1e-3)


def test_custom_stage_writes_a_graded_and_a_plain_picture(tmp_path):
    run_example("custom_stage.py", *SIZE, "--out", "out/graded.png", cwd=tmp_path)
    graded, plain = picture(tmp_path / "out" / "graded.png"), picture(tmp_path / "out" / "graded_plain.png")
    assert_lit(graded)
    assert_lit(plain)
    assert np.abs(graded - plain).mean() > 1, "the grade shows in the displayed colour"


def test_shadows_in_your_shader_draws_in_a_window(tmp_path):
    run = xvfb([sys.executable, str(EXAMPLES / "shadows_in_your_shader.py"), "--frames", "2",
                "--screenshot", "shot.png", *SIZE], cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert_lit(picture(tmp_path / "shot.png"))
