"""Hostile inputs and faults: every failure is one `rawk: error:` line with its exit code,
and nothing is written, created or changed; nothing hangs; nothing is written outside what
the user named."""
from __future__ import annotations

import ctypes
import json
import math
import os
import signal
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import rawk
from rawk.batch import MANIFEST, read_jobs, render_many
from rawk.cli import EXIT_OTHER, EXIT_SCENE, EXIT_SETTINGS, main
from rawk.errors import RawkWarning
from rawk.meshes import primitive

SCENE = {"rawk_scene": 1,
         "camera": {"position": [0, 1.5, 4], "target": [0, 0.5, 0]},
         "materials": {"m": {"albedo": [0.8, 0.5, 0.3]}},
         "meshes": [{"primitive": "plane", "size": [4, 4]},
                    {"primitive": "sphere", "radius": 0.6, "material": "m",
                     "transform": {"translation": [0, 0.6, 0]}}],
         "lights": [{"type": "point", "position": [1, 2, 1], "radius": 6, "intensity": 2}]}
SMALL = ["--width", "16", "--height", "12"]


def write(path: Path, data) -> str:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return str(path)


def tree(folder: Path) -> dict:
    """Every entry below ``folder``, links not followed: its kind and a regular file's bytes."""
    out = {}
    for root, dirs, names in os.walk(folder):
        for name in dirs + names:
            p = Path(root) / name
            st = p.lstat()
            out[str(p.relative_to(folder))] = (stat.S_IFMT(st.st_mode),
                                               p.read_bytes() if stat.S_ISREG(st.st_mode) else
                                               os.readlink(p) if stat.S_ISLNK(st.st_mode) else None)
    return out


def run(capsys, *args) -> tuple[int, list[str]]:
    code = main([str(a) for a in args])
    return code, capsys.readouterr().err.splitlines()


def failed(capsys, code_expected: int, *args, contains: str = "") -> str:
    """Run rawk; assert the exit code and one `rawk: error:` line on stderr, and return it."""
    code, err = run(capsys, *args)
    assert code == code_expected, err
    assert len(err) == 1 and err[0].startswith("rawk: error: "), err
    assert contains in err[0], err[0]
    return err[0]


@pytest.fixture
def scene_file(tmp_path):
    return write(tmp_path / "scene.json", SCENE)


# --------------------------------------------------------------------------- 1. paths


def test_a_symlink_inside_out_pointing_outside_is_not_written_through(tmp_path, capsys):
    outside, out = tmp_path / "outside", tmp_path / "out"
    outside.mkdir()
    out.mkdir()
    (out / "link").symlink_to(outside)
    jobs = write(tmp_path / "jobs.jsonl", json.dumps({"scene": SCENE, "out": "link/escaped.png"}))
    before = tree(tmp_path)
    failed(capsys, EXIT_SCENE, "batch", jobs, "--out", out, *SMALL, contains="outside the output folder")
    assert tree(tmp_path) == before and not any(outside.iterdir())


def test_a_symlink_swapped_in_after_validation_is_not_followed(tmp_path):
    outside, out = tmp_path / "outside", tmp_path / "out"
    outside.mkdir()
    (out / "sub").mkdir(parents=True)
    jobs = read_jobs([{"scene": SCENE, "out": "sub/f.png"}], width=16, height=12, outputs=out)
    (out / "sub").rmdir()
    (out / "sub").symlink_to(outside)
    with pytest.raises(rawk.RawkError, match="no longer a folder"):
        list(render_many(jobs, out))
    assert not any(outside.iterdir())


def _device_or_fifo(path: Path) -> None:
    try:   # a copy of /dev/full's node, where this user may make device nodes
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 7))
    except (PermissionError, OSError):
        os.mkfifo(path)


def test_output_onto_a_device_node_is_refused_and_the_node_untouched(tmp_path, scene_file, capsys):
    node = tmp_path / "node.png"
    _device_or_fifo(node)
    before = node.lstat()
    failed(capsys, EXIT_OTHER, "render", scene_file, "-o", node, *SMALL, contains="expected a regular file")
    after = node.lstat()
    assert (after.st_mode, after.st_rdev, after.st_ino) == (before.st_mode, before.st_rdev, before.st_ino)


