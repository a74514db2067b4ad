"""rawk batch: one process, local workers and Ray render the same bits; dead workers lose
nothing; the manifest skips finished frames; invalid jobs stop everything before it starts."""
from __future__ import annotations

import io
import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest

import rawk
import rawk.batch
from rawk.batch import MANIFEST, read_jobs, render_many
from rawk.cli import EXIT_SETTINGS, main

W, H, N = 32, 24, 40

SCENE = {
    **json.loads((Path(__file__).resolve().parent.parent / "examples" / "orbit_scene.json").read_text()),
    # A fixed shadow path: `auto` is measured per process and could differ between workers.
    "settings": {"shadow.path": "gs", "shadow.resolution": 64},
}


def orbit_jobs() -> list[dict]:
    """The camera orbits the sphere; every tenth frame from 3 and 7 overrides settings."""
    jobs = []
    for i in range(N):
        a = 2 * math.pi * i / N
        job = {"scene": SCENE, "out": f"f{i:04d}.png", "hdr": f"h{i:04d}.npy",
               "depth": f"d{i:04d}.npy", "camera": {"position": [5 * math.sin(a), 2, 5 * math.cos(a)]}}
        if i % 10 == 3:
            job["settings"] = {"specular": "rgb"}
        if i % 10 == 7:
            job["settings"] = {"aa": "none", "bloom": {"strength": 0}}
        jobs.append(job)
    return jobs


def write_jobs(path, jobs) -> str:
    path.write_text("".join(json.dumps(j) + "\n" for j in jobs))
    return str(path)


def files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != MANIFEST}


def manifest(folder) -> list[dict]:
    return [json.loads(line) for line in (folder / MANIFEST).read_text().splitlines()]


def assert_complete(folder, reference):
    """Every frame's files, bit for bit as the reference, and each frame once in the manifest."""
    assert files(folder) == reference
    entries = manifest(folder)
    assert len(entries) == N and len({e["key"] for e in entries}) == N
    assert {e["outputs"]["out"] for e in entries} == {f"f{i:04d}.png" for i in range(N)}


@pytest.fixture(scope="module")
def jobs_file(tmp_path_factory):
    return write_jobs(tmp_path_factory.mktemp("jobs") / "jobs.jsonl", orbit_jobs())


@pytest.fixture(scope="module")
def reference(jobs_file, tmp_path_factory):
    """The frames of one process, one Renderer."""
    out = tmp_path_factory.mktemp("one")
    results = list(render_many(jobs_file, out, width=W, height=H))
    assert [r.index for r in results] == list(range(N)) and not any(r.skipped for r in results)
    ref = files(out)
    assert len(ref) == 3 * N
    assert len({ref[f"f{i:04d}.png"] for i in range(N)}) == N   # the camera really moves
    return ref


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'rawk-render[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.parametrize("settings", [{}, {"aa": "none", "bloom.strength": 0.0}])
def test_only_the_outputs_asked_for_are_read_back(gl_ctx, settings):
    # The second settings put display inside resolve, which then skips the hdr write when
    # the caller does not keep hdr: the colour must not change.
    scene = rawk.Scene.from_dict(SCENE)
    with rawk.Renderer(W, H, ctx=gl_ctx, settings=rawk.Settings(**settings)) as r:
        full = r.render(scene)
        assert ("resolve+display" in full.stats["stages"]) == bool(settings)
        part = r.render(scene, outputs=("color", "depth"))
        r.submit(scene, outputs=["hdr"])
        queued = r.result()
        with pytest.raises(rawk.SettingsError, match="unknown 'normals'.*color, hdr, depth, normal"):
            r.render(scene, outputs=("color", "normals"))
    assert part.hdr is None and queued.color is None and queued.depth is None
    assert np.array_equal(part.color, full.color) and np.array_equal(part.depth, full.depth)
    assert np.array_equal(queued.hdr, full.hdr) and queued.hdr.dtype == np.float32


def test_submit_result_equals_render(gl_ctx):
    scene = rawk.Scene.from_dict(SCENE)
    with rawk.Renderer(W, H, ctx=gl_ctx) as r:
        expected = [r.render(scene, rawk.Camera(position=(x, 2, 4), target=(0, 0.5, 0)))
                    for x in (-1, 0, 1)]
        for x in (-1, 0, 1):   # three in flight, then taken oldest first
            r.submit(scene, rawk.Camera(position=(x, 2, 4), target=(0, 0.5, 0)))
        for want in expected:
            got = r.result()
            for name in ("color", "hdr", "depth"):
                assert np.array_equal(getattr(got, name), getattr(want, name))
        with pytest.raises(rawk.ContextError, match="no submitted frame"):
            r.result()


def test_two_local_workers_render_the_same_bits(jobs_file, reference, tmp_path, capsys):
    assert main(["batch", jobs_file, "--out", str(tmp_path), "--workers", "2",
                 "--width", str(W), "--height", str(H)]) == 0
    assert "40 frames rendered" in capsys.readouterr().out
    assert_complete(tmp_path, reference)
    assert len({e["worker"] for e in manifest(tmp_path)}) == 2


def test_ray_actors_render_the_same_bits(ray_cluster, jobs_file, reference, tmp_path):
    results = list(render_many(jobs_file, tmp_path, ray=True, width=W, height=H))
    assert sorted(r.index for r in results) == list(range(N))
    assert_complete(tmp_path, reference)
    assert all(e["worker"].startswith("ray actor") and e["device"] == 0
               for e in manifest(tmp_path))


