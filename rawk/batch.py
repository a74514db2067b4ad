"""Batch rendering: many frames from JSON-lines jobs, in this process, in local worker
processes or on Ray actors, skipping the frames a manifest says are finished.

A job is one frame, one JSON object a line (blank lines are ignored)::

    {"scene": "scene.json" | {...inline scene...}, "out": "f0001.png", "hdr": "f0001.npy",
     "depth": "f0001d.npy", "camera": {"position": [...], ...}, "settings": {"aa": "none"},
     "width": 320, "height": 240}

- ``scene``: a scene file, relative to the jobs file (to ``base_dir`` for in-memory jobs),
  or an inline scene object (its mesh and texture paths relative to the same folder).
- ``out`` (.png colour), ``hdr`` (.npy or .exr), ``depth`` (.npy, .exr, or .png: uint16
  millimetres, 0 where nothing was hit or past 65.535 m), ``normal`` and ``albedo`` (.npy or
  .exr), ``instance`` and ``semantic`` (.npy int32, or .png: the int16 bits, 65535 = -1):
  at least one, relative to the output folder and inside it; no two jobs may write the same
  file. Only the outputs a job names are rendered and read back.
- ``camera``: fields replacing those of the scene's camera (or of its auto-framed one), as
  a scene file's camera takes them: ``K`` and ``cam_to_world`` (with ``convention``)
  replace the placement and the projection; ``"projection": "orthographic"`` with
  ``view_height``.
- ``settings``: dotted-key overrides over the batch's settings (which are over the scene
  file's ``"settings"`` as usual: scene settings sit under every explicit choice).
- ``width``/``height``: the frame size, else the batch's defaults.

Each finished frame appends a line to ``DIR/manifest.jsonl`` (its files, the camera: K,
cam_to_world and world_to_cam in OpenCV and OpenGL axes, near, far, size, projection; the
instance and label tables; the EGL device and how it was chosen); a re-run skips a job whose
entry has the same key (a hash of the job line, the scene file's bytes and the effective
settings) and whose files all exist.
"""
from __future__ import annotations

import json
import math
import os
import time
import warnings
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .batch_jobs import (JOB_KEYS, MANIFEST, MAX_JOB_LINE_BYTES, MAX_JOBS_FILE_BYTES, MAX_SIZE,  # noqa: F401
                         OUTPUTS, Job, canonical, load_scene, located, read_jobs)
from .devices import Choice, egl_device_for
from .errors import ContextError, RawkError, RawkWarning
from .outputs import DEPTH_PNG_SCALE, encode, for_file
from .paths import OutputPlan, file_digest, read_regular, remove_stale_temporaries, show, write_real
from .renderer import OUTPUTS as FRAME_OUTPUTS, Frame, Renderer
from .scene import Camera, Scene, camera_from_spec
from .settings import Settings

# rawk batch is split by job: reading the jobs (batch_jobs), local worker processes
# (batch_workers) and Ray actors (batch_ray); this module renders frames (Session, in this
# process) and keeps the manifest. The jobs' names are rawk.batch's as well.
__all__ = ["MANIFEST", "FrameResult", "Job", "read_jobs", "render_many"]

# A frame whose worker died this often fails the batch: the frame itself may be the killer.
MAX_ATTEMPTS = 3
# A local worker that sends no heartbeat for this long is stopped or hung: it is killed and
# its frames go to the other workers. Heartbeats come every WORKER_TIMEOUT / 10 s or faster.
WORKER_TIMEOUT = 60.0


@dataclass
class FrameResult:
    """What became of one job: its files (absolute), or the frame when nothing is written."""
    index: int
    where: str
    outputs: dict[str, Path]
    skipped: bool               # finished by an earlier run (the manifest says so)
    key: str
    renderer: str               # GL_RENDERER of the worker that rendered it
    device: int                 # its EGL device index
    worker: str
    stats: dict[str, Any]       # Frame.stats plus "ms", the worker's wall time for the job
    frame: Frame | None = None  # only when render_many has no output folder
    egl_device: dict[str, Any] = field(default_factory=dict)   # devices.Choice.as_dict()
    meta: dict[str, Any] = field(default_factory=dict)   # Frame.meta: camera, instance/label tables
    sums: dict[str, tuple[int, str]] = field(default_factory=dict)   # rel path -> (size, sha256)