@pytest.mark.parametrize("outputs", [
    ["-o", "a.png", "--depth", "a.png"],
    ["-o", "a.png", "--hdr", "x.npy", "--depth", "{abs}/x.npy"],
    ["-o", "a.png", "--hdr", "sub/../x.npy", "--normal", "./x.npy"],
    ["-o", "a.png", "--hdr", "a.png/b.npy"],
    ["-o", "d/a.png", "--hdr", "d"],
])
def test_two_outputs_naming_one_file_or_a_file_and_its_folder(tmp_path, scene_file, capsys,
                                                              monkeypatch, outputs):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    monkeypatch.setattr("rawk.renderer.Renderer.render", lambda *a, **k: pytest.fail("rendered"))
    before = tree(tmp_path)
    args = [o.replace("{abs}", str(tmp_path)) for o in outputs]
    failed(capsys, EXIT_OTHER, "render", scene_file, *args, *SMALL)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("lines", [
    [{"out": "a.png", "hdr": "h.npy", "depth": "./h.npy"}],
    [{"out": "a.png"}, {"out": "a.png/b.png"}],
    [{"out": "d/b.png"}, {"out": "d.png", "depth": "d"}],
    [{"out": f"{MANIFEST}/x.png"}],
])
def test_batch_outputs_colliding_are_refused_before_rendering(tmp_path, capsys, monkeypatch, lines):
    jobs = write(tmp_path / "jobs.jsonl", "".join(json.dumps({"scene": SCENE, **line}) + "\n"
                                                  for line in lines))
    monkeypatch.setattr("rawk.batch.Renderer", lambda *a, **k: pytest.fail("something rendered"))
    before = tree(tmp_path)
    failed(capsys, EXIT_SCENE, "batch", jobs, "--out", tmp_path / "out", *SMALL)
    assert tree(tmp_path) == before


def test_a_250_byte_file_name_is_written_and_a_256_byte_one_refused(tmp_path, scene_file, capsys):
    name = "x" * 246 + ".png"
    assert main(["render", scene_file, "-o", str(tmp_path / name), *SMALL]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, "scene.json"])
    capsys.readouterr()
    before = tree(tmp_path)
    failed(capsys, EXIT_OTHER, "render", scene_file, "-o", tmp_path / ("y" * 252 + ".png"), *SMALL,
           contains="longer than 255 bytes")
    assert tree(tmp_path) == before


def test_a_failed_command_creates_nothing_and_replaces_nothing(tmp_path, scene_file, capsys):
    (tmp_path / "a.png").write_bytes(b"old")
    (tmp_path / "dir.npy").mkdir()
    before = tree(tmp_path)
    # A bad output beside a good one: refused before rendering, the good one's file kept.
    failed(capsys, EXIT_OTHER, "render", scene_file, "-o", tmp_path / "a.png", "--hdr",
           tmp_path / "dir.npy", *SMALL, contains="found a folder")
    # A bad scene: the new folders for the outputs are not made.
    bad = write(tmp_path / "bad.json", {**SCENE, "ambient": [1, 1]})
    failed(capsys, EXIT_SCENE, "render", bad, "-o", tmp_path / "new" / "sub" / "x.png", *SMALL)
    assert tree(tmp_path) == {**before, "bad.json": (stat.S_IFREG, (tmp_path / "bad.json").read_bytes())}


def test_outputs_appear_together_or_not_at_all(tmp_path, monkeypatch):
    from rawk import outputs, paths
    real_replace, calls = os.replace, []
    (tmp_path / "old.npy").write_bytes(b"old")

    def fail_third(src, dst, **kw):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real_replace(src, dst, **kw)
    monkeypatch.setattr(paths.os, "replace", fail_third)
    a = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(OSError):
        outputs.write_all({tmp_path / "new" / "a.png": a, tmp_path / "old.npy": a.astype(np.float32),
                           tmp_path / "new" / "c.png": a})
    assert tree(tmp_path) == {"old.npy": (stat.S_IFREG, b"old")}


# --------------------------------------------------------------------------- 2. inputs