def _kill_first_worker(results) -> tuple[list, str]:
    """Consume the results, SIGKILLing the worker of the first one (it holds more frames)."""
    seen, killed = [], None
    for r in results:
        seen.append(r)
        if killed is None:
            killed = r.worker
            os.kill(int(killed.rsplit(" ", 1)[1]), signal.SIGKILL)
    return seen, killed


def test_killed_local_worker_loses_and_repeats_nothing(jobs_file, reference, tmp_path):
    results, killed = _kill_first_worker(render_many(jobs_file, tmp_path, workers=2, width=W, height=H))
    assert sorted(r.index for r in results) == list(range(N))
    assert_complete(tmp_path, reference)
    workers = {e["worker"] for e in manifest(tmp_path)}
    # The killed worker may have sent all it held before it died; then no replacement is
    # needed and the survivor finishes. Either way nothing is lost or repeated (above).
    assert killed in workers and len(workers) >= 2


def test_killed_ray_actor_is_restarted(ray_cluster, jobs_file, reference, tmp_path):
    results, killed = _kill_first_worker(render_many(jobs_file, tmp_path, ray=True, workers=2,
                                                     width=W, height=H))
    assert sorted(r.index for r in results) == list(range(N))
    assert_complete(tmp_path, reference)
    assert len({e["worker"] for e in manifest(tmp_path)} - {killed}) >= 2   # Ray restarted it


def test_rerun_skips_finished_frames_and_redoes_missing_files(tmp_path, reference):
    jobs, out = write_jobs(tmp_path / "jobs.jsonl", orbit_jobs()), tmp_path / "out"
    list(render_many(jobs, out, width=W, height=H))
    again = list(render_many(jobs, out, width=W, height=H))
    assert all(r.skipped for r in again) and len(again) == N and len(manifest(out)) == N
    (out / "f0005.png").unlink()
    redone = [r for r in render_many(jobs, out, width=W, height=H) if not r.skipped]
    assert [r.index for r in redone] == [5] and len(manifest(out)) == N + 1
    # A different effective setting is a different frame, so it renders again.
    changed = [r.index for r in render_many(jobs, out, width=W, height=H, settings={"tonemap": "linear"})
               if not r.skipped]
    assert changed == list(range(N))
    list(render_many(jobs, out, width=W, height=H))   # back to the original files
    assert files(out) == reference


def test_invalid_lines_are_listed_and_nothing_renders(tmp_path, capsys, monkeypatch):
    bad_scene = tmp_path / "bad.json"
    bad_scene.write_text(json.dumps({**SCENE, "lights": [{"type": "point", "position": [0, 1, 0],
                                                          "radius": -1}]}))
    good = {"scene": SCENE, "out": "a.png"}
    lines = [json.dumps(good),
             json.dumps({**good, "out": "b.png", "settings": {"speculr": "rgb"}}),
             "",
             json.dumps({**good, "out": "c.png", "camera": {"fov_y": 200}}),
             '{"scene": "bad.json", "out": "d.png"',
             json.dumps({"scene": "bad.json", "out": "e.png"}),
             json.dumps({"scene": "bad.json", "out": "f.png"}),    # the same scene: reported once
             json.dumps({**good, "hdr": "a.npy"}),                 # a.png again
             json.dumps({**good, "out": "../g.png"}),
             json.dumps({**good, "out": "h.jpg", "camera": {"zoom": 2}, "widht": 3})]
    jobs = tmp_path / "jobs.jsonl"
    jobs.write_text("\n".join(lines) + "\n")
    monkeypatch.setattr("rawk.batch.Renderer", lambda *a, **k: pytest.fail("something rendered"))
    out = tmp_path / "out"
    assert main(["batch", str(jobs), "--out", str(out)]) == EXIT_SETTINGS   # the first error's
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("rawk: error: ") and len(err) == 7
    expected = [(2, "unknown setting 'speculr'; did you mean 'specular'"),
                (4, "camera.fov_y: expected a number in (0, 180)"),
                (5, "invalid JSON"),
                (6, "$.lights[0].radius: expected a finite number > 0"),
                (8, "out: a.png is also written by"),
                (9, "expected a path inside the output folder"),
                (10, "unknown key 'widht' (did you mean 'width'?)")]
    for line, (n, what) in zip(err, expected):
        assert f"jobs.jsonl:{n}: " in line and what in line, line
    assert not out.exists()


def test_in_memory_jobs_return_frames(reference, monkeypatch):
    jobs = [{k: v for k, v in job.items() if k not in ("out", "hdr", "depth")}
            for job in orbit_jobs()[:4]]
    loads = []
    load = rawk.batch_jobs.load_scene
    counted = lambda *a: loads.append(a) or load(*a)
    monkeypatch.setattr(rawk.batch_jobs, "load_scene", counted)   # reading the jobs
    monkeypatch.setattr(rawk.batch, "load_scene", counted)        # the worker's Session
    results = list(render_many(jobs, None, width=W, height=H))
    assert len(loads) == 2   # once to validate, once by the worker: not per frame
    for i, r in enumerate(results):
        assert r.index == i and r.outputs == {} and r.stats["stages"]
        assert np.array_equal(np.load(io.BytesIO(reference[f"h{i:04d}.npy"])), r.frame.hdr)
        assert np.array_equal(np.load(io.BytesIO(reference[f"d{i:04d}.npy"])), r.frame.depth)
    with pytest.raises(rawk.SettingsError, match=r"^jobs\[1\]: settings: setting 'aa'"):
        read_jobs([jobs[0], {**jobs[1], "settings": {"aa": "msaa"}}], outputs=False)