def _camera(scene: Scene, overrides: Mapping[str, Any], width: int, height: int) -> Camera | None:
    """The scene's camera (or its auto-framed one) with the job's fields replaced; None
    without overrides, which leaves the choice to the Renderer as in ``render``."""
    if not overrides:
        return None
    base = scene.camera or scene.frame_camera(aspect=width / height)
    return camera_from_spec(overrides, base)


# --------------------------------------------------------------------------- one worker


class Session:
    """One Renderer and the scenes it has loaded: what every back end's worker runs.

    A scene is loaded once and never changed (cameras and settings are applied per frame),
    so the same Geometry objects come back and their GPU buffers stay. Frames go through
    ``Renderer.submit``/``result``: submit frame i+1 before finishing frame i and frame i+1
    renders while frame i is read back and written.
    """

    def __init__(self, out_dir: Path | None, gpu: int | None, worker: str) -> None:
        # ``gpu``: a CUDA index, matched to its EGL device (devices.egl_device_for).
        self.choice: Choice = egl_device_for(gpu)
        self.renderer = Renderer(gpu=self.choice.index)
        self.out_dir, self.device, self.worker = out_dir, self.choice.index or 0, worker
        self.gl_renderer = self.renderer.ctx.info["GL_RENDERER"]
        self.scenes: dict[str, Scene] = {}
        self.settings: dict[str, Settings] = {}
        self.pending: deque[tuple[Job, float]] = deque()

    def submit(self, job: Job) -> None:
        t0 = time.perf_counter()
        try:
            scene = self.scenes.get(job.scene_key)
            if scene is None:
                scene = self.scenes[job.scene_key] = load_scene(job.scene, job.base_dir, job.root)
            key = canonical(job.settings)
            if key not in self.settings:
                self.settings[key] = Settings(**job.settings)
            r = self.renderer
            r.settings = self.settings[key]
            r.resize(job.width, job.height)
            # Into files, only the job's outputs are read back; in memory, the whole frame.
            wanted = [OUTPUTS[k][0] for k in job.outputs] if self.out_dir is not None else FRAME_OUTPUTS
            r.submit(scene, _camera(scene, job.camera, job.width, job.height), outputs=wanted)
        except RawkError as e:
            raise located(e, job.where) from None
        self.pending.append((job, t0))

    def finish(self) -> FrameResult:
        job, t0 = self.pending.popleft()
        try:
            frame = self.renderer.result()
            outputs, sums = {}, {}
            if self.out_dir is not None:
                outputs = {k: self.out_dir / rel for k, rel in job.outputs.items()}
                # To the paths checked when the jobs were read: a symbolic link put in since
                # fails the write rather than leading it out of the output folder.
                real = write_real({
                    job.files[k]: encode(path, for_file(OUTPUTS[k][0], path,
                                                        getattr(frame, OUTPUTS[k][0])))
                    for k, path in outputs.items()})
                sums = {job.outputs[k]: real[job.files[k]] for k in job.outputs}
        except (RawkError, OSError) as e:
            raise located(e, job.where) from None
        stats = {**frame.stats, "ms": (time.perf_counter() - t0) * 1e3}
        return FrameResult(job.index, job.where, outputs, False, job.key, self.gl_renderer,
                           self.device, self.worker, stats,
                           frame if self.out_dir is None else None, self.choice.as_dict(),
                           frame.meta, sums)

    def render(self, job: Job) -> FrameResult:
        self.submit(job)
        return self.finish()

    def close(self) -> None:
        self.renderer.close()


# --------------------------------------------------------------------------- back ends


def _in_process(jobs: list[Job], out_dir: Path | None, gpu: int | None) -> Iterator[FrameResult]:
    if not jobs:
        return
    session = Session(out_dir, gpu, f"pid {os.getpid()}")
    try:
        for job in jobs:
            session.submit(job)
            if len(session.pending) > 1:   # one frame in flight
                yield session.finish()
        while session.pending:
            yield session.finish()
    finally:
        session.close()