def _fifo_run(tmp_path, args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rawk", *map(str, args)], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)


@pytest.mark.parametrize("role", ["scene", "jobs", "texture"])
def test_a_fifo_as_input_is_refused_at_once(tmp_path, role):
    fifo = tmp_path / ("in.png" if role == "texture" else "in.json")
    os.mkfifo(fifo)
    if role == "scene":
        args = ["render", fifo, "-o", tmp_path / "x.png"]
    elif role == "jobs":
        args = ["batch", fifo, "--out", tmp_path / "out"]
    else:
        scene = write(tmp_path / "s.json", {**SCENE, "materials": {"m": {"texture": "in.png"}}})
        args = ["render", scene, "-o", tmp_path / "x.png"]
    before = tree(tmp_path)
    proc = _fifo_run(tmp_path, args + SMALL)
    err = proc.stderr.splitlines()
    assert proc.returncode == EXIT_SCENE and len(err) == 1, proc.stderr
    assert err[0].startswith("rawk: error: ") and "expected a regular file" in err[0] and "FIFO" in err[0]
    assert tree(tmp_path) == before


@pytest.mark.parametrize("source", ["/dev/zero", "/dev/urandom", "folder", "junk"])
@pytest.mark.parametrize("role", ["scene", "jobs"])
def test_devices_folders_and_binary_junk_as_input(tmp_path, capsys, source, role):
    (tmp_path / "folder.json").mkdir()
    (tmp_path / "junk.json").write_bytes(bytes(range(256)) * 64)
    path = {"folder": tmp_path / "folder.json", "junk": tmp_path / "junk.json"}.get(source, source)
    before = tree(tmp_path)
    args = (["render", path, "-o", tmp_path / "x.png"] if role == "scene"
            else ["batch", path, "--out", tmp_path / "out"])
    failed(capsys, EXIT_SCENE, *args, *SMALL)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("where, value, path", [
    (("materials", "m", "albedo"), [1e308, 0, 0], "$.materials.m.albedo[0]"),
    (("materials", "m", "albedo"), [3.5e38, 0, 0], "$.materials.m.albedo[0]"),
    (("materials", "m", "specular_power"), 1e308, "$.materials.m.specular_power"),
    (("materials", "m", "specular"), 1e39, "$.materials.m.specular"),
    (("ambient",), [0, 1e308, 0], "$.ambient[1]"),
    (("background",), [0, 0, 1e5], "$.background[2]"),
    (("lights", 0, "color"), [1e308, 1, 1], "$.lights[0].color[0]"),
    (("lights", 0, "intensity"), 1e308, "$.lights[0].intensity"),
    (("lights", 0, "intensity"), 10 ** 400, "$.lights[0].intensity"),
    (("lights", 0, "position"), [1e39, 0, 0], "$.lights[0].position[0]"),
    (("settings",), {"exposure": 10 ** 400}, "exposure"),
])
def test_numbers_past_float32_or_their_range_are_refused_with_the_json_path(tmp_path, capsys,
                                                                            where, value, path):
    data = json.loads(json.dumps(SCENE))
    node = data
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = value
    scene = write(tmp_path / "s.json", data)
    before = tree(tmp_path)
    line = failed(capsys, EXIT_SCENE, "render", scene, "-o", tmp_path / "x.png", *SMALL)
    assert path in line
    assert tree(tmp_path) == before


def test_the_largest_accepted_colours_stay_finite(render):
    scene = rawk.Scene(ambient=(1e4, 1e4, 1e4), background=(1e4, 1e4, 1e4),
                       camera=rawk.Camera(position=(0, 1.5, 4), target=(0, 0.5, 0)))
    scene.add_mesh(primitive("sphere", radius=0.6),
                   material=rawk.Material(albedo=(1e3,) * 3, specular=1e3, specular_power=1e6))
    for x in (-1, 1):
        scene.add_light(rawk.PointLight(position=(x, 1, 1), radius=6, color=(1e3,) * 3,
                                        intensity=1e4))
    frame = render(scene, 16, 12)
    assert np.isfinite(frame.hdr).all() and frame.hdr.max() > 1e4


@pytest.mark.parametrize("bounds", ["gs", "tiled", "compute"])
def test_a_light_at_float32s_edge_adds_nothing_and_warns_nothing(render, bounds):
    # Its view-space centre (y and z mixed by the camera's rotation) is past fp32's range.
    def scene(far_light: bool) -> rawk.Scene:
        s = rawk.Scene(camera=rawk.Camera(position=(0, 2, 4), target=(0, 0, 0)))
        s.add_mesh(primitive("plane", size=[6, 6]), material=rawk.Material(albedo=(0.6, 0.6, 0.6)))
        s.add_light(rawk.PointLight(position=(0.5, 1.0, 0.0), radius=5.0))
        if far_light:
            s.add_light(rawk.PointLight(position=(-1.0, 3e38, 3e38), radius=1e4))
        return s
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frame = render(scene(True), 16, 12, light_bounds=bounds, light_buffer="rgba32f")
    near = render(scene(False), 16, 12, light_bounds=bounds, light_buffer="rgba32f")
    assert near.hdr.max() > 0.05
    np.testing.assert_allclose(frame.hdr, near.hdr, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("case", ["bigint", "bigint-job", "deep", "deep-job", "nul", "surrogate",
                                  "nul-job", "surrogate-out", "newline"])
def test_hostile_json_gives_the_one_line_error(tmp_path, capsys, case):
    big = "1" * 5000
    if case == "bigint":
        scene = write(tmp_path / "s.json", '{"rawk_scene": 1, "ambient": [%s, 0, 0]}' % big)
        args = ["render", scene, "-o", tmp_path / "x.png"]
    elif case == "deep":
        scene = write(tmp_path / "s.json", '{"rawk_scene": 1, "x": ' + "[" * 100000 + "]" * 100000 + "}")
        args = ["render", scene, "-o", tmp_path / "x.png"]
    elif case in ("nul", "surrogate", "newline"):
        name = {"nul": "a\u0000b.obj", "surrogate": "\ud800.obj", "newline": "a\nb.obj"}[case]
        scene = tmp_path / "s.json"
        scene.write_text(json.dumps({**SCENE, "meshes": [{"path": name}]}))
        args = ["render", scene, "-o", tmp_path / "x.png"]
    else:
        line = {"bigint-job": '{"scene": "s.json", "out": "a.png", "width": %s}' % big,
                "deep-job": '{"scene": ' + "[" * 100000 + "]" * 100000 + ', "out": "a.png"}',
                "nul-job": json.dumps({"scene": "s\u0000.json", "out": "a.png"}),
                "surrogate-out": json.dumps({"scene": SCENE, "out": "\ud800.png"})}[case]
        jobs = write(tmp_path / "jobs.jsonl", line + "\n")
        args = ["batch", jobs, "--out", tmp_path / "out"]
    before = tree(tmp_path)
    line = failed(capsys, EXIT_SCENE, *args, *SMALL)
    assert len(line) < 1200
    assert tree(tmp_path) == before


def test_junk_under_an_unknown_key_is_reported_without_a_path_per_element(tmp_path, capsys):
    """A million-element list: the unknown key is found, and a NaN deep inside it is named by
    its path (paths are spelled out only for what is reported)."""
    data = '{"rawk_scene": 1, "junk": [' + ",".join(["[0.5, 1]"] * 500000) + "]}"
    scene = write(tmp_path / "s.json", data)
    failed(capsys, EXIT_SCENE, "render", scene, "-o", tmp_path / "x.png", *SMALL,
           contains="$.junk: unknown key")
    nan = write(tmp_path / "n.json", '{"rawk_scene": 1, "meshes": [' + ",".join(["{}"] * 1000)
                + ', {"x": [0, [1, NaN]]}]}')
    failed(capsys, EXIT_SCENE, "render", nan, "-o", tmp_path / "x.png", *SMALL,
           contains="$.meshes[1000].x[1][1]: expected a finite number")


def test_a_file_of_too_many_values_is_refused_before_it_is_parsed(tmp_path, capsys, monkeypatch):
    from rawk.scene import loader as scene
    monkeypatch.setattr(scene, "MAX_JSON_VALUES", 1000)
    monkeypatch.setattr(scene.json, "loads", lambda *a, **k: pytest.fail("parsed"))
    path = write(tmp_path / "s.json", '{"rawk_scene": 1, "junk": [' + ",".join(["0"] * 1002) + "]}")
    failed(capsys, EXIT_SCENE, "render", path, "-o", tmp_path / "x.png", contains="more than 1,000 JSON values")


# --------------------------------------------------------------------------- 3. batch


def _jobs(n, **extra):
    return [{"scene": SCENE, "out": f"f{i:03d}.png", "camera": {"position": [4 * math.sin(i), 1.5, 4 * math.cos(i)]},
             "width": 16, "height": 12, **extra} for i in range(n)]


def test_a_stopped_worker_is_killed_and_its_frames_finish_on_another(tmp_path):
    out = tmp_path / "out"
    stopped, seen = None, []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for result in render_many(_jobs(12), out, workers=2, worker_timeout=3.0):
            seen.append((result.index, result.worker))
            if stopped is None:
                stopped = result.worker
                os.kill(int(stopped.split()[1]), signal.SIGSTOP)
    pid = int(stopped.split()[1])
    assert sorted(i for i, _ in seen) == list(range(12))   # each frame once
    assert len({w for _, w in seen}) >= 2
    assert any(issubclass(w.category, RawkWarning) and f"pid {pid}" in str(w.message) for w in caught)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    assert len(list(out.glob("f*.png"))) == 12


def test_stale_temporaries_go_a_changed_output_is_rendered_again(tmp_path, capsys):
    out = tmp_path / "out"
    jobs = write(tmp_path / "jobs.jsonl", "".join(json.dumps(j) + "\n" for j in _jobs(2)))
    assert main(["batch", jobs, "--out", str(out)]) == 0
    capsys.readouterr()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    stale, live = out / f".rawk-{dead}-0123abcd.tmp", out / f".rawk-{os.getpid()}-0123abcd.tmp"
    stale.write_bytes(b"half")
    live.write_bytes(b"being written")
    good = (out / "f001.png").read_bytes()
    (out / "f001.png").write_bytes(bytes(len(good)))   # same size, other bytes
    assert main(["batch", jobs, "--out", str(out)]) == 0
    assert capsys.readouterr().out.startswith("1 frames rendered")
    assert (out / "f001.png").read_bytes() == good
    assert not stale.exists() and live.exists()


def test_a_corrupt_manifest_line_is_a_warning_with_its_number(tmp_path, capsys):
    out = tmp_path / "out"
    jobs = write(tmp_path / "jobs.jsonl", "".join(json.dumps(j) + "\n" for j in _jobs(2)))
    assert main(["batch", jobs, "--out", str(out)]) == 0
    with open(out / MANIFEST, "ab") as f:
        f.write(b'\xff\xfe{"key": \n[1, 2]\n')
    capsys.readouterr()
    code, err = run(capsys, "batch", jobs, "--out", out)
    assert code == 0 and len(err) == 1, err
    assert err[0].startswith("rawk: warning: ") and "lines 3, 4" in err[0]


@pytest.mark.parametrize("width", [100000, 10 ** 30])
def test_a_frame_too_large_is_caught_when_the_jobs_are_read(tmp_path, capsys, monkeypatch, width):
    jobs = write(tmp_path / "jobs.jsonl", json.dumps({"scene": SCENE, "out": "a.png", "width": width}))
    monkeypatch.setattr("rawk.batch.Renderer", lambda *a, **k: pytest.fail("something rendered"))
    before = tree(tmp_path)
    failed(capsys, EXIT_SCENE, "batch", jobs, "--out", tmp_path / "out", contains="width: expected an integer in [1, 32768]")
    assert tree(tmp_path) == before


# --------------------------------------------------------------------------- 4. CLI


@pytest.mark.parametrize("args", [["render", "--height", "abc"], ["render", "--width", "1e3"],
                                  ["render", "--set"], ["render", "s.json", "-o", "x.png", "--preset", ""],
                                  ["render", "s.json", "-o", ""], ["batch", "j.jsonl", "--out", ""],
                                  ["render", "s.json", "-o", "x.png", "--set", ""], ["nonsense"],
                                  ["batch", "j.jsonl", "--out", "o", "--worker-timeout", "0"]])
def test_argument_errors_are_one_line_with_the_settings_code(tmp_path, capsys, monkeypatch, args):
    monkeypatch.chdir(tmp_path)
    write(tmp_path / "s.json", SCENE)
    before = tree(tmp_path)
    failed(capsys, EXIT_SETTINGS, *args)
    assert tree(tmp_path) == before


# --------------------------------------------------------------------------- 5. cache files


@pytest.mark.parametrize("content", [b"[1, 2]", b'"fast"', b"\x00\xffjunk{"])
def test_a_corrupt_cache_file_is_ignored_with_one_warning_and_rewritten(tmp_path, capsys,
                                                                        monkeypatch, content):
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "shadow_path.json").write_bytes(content)
    monkeypatch.setenv("RAWK_CACHE_DIR", str(cache))
    scene = write(tmp_path / "s.json", {**SCENE, "lights": [{**SCENE["lights"][0], "shadows": True}],
                                        "settings": {"shadow.path": "auto", "shadow.resolution": 32}})
    code, err = run(capsys, "render", scene, "-o", tmp_path / "x.png", *SMALL)
    assert code == 0 and len(err) == 1 and err[0].startswith("rawk: warning: "), err
    assert "shadow_path.json" in err[0]
    assert isinstance(json.loads((cache / "shadow_path.json").read_text()), dict)


# --------------------------------------------------------------------------- 6. --strict-gl


def test_strict_gl_judges_the_next_frame_on_its_own(gl_ctx, monkeypatch):
    """A stage fails (as an allocation that ran out of memory does) and leaves a GL error
    flagged: the frame fails, the next one does not fail on that stale error."""
    from rawk.context import RawGL
    r = rawk.Renderer(16, 12, ctx=gl_ctx, strict_gl=True)
    scene = rawk.Scene.from_dict(SCENE)
    stage = r.pipeline.stages[0]
    real = type(stage).execute
    enable = RawGL()._fn("glEnable", ctypes.c_uint)

    def failing(self, io):
        enable(0xFFFF)   # GL_INVALID_ENUM, not read here
        raise rawk.ContextError("GL_OUT_OF_MEMORY allocating a target")
    monkeypatch.setattr(type(stage), "execute", failing)
    with pytest.raises(rawk.ContextError):
        r.render(scene)
    monkeypatch.setattr(type(stage), "execute", real)
    frame = r.render(scene)
    assert np.isfinite(frame.hdr).all()
    r.close()
    assert gl_ctx.error == "GL_NO_ERROR"


# --------------------------------------------------------------------------- 7. ranges


def test_a_shadow_map_larger_than_the_default_budget_works(render):
    """shadow.resolution=4096 (16-bit: 192 MiB a cube) is inside its range, past the default
    75 MiB budget; 2048 at 32 bits (96 MiB) is the same case at a quarter of the cost."""
    from rawk.settings import Settings
    cube = 6 * 2048 * 2048 * 4
    assert Settings().shadow.cache_mb * 2**20 < cube
    scene = rawk.Scene.from_dict({**SCENE, "lights": [{**SCENE["lights"][0], "shadows": True}]})
    frame = render(scene, 8, 8, shadow__resolution=2048, shadow__bits=32, shadow__path="gs")
    assert frame.stats["shadow_cache_bytes"] == cube


# --------------------------------------------------------------------------- 8. framing


def _obj(path: Path, vertices, faces) -> str:
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in vertices)
                    + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in faces))
    return str(path)


