"""The command line: outputs whole or not at all, one-line errors with distinct exit codes."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

import rawk.outputs as outputs
from rawk.cli import EXIT_GPU, EXIT_SCENE, EXIT_SETTINGS, main

SCENE = {"rawk_scene": 1, "camera": {"position": [0, 2, 4], "target": [0, 0, 0]},
         "meshes": [{"primitive": "plane", "size": [4, 4]}],
         "lights": [{"type": "point", "position": [0, 1, 0], "radius": 3}]}


def write_scene(tmp_path, data=SCENE, name="s.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_render_writes_png_hdr_and_depth(tmp_path):
    scene = write_scene(tmp_path)
    out = tmp_path / "o"
    assert main(["render", str(scene), "-o", str(out / "c.png"), "--hdr", str(out / "h.npy"),
                 "--depth", str(out / "d.npy"), "--width", "24", "--height", "16", "--set", "tonemap=linear"]) == 0
    color = np.asarray(Image.open(out / "c.png"))
    hdr, depth = np.load(out / "h.npy"), np.load(out / "d.npy")
    assert color.shape == (16, 24, 3) and hdr.shape == (16, 24, 3) and depth.shape == (16, 24)
    assert hdr.max() > 0.1 and np.isfinite(depth).any()
    assert sorted(os.listdir(out)) == ["c.png", "d.npy", "h.npy"]          # no temporary left


@pytest.mark.parametrize("args,code,message", [
    (["--set", "specular=hsv"], EXIT_SETTINGS, "setting 'specular': expected luminance | rgb"),
    (["--set", "speculr=rgb"], EXIT_SETTINGS, "did you mean 'specular'"),
    (["--preset", "ultra"], EXIT_SETTINGS, "fast | balanced | reference"),
    (["--width", "100000"], EXIT_GPU, "exceeds this GPU's limit"),
])
def test_errors_are_one_line_with_distinct_codes(tmp_path, capsys, args, code, message):
    scene = write_scene(tmp_path)
    assert main(["render", str(scene), "-o", str(tmp_path / "x.png"), "--height", "8", *args]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rawk: error: ") and message in err[0]
    assert not (tmp_path / "x.png").exists()


def test_scene_errors_name_file_and_path_and_write_nothing(tmp_path, capsys):
    bad = dict(SCENE, lights=[{"type": "point", "position": [0, 1, 0], "radius": -1}])
    scene = write_scene(tmp_path, bad)
    assert main(["render", str(scene), "-o", str(tmp_path / "x.png")]) == EXIT_SCENE
    err = capsys.readouterr().err
    assert "s.json" in err and "$.lights[0].radius" in err and "> 0" in err
    assert not (tmp_path / "x.png").exists()


def test_debug_shows_the_traceback(tmp_path):
    scene = write_scene(tmp_path, {"rawk_scene": 2})
    proc = subprocess.run([sys.executable, "-m", "rawk", "--debug", "render", str(scene), "-o", str(tmp_path / "x.png")],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "Traceback" in proc.stderr and "SceneError" in proc.stderr


def test_interrupted_write_keeps_the_old_files(tmp_path, monkeypatch):
    """All or nothing: the first file moved into place is put back when the second fails."""
    from rawk import paths
    target, first = tmp_path / "frame.png", tmp_path / "a.png"
    target.write_bytes(b"old")
    first.write_bytes(b"old a")
    real_replace = os.replace

    def fail_second(src, dst, calls=[], **kw):
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real_replace(src, dst, **kw)
    monkeypatch.setattr(paths.os, "replace", fail_second)
    arr = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(KeyboardInterrupt):
        outputs.write_all({first: arr, target: arr})
    assert target.read_bytes() == b"old" and first.read_bytes() == b"old a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png", "frame.png"]   # no temporaries


def test_unwritable_output_is_a_clean_error(tmp_path, capsys):
    scene = write_scene(tmp_path)
    assert main(["render", str(scene), "-o", "/proc/nope/x.png", "--width", "8", "--height", "8"]) != 0
    assert capsys.readouterr().err.startswith("rawk: error:")


@pytest.mark.parametrize("command", [["render", "-o", "x.png"], ["bench"], ["view"],
                                     ["batch", "jobs.jsonl", "--out", "out"]])
@pytest.mark.parametrize("size", [["--width", "0"], ["--height", "-2"], ["--width", "1e3"]])
def test_a_size_that_is_not_a_positive_integer_is_a_settings_error(tmp_path, monkeypatch, capsys,
                                                                    command, size):
    monkeypatch.chdir(tmp_path)
    assert main([*command, *size]) == EXIT_SETTINGS
    err = capsys.readouterr().err.splitlines()
    name, value = size
    assert err == [f"rawk: error: {name}: expected a positive integer, got {value}"]
    assert list(tmp_path.iterdir()) == []      # checked before anything is loaded or written