# --------------------------------------------------------------------------- manifest


class _Manifest:
    """``DIR/manifest.jsonl``: a line per finished frame, appended only by the parent, each
    in one write() after the frame's files are in place; a crash leaves at most a torn
    last line. A line that cannot be read is reported (a warning with its number) and
    skipped. The last entry naming a file says what it holds: its size and SHA-256, which a
    re-run checks, so a file changed since is rendered again."""

    def __init__(self, out_dir: Path, real: str | None = None) -> None:
        self.out_dir, self.path = out_dir, out_dir / MANIFEST
        self.real = real or os.path.realpath(self.path)
        self.latest: dict[str, dict[str, Any]] = {}   # output path -> entry
        try:
            raw = read_regular(self.real, "manifest", MAX_JOBS_FILE_BYTES * 4)
        except RawkError:
            if os.path.lexists(self.real):
                raise
            raw = b""
        lines = raw.split(b"\n")
        bad = []
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            try:
                entry = json.loads(line.decode("utf-8"))
                outputs = entry["outputs"]
                if not isinstance(entry.get("key"), str) or not isinstance(outputs, dict) \
                        or not all(isinstance(r, str) for r in outputs.values()):
                    raise TypeError
                self.latest.update((rel, entry) for rel in outputs.values())
            except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
                bad.append(n)
        if bad:
            more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
            many = len(bad) > 1
            warnings.warn(f"{show(self.path)}: line{'s' * many} {', '.join(map(str, bad[:5]))}"
                          f"{more} could not be read and {'were' if many else 'was'} ignored "
                          "(the frames they recorded are rendered again)", RawkWarning)
        self.torn = bool(raw) and not raw.endswith(b"\n")
        self._file = None

    def finished(self, job: Job) -> dict[str, Any] | None:
        """The entry of the run that wrote this job's files, if they still hold what it wrote
        (size and SHA-256; entries from before sizes were recorded: the file exists)."""
        entries = [self.latest.get(rel) for rel in job.outputs.values()]
        for entry, (key, rel) in zip(entries, job.outputs.items()):
            if entry is None or entry.get("key") != job.key:
                return None
            want = (entry.get("files") or {}).get(rel)
            real = job.files.get(key) or str(self.out_dir / rel)
            if want is None:
                if not os.path.isfile(real):
                    return None
            elif not isinstance(want, dict) or file_digest(real) != (want.get("size"),
                                                                     want.get("sha256")):
                return None
        return entries[0]

    def record(self, result: FrameResult, job: Job) -> None:
        if self._file is None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.real, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW
                         | os.O_CLOEXEC, 0o666)
            self._file = os.fdopen(fd, "ab", buffering=0)
            if self.torn:   # end the torn line so the next entry starts a line of its own
                self._file.write(b"\n")
        entry = {"key": job.key, "job": job.where, "outputs": job.outputs,
                 "files": {rel: {"size": size, "sha256": digest}
                           for rel, (size, digest) in result.sums.items()},
                 "renderer": result.renderer, "device": result.device,
                 "egl_device": result.egl_device, "worker": result.worker,
                 **result.meta, "depth_png_scale": DEPTH_PNG_SCALE,
                 "ms": round(result.stats["ms"], 3),
                 "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        self._file.write((json.dumps(entry) + "\n").encode())
        self.latest.update((rel, entry) for rel in job.outputs.values())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()


# --------------------------------------------------------------------------- API


def render_many(jobs: str | Path | Iterable[Mapping | Job], out_dir: str | Path | None, *,
                workers: int | None = None, gpus: Sequence[int] | None = None,
                ray: bool | str | None = None, width: int = 1280, height: int = 720,
                settings: Settings | Mapping[str, Any] | None = None,
                base_dir: str | Path | None = None, progress: bool = False,
                root: str | Path | None = None,
                worker_timeout: float | None = None) -> Iterator[FrameResult]:
    """Render every job; yields a FrameResult per frame (skipped ones first, then rendered
    ones as they finish). Every job is validated before this returns (see
    :func:`read_jobs`); rendering starts when the iterator is first advanced.

    ``jobs``: a jobs file, a list of job dicts or of :func:`read_jobs`' Jobs. ``out_dir``:
    where outputs and the manifest go; None writes nothing and puts each Frame in its
    result (jobs then name no outputs). ``workers``: processes (Ray actors with ``ray``;
    default 1, one per entry of ``gpus``, or on Ray one per GPU, else per CPU). ``gpus``:
    CUDA device indices (this process's numbering), each matched to its EGL device by
    :func:`rawk.devices.egl_device_for` (EGL device indices where no EGL device reports a
    CUDA one), worker i on ``gpus[i % len(gpus)]``. ``ray``: True to use the Ray
    connection already made (or start a local one), or a cluster address. ``root``: every
    file a job or its scene names must resolve (symlinks followed) inside this folder.
    ``worker_timeout``: seconds without a heartbeat after which a local worker is killed
    and its frames re-dealt (default WORKER_TIMEOUT)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise RawkError(f"workers: expected a positive integer, got {workers!r}")
    if gpus is not None:
        gpus = list(gpus)
        if not gpus or any(isinstance(g, bool) or not isinstance(g, int) or g < 0 for g in gpus):
            raise ContextError(f"gpus: expected device indices >= 0, got {gpus!r}")
        if ray:
            raise RawkError("gpus: Ray assigns GPUs to its actors; leave gpus out with ray")
    out = None if out_dir is None else Path(out_dir)
    if not isinstance(jobs, (str, Path)):
        jobs = list(jobs)
    if isinstance(jobs, (str, Path)) or not all(isinstance(j, Job) for j in jobs):
        jobs = read_jobs(jobs, width=width, height=height, settings=settings, base_dir=base_dir,
                         outputs=False if out is None else out, root=root)
    timeout = WORKER_TIMEOUT if worker_timeout is None else worker_timeout
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) \
            or not 0 < timeout < math.inf:
        raise RawkError(f"worker_timeout: expected a positive number of seconds, got {timeout!r}")
    manifest = None
    done = {}
    if out is not None:
        manifest = _Manifest(out, OutputPlan(out).add(MANIFEST, MANIFEST))
        # Temporaries of writers that were killed: nothing else would ever remove them.
        remove_stale_temporaries({os.path.dirname(f) for j in jobs for f in j.files.values()})
        done = {j.index: entry for j in jobs if (entry := manifest.finished(j)) is not None}
    todo = [j for j in jobs if j.index not in done]
    count = workers or (len(gpus) if gpus else 1)
    if ray:
        from .batch_ray import ray_actors     # these modules build on this one's Session
        backend = ray_actors(todo, out, workers, ray)
    elif count > 1:
        from .batch_workers import local_workers
        backend = local_workers(todo, out, count, gpus, timeout)
    else:
        backend = _in_process(todo, out, gpus[0] if gpus else None)
    return _results(jobs, done, todo, backend, manifest, progress)


def _results(jobs: list[Job], done: dict[int, dict], todo: list[Job],
             backend: Iterator[FrameResult], manifest: _Manifest | None,
             progress: bool) -> Iterator[FrameResult]:
    for job in jobs:
        if (entry := done.get(job.index)) is not None:
            outputs = {k: manifest.out_dir / rel for k, rel in job.outputs.items()}
            yield FrameResult(job.index, job.where, outputs, True, job.key, entry.get("renderer"),
                              entry.get("device"), entry.get("worker"), {})
    by_index = {j.index: j for j in todo}
    bar = tqdm(total=len(todo), unit="frame", disable=not progress,
               desc=f"rawk batch ({len(done)} skipped)" if done else "rawk batch")
    finished = False
    try:
        for result in backend:
            if manifest is not None:
                manifest.record(result, by_index[result.index])
            bar.update()
            yield result
        finished = True
    finally:
        bar.leave = finished   # a failed batch leaves its error line, not a bar above it
        bar.close()
        backend.close()
        if manifest is not None:
            manifest.close()