def test_a_flat_model_in_the_view_plane_is_not_seen_edge_on(tmp_path, render):
    # A square in the plane x = 0: the default view direction (0, 0.5, 1) lies in it.
    quad = _obj(tmp_path / "q.obj", [(0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)], [(0, 1, 2, 3)])
    frame = render(rawk.Scene.for_model(quad), 32, 18)
    assert np.isfinite(frame.depth).mean() > 0.15


def test_one_outlier_vertex_does_not_decide_the_framing(tmp_path, render):
    box = primitive("box", extents=[1, 1, 1])
    verts = [tuple(v) for v in box.positions.tolist()] + [(0, 0, -5.1e9), (0.01, 0, -5.1e9)]
    faces = [tuple(f) for f in box.indices.tolist()] + [(0, len(verts) - 2, len(verts) - 1)]
    frame = render(rawk.Scene.for_model(_obj(tmp_path / "o.obj", verts, faces)), 32, 18)
    assert np.isfinite(frame.depth).mean() > 0.15


@pytest.mark.parametrize("junk", [b"", b"\x89PNG\r\n\x1a\n" + b"\x00" * 40, b"GIF89a" + b"\xff" * 100])
def test_a_corrupt_texture_is_always_the_same_clear_error(tmp_path, capsys, junk):
    (tmp_path / "t.png").write_bytes(junk)
    scene = write(tmp_path / "s.json", {**SCENE, "materials": {"m": {"texture": "t.png"}}})
    before = tree(tmp_path)
    failed(capsys, EXIT_SCENE, "render", scene, "-o", tmp_path / "x.png", *SMALL,
           contains="$.materials.m.texture: expected a readable image file, 't.png' failed")
    assert tree(tmp_path) == before


def _textured_glb(path: Path, corrupt) -> Path:
    """A textured box as GLB, its embedded PNG passed through ``corrupt``."""
    import trimesh
    from PIL import Image
    box = trimesh.creation.box()
    box.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(1).random((len(box.vertices), 2)),
                                               image=Image.new("RGB", (8, 8), (200, 10, 10)))
    data = bytearray(box.export(file_type="glb"))
    start = data.find(b"\x89PNG")
    end = data.find(b"IEND", start) + 8
    assert start > 0 and end > start
    data[start:end] = corrupt(bytes(data[start:end]))
    path.write_bytes(bytes(data))
    return path


def INTACT(png):
    return png


@pytest.mark.parametrize("corrupt", [
    INTACT,                                                             # renders textured
    lambda png: b"XXXXXXXX" + png[8:],                                  # no image signature
    lambda png: png[:33] + bytes(b ^ 0xFF for b in png[33:-12]) + png[-12:],   # garbled pixels
    lambda png: png[:40] + b"\x00" * (len(png) - 40),                    # truncated data
], ids=["intact", "signature", "garbled", "truncated"])
def test_a_corrupt_gltf_texture_is_always_the_same_clear_error(tmp_path, capsys, corrupt):
    """trimesh drops a glTF image it cannot decode with a log line only: rawk decodes each
    image the file holds first, so a broken one is one error, never an untextured render."""
    model = _textured_glb(tmp_path / "m.glb", corrupt)
    if corrupt is INTACT:
        scene = rawk.Scene.for_model(model)
        assert all(p.material.texture is not None for m in scene.meshes for p in m.parts)
        return
    before = tree(tmp_path)
    failed(capsys, EXIT_SCENE, "render", model, "-o", tmp_path / "x.png", *SMALL,
           contains="m.glb: its texture image 0 cannot be decoded")
    assert tree(tmp_path) == before


# --------------------------------------------------------------------------- 9. stderr


def test_warnings_are_not_printed_beside_the_error(tmp_path, capsys, monkeypatch):
    def noisy(path, root=None):
        np.float32(3e38) * np.float32(10)   # RuntimeWarning: overflow
        warnings.warn("something", UserWarning)
        raise rawk.SceneError(f"{path}: broken\nsecond line")
    monkeypatch.setattr(rawk.Scene, "load", staticmethod(noisy))
    line = failed(capsys, EXIT_SCENE, "render", tmp_path / "s.json", "-o", tmp_path / "x.png")
    assert line.endswith("broken\\nsecond line")


def test_on_success_library_warnings_only_with_debug(tmp_path, scene_file, capsys, monkeypatch):
    real = rawk.Scene.load

    def noisy(path, root=None):
        np.float32(3e38) * np.float32(10)
        return real(path, root=root)
    monkeypatch.setattr(rawk.Scene, "load", staticmethod(noisy))
    code, err = run(capsys, "render", scene_file, "-o", tmp_path / "x.png", *SMALL)
    assert code == 0 and err == []
    code, err = run(capsys, "--debug", "render", scene_file, "-o", tmp_path / "y.png", *SMALL)
    assert code == 0 and any("RuntimeWarning" in line for line in err)


def test_a_huge_unknown_key_is_shortened(tmp_path, capsys):
    scene = write(tmp_path / "s.json", {"rawk_scene": 1, "k" * 10_000_000: 1})
    line = failed(capsys, EXIT_SCENE, "render", scene, "-o", tmp_path / "x.png", contains="unknown key")
    assert len(line) < 500


# --------------------------------------------------------------------------- 10. --root


@pytest.fixture
def confined(tmp_path):
    root, outside = tmp_path / "root", tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    (outside / "secret.png").write_bytes(_png())
    (root / "link.png").symlink_to(outside / "secret.png")
    (root / "own.png").write_bytes(_png())
    return root, outside


def _png() -> bytes:
    import io
    from PIL import Image
    buf = io.BytesIO()
    Image.new("RGB", (2, 2), (200, 10, 10)).save(buf, format="PNG")
    return buf.getvalue()


@pytest.mark.parametrize("texture", ["../outside/secret.png", "../outside/none.png", "link.png",
                                     "{outside}/secret.png"])
def test_root_confines_what_a_scene_names(confined, tmp_path, capsys, texture):
    root, outside = confined
    texture = texture.replace("{outside}", str(outside))
    scene = write(root / "s.json", {**SCENE, "materials": {"m": {"texture": texture}}})
    before = tree(tmp_path)
    line = failed(capsys, EXIT_SCENE, "render", scene, "-o", tmp_path / "x.png", "--root", root, *SMALL,
                  contains="expected a path inside the root folder")
    assert "no file" not in line and "none.png" not in line.split("root folder")[1]
    assert tree(tmp_path) == before
    # Without --root the same scene may read what it names (the secret texture: it renders).
    if "secret" in texture or texture == "link.png":
        assert main(["render", scene, "-o", str(tmp_path / "x.png"), *SMALL]) == 0


def test_root_allows_what_is_inside_and_confines_batch_jobs(confined, tmp_path, capsys):
    root, outside = confined
    write(root / "s.json", {**SCENE, "materials": {"m": {"texture": "own.png"}}})
    assert main(["render", str(root / "s.json"), "-o", str(tmp_path / "x.png"), "--root", str(root), *SMALL]) == 0
    write(outside / "o.json", SCENE)
    jobs = write(root / "jobs.jsonl", json.dumps({"scene": "../outside/o.json", "out": "a.png"}) + "\n"
                 + json.dumps({"scene": {**SCENE, "materials": {"m": {"texture": "link.png"}}}, "out": "b.png"}))
    capsys.readouterr()
    before = tree(tmp_path)
    code, err = run(capsys, "batch", jobs, "--out", tmp_path / "out", "--root", root, *SMALL)
    assert code == EXIT_SCENE and len(err) == 2 and all("inside the root folder" in e for e in err[1:] + err[:1]), err
    assert tree(tmp_path) == before
    with pytest.raises(rawk.SceneError, match="inside the root folder"):
        rawk.Scene.load(outside / "o.json", root=root)


# --------------------------------------------------------------------------- 11. OBJ files


def _polygon(path: Path, n: int) -> Path:
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    path.write_text("".join(f"v {math.cos(a):.6f} {math.sin(a):.6f} 0\n" for a in t)
                    + "f " + " ".join(map(str, range(1, n + 1))) + "\n")
    return path


def test_an_obj_polygon_of_100000_vertices_is_refused_and_a_small_one_renders(tmp_path, capsys):
    before = tree(tmp_path)
    big = _polygon(tmp_path / "big.obj", 100_000)
    failed(capsys, EXIT_SCENE, "render", big, "-o", tmp_path / "x.png", *SMALL,
           contains="a polygon of more than 4,096 vertices")
    assert tree(tmp_path) == {**before, "big.obj": (stat.S_IFREG, big.read_bytes())}
    code, err = run(capsys, "render", _polygon(tmp_path / "small.obj", 100), "-o", tmp_path / "x.png", *SMALL)
    assert (code, err) == (0, [])


@pytest.mark.parametrize("model", ["nan", "number_formats"])
def test_obj_number_oddities_render_or_give_one_line(tmp_path, capsys, model):
    if model == "nan":
        path = _obj(tmp_path / "n.obj", [(0, 0, 0), (1, 0, 0), ("nan", 1, 0), (0, 1, 0), (1, 1, "inf")],
                    [(0, 1, 3), (1, 2, 3), (1, 4, 3)])
    else:
        found = [p for p in ("/usr/share/assimp-testmodels/OBJ/number_formats.obj",
                             "/usr/share/assimp/models/OBJ/number_formats.obj") if os.path.exists(p)]
        if not found:
            pytest.skip("assimp-testmodels is not installed")
        path = found[0]
    code, err = run(capsys, "render", path, "-o", tmp_path / "x.png", *SMALL)
    assert (code == 0 and err == []) or (code == EXIT_SCENE and len(err) == 1
                                         and err[0].startswith("rawk: error: ")), err
