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

import difflib
import functools
import gc
import hashlib
import json
import math
import multiprocessing
import os
import queue as queue_module
import re
import threading
import time
import warnings
from collections import Counter, deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path, PurePosixPath
from typing import Any, NoReturn

from tqdm import tqdm

from .errors import ContextError, RawkError, RawkWarning, SceneError, SettingsError, install_hint
from .devices import Choice, egl_device_for
from .outputs import DEPTH_PNG_SCALE, FILE_TYPES, encode, for_file
from .paths import (OutputPlan, check_text, confined, file_digest, open_regular, read_regular,
                    remove_stale_temporaries, show, write_real)
from .renderer import OUTPUTS as FRAME_OUTPUTS, Frame, Renderer
from .scene import CAMERA_KEYS, MAX_JSON_VALUES, Camera, FieldError, Scene, camera_from_spec
from .scene.loader import JsonObject as _JsonObject, MAX_SCENE_FILE_BYTES as _MAX_SCENE_FILE_BYTES
from .settings import Settings, validate_overrides

__all__ = ["MANIFEST", "FrameResult", "Job", "read_jobs", "render_many"]

MANIFEST = "manifest.jsonl"
# Output key -> the Frame array it holds and the file types that can hold it: "out" is the
# colour, every other key is the Frame output of its name.
OUTPUTS = {("out" if name == "color" else name): (name, FILE_TYPES[name]) for name in FILE_TYPES}
_RELATIVE = "relative to the output folder (`--out`)"
# Each key of a job line and what it means (docs/scene-format.md is generated from this).
JOB_KEYS = {
    "scene": "A scene file, relative to the jobs file, or an inline scene object (its mesh "
             "and texture paths relative to the jobs file's folder).",
    "out": f"PNG file for the display colour, {_RELATIVE}.",
    "hdr": f"File for the linear HDR radiance (H × W × 3 float32), {_RELATIVE}.",
    "depth": f"File for the linear view depth (H × W float32, inf where nothing is hit; as .png "
             f"uint16 millimetres, 0 where nothing is hit or past 65.535 m), {_RELATIVE}.",
    "normal": f"File for the world-space unit normals (H × W × 3 float32, zeros where nothing "
              f"is hit), {_RELATIVE}.",
    "albedo": f"File for the linear base colour (H × W × 3 float32, zeros where nothing is "
              f"hit), {_RELATIVE}.",
    "instance": f"File for the mesh ids (H × W int32, −1 where nothing is hit; as .png the "
                f"16-bit pattern of int16), {_RELATIVE}.",
    "semantic": f"File for the label numbers (H × W int32: 0 no label, −1 nothing hit; the "
                f"table is in the manifest), {_RELATIVE}.",
    "camera": "Camera keys replacing those of the scene's camera (or of the framed one).",
    "settings": "Setting overrides over the batch's (`--preset`, `--set`), which are over the "
                "scene file's `settings`.",
    "width": "Frame width in pixels.",
    "height": "Frame height in pixels.",
}
# A frame whose worker died this often fails the batch: the frame itself may be the killer.
MAX_ATTEMPTS = 3
_MAX_LISTED = 20   # invalid lines listed in one error
# A job's width and height: larger is refused when the jobs are read, not when the frame is
# reached (GPUs' GL_MAX_VIEWPORT_DIMS is at most 32768).
MAX_SIZE = 32768
# Jobs files are read a line at a time: 100,000 lines of a few hundred bytes are ~30 MiB.
# A line's parsed objects take some 20 times its bytes; an inline scene is small (its meshes
# are files), so a line of more is junk.
MAX_JOBS_FILE_BYTES = 512 * 2**20
MAX_JOB_LINE_BYTES = 16 * 2**20
# A local worker that sends no heartbeat for this long is stopped or hung: it is killed and
# its frames go to the other workers. Heartbeats come every WORKER_TIMEOUT / 10 s or faster.
WORKER_TIMEOUT = 60.0


@dataclass(frozen=True)
class Job:
    """One validated frame: everything a worker needs to render and write it."""
    index: int
    where: str                  # "jobs.jsonl:3" or "jobs[2]", how messages name the job
    scene: str | dict           # absolute scene-file path, or an inline scene
    scene_key: str              # shared by the jobs of one scene: its path or its hash
    base_dir: str               # an inline scene's mesh and texture paths start here
    outputs: dict[str, str]     # "out" / "hdr" / "depth" -> path relative to the output folder
    camera: dict[str, Any]      # camera field overrides
    settings: dict[str, Any]    # explicit settings: the batch's, then the line's
    width: int
    height: int
    # What ``key`` hashes: the line (with its size) and the canonical scene-file digest and
    # effective settings, hashed when first asked for (100,000 lines are read faster).
    line: dict[str, Any] = field(repr=False, compare=False)
    key_tail: str = field(repr=False, compare=False)
    files: dict[str, str] = field(default_factory=dict)   # output key -> its real path
    root: str | None = None     # the folder every file the scene names must be in

    @functools.cached_property
    def key(self) -> str:
        """Hash of the line, the scene file and the effective settings (the manifest's key)."""
        return hashlib.sha256((_canonical(self.line) + self.key_tail).encode()).hexdigest()[:32]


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


# --------------------------------------------------------------------------- reading jobs


def _kind(e: Exception) -> type[RawkError]:
    """The public error type of ``e`` (the CLI's exit code follows it)."""
    return next((t for t in (SceneError, SettingsError, ContextError) if isinstance(e, t)),
                RawkError)


def _located(e: Exception, where: str) -> RawkError:
    """``e`` as its public error type, its message prefixed with the job's location."""
    return _kind(e)(f"{where}: {e}")


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"),
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def _digest(*parts: Any) -> str:
    return hashlib.sha256("\n".join(map(_canonical, parts)).encode()).hexdigest()[:32]


def _load_scene(spec: str | dict, base_dir: str, root: str | Path | None = None) -> Scene:
    if isinstance(spec, str):
        return Scene.load(spec, root=root)
    return Scene.from_dict(spec, base_dir=base_dir, source="scene", root=root)


def _camera(scene: Scene, overrides: Mapping[str, Any], width: int, height: int) -> Camera | None:
    """The scene's camera (or its auto-framed one) with the job's fields replaced; None
    without overrides, which leaves the choice to the Renderer as in ``render``."""
    if not overrides:
        return None
    base = scene.camera or scene.frame_camera(aspect=width / height)
    return camera_from_spec(overrides, base)


def _fail(what: str) -> NoReturn:
    raise SceneError(what)


class _Reader:
    """Validates job entries, loading each distinct scene once; collects every error."""

    def __init__(self, settings: Settings, width: int, height: int, base_dir: Path,
                 out_dir: Path | None, root: str | Path | None = None) -> None:
        self.settings, self.width, self.height = settings, width, height
        self.base_dir, self.want_outputs, self.root = base_dir, out_dir is not None, root
        self.base_str = str(base_dir)
        self.scenes: dict[str, tuple[Scene | None, str]] = {}   # key -> (scene, file digest)
        self.plan = None if out_dir is None else OutputPlan(out_dir)
        if self.plan is not None:   # the manifest is no job's to write, nor a folder of one
            self.manifest = self.plan.add(MANIFEST, f"the batch's {MANIFEST}")
        self.errors: list[RawkError] = []
        self.error_count = 0
        # Per distinct settings object of a line: (validated overrides, Settings); per
        # (settings, scene): the effective settings. 100,000 lines share a handful.
        self._settings: dict[str, tuple[dict, Settings, dict]] = {}
        self._effective: dict[tuple[str, str], str] = {}
        self._framed: dict[tuple[str, int, int], Camera] = {}
        self._scene_paths: dict[str, str] = {}   # as the line names it -> resolved

    def add(self, index: int, where: str, data: Any) -> Job | None:
        try:
            return self.job(index, where, data)
        except (RawkError, OSError) as e:
            self.error(_located(e, where))
            return None

    def error(self, e: RawkError) -> None:
        """Keep the first errors to list (a million junk lines would not fit), count all."""
        self.error_count += 1
        if len(self.errors) < _MAX_LISTED:
            self.errors.append(e)

    def job(self, index: int, where: str, data: Any) -> Job | None:
        if not isinstance(data, dict):
            _fail(f"expected a JSON object, got {type(data).__name__}")
        for key in getattr(data, "duplicates", ()):
            _fail(f"{key}: duplicate key; expected each key once")
        for key in data:
            if key not in JOB_KEYS:
                near = difflib.get_close_matches(str(key), JOB_KEYS, n=1)
                hint = f" (did you mean '{near[0]}'?)" if near else ""
                _fail(f"unknown key {key!r}{hint}; expected {', '.join(repr(k) for k in JOB_KEYS)}")
        if "scene" not in data:
            _fail("missing required key 'scene' (a scene file or an inline scene)")
        width, height = (self.size(data, k, d) for k, d in
                         (("width", self.width), ("height", self.height)))
        outputs, files = self.outputs(where, data)
        raw_settings = data.get("settings", {})
        settings_key = _canonical(raw_settings) if "settings" in data else "{}"
        if settings_key not in self._settings:
            overrides = validate_overrides(raw_settings, "settings")
            settings = Settings(**{**self.settings.explicit, **overrides})
            self._settings[settings_key] = (overrides, settings, dict(settings.explicit))
        settings = self._settings[settings_key][1]
        camera = data.get("camera", {})
        if not isinstance(camera, dict):
            _fail(f"camera: expected an object of camera fields, got {camera!r:.60}")
        for key in camera:
            if key not in CAMERA_KEYS:
                _fail(f"camera.{key}: unknown camera field; expected one of "
                      f"{', '.join(CAMERA_KEYS)}")

        spec = data["scene"]
        if isinstance(spec, str):
            resolved = self._scene_paths.get(spec)
            if resolved is None:
                check_text(spec, "scene", SceneError)
                full = os.path.join(self.base_dir, spec)
                resolved = (os.path.realpath(full) if self.root is None
                            else confined(full, self.root, "scene file", SceneError))
                self._scene_paths[spec] = resolved
            spec = scene_key = resolved
        elif isinstance(spec, dict):
            scene_key = "inline:" + _digest(spec)
        else:
            _fail(f"scene: expected a scene file name or an inline scene object, got {spec!r:.60}")
        if scene_key not in self.scenes:
            self.scenes[scene_key] = (None, "")   # a scene that fails is reported once
            scene = _load_scene(spec, str(self.base_dir), self.root)
            # An edited scene file changes its jobs' keys (an inline scene is in the line).
            digest = "" if scene_key != spec else hashlib.sha256(
                read_regular(spec, "scene file", _MAX_SCENE_FILE_BYTES, SceneError)).hexdigest()
            self.scenes[scene_key] = (scene, digest)
        scene, digest = self.scenes[scene_key]
        if scene is None:
            return None
        try:
            if camera:
                base = scene.camera
                if base is None:   # framing a scene costs its bounds: once per scene and shape
                    base = self._framed.get((scene_key, width, height))
                    if base is None:
                        base = self._framed[(scene_key, width, height)] = \
                            scene.frame_camera(aspect=width / height)
                camera_from_spec(camera, base)
        except FieldError as e:
            _fail(f"camera.{e.field}{e.suffix}: {e.what}")
        # The key is _digest(line, digest, effective); the part after the line is the same
        # for every line of one scene and settings, so it is spelled out once.
        tail = self._effective.get((settings_key, scene_key))
        if tail is None:
            effective = settings.layered(scene.settings or {}).as_dict()
            tail = "\n" + _canonical(digest) + "\n" + _canonical(effective)
            self._effective[(settings_key, scene_key)] = tail
        line = {**data, "width": width, "height": height}
        return Job(index, where, spec, scene_key, self.base_str, outputs, camera,
                   self._settings[settings_key][2], width, height, line, tail, files,
                   None if self.root is None else str(self.root))

    def size(self, data: dict, key: str, default: int) -> int:
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_SIZE:
            _fail(f"{key}: expected an integer in [1, {MAX_SIZE}], got {show(repr(value), 40)}")
        return value

    def outputs(self, where: str, data: dict) -> tuple[dict[str, str], dict[str, str]]:
        found = {k: data[k] for k in OUTPUTS if k in data}
        if not self.want_outputs:
            if found:
                _fail(f"{', '.join(found)}: no output folder was given, so frames are returned, "
                      f"not written; leave out {', '.join(repr(k) for k in OUTPUTS)}")
            return {}, {}
        if not found:
            listed = ", ".join(f"'{k}' ({' or '.join(t)})" for k, (_, t) in OUTPUTS.items())
            _fail(f"expected at least one output: {listed}")
        normal = {}
        for key, rel in found.items():
            suffixes = OUTPUTS[key][1]
            dot = rel.rfind(".") if isinstance(rel, str) else -1   # os.path.splitext's suffix
            if dot < 0 or dot <= rel.rfind("/") + 1 or rel[dot:].lower() not in suffixes:
                _fail(f"{key}: expected a file name ending in {' or '.join(suffixes)}, "
                      f"got {show(repr(rel), 60)}")
            if "\0" in rel or not rel.isascii():
                check_text(rel, key, SceneError)
            parts = rel.split("/")
            if rel.startswith("/") or ".." in parts:
                _fail(f"{key}: expected a path inside the output folder (relative, no '..'), "
                      f"got {show(repr(rel))}")
            # As the manifest names it: "a//b" and "./a/b" are "a/b" (PurePosixPath's
            # spelling, without its cost where nothing needs it).
            normal[key] = rel if "" not in parts and "." not in parts else str(PurePosixPath(rel))
        files = {}
        for key, rel in normal.items():
            try:
                files[key] = self.plan.add(rel, where, key, normal=True)
            except RawkError as e:   # the same file as, or the folder of, another output
                raise SceneError(str(e)) from None
        return normal, files


_KEY_END = re.compile(r'"\s*:')


def _keys(value: Any) -> int:
    """How many keys the objects in ``value`` have, all levels (iterative: lines may nest)."""
    if type(value) is not dict and type(value) is not list:
        return 0
    count, stack = 0, [value]
    while stack:
        v = stack.pop()
        if type(v) is dict:
            count += len(v)
            v = v.values()
        for x in v:
            if type(x) is dict or type(x) is list:
                stack.append(x)
    return count


def _entries(source: str | Path | Iterable[Mapping]) -> tuple[Iterator[tuple[str, Any]], Path | None]:
    """(where, parsed line) of every job, one at a time (a line is parsed when the one before
    it is validated, so memory holds the jobs, not the file), and the jobs file's folder
    (None for a list)."""
    if not isinstance(source, (str, Path)):
        return ((f"jobs[{i}]", data) for i, data in enumerate(source)), None
    f = open_regular(source, "jobs file", MAX_JOBS_FILE_BYTES, SceneError)
    return _lines(f, show(source)), Path(source).parent


def _lines(f, shown: str) -> Iterator[tuple[str, Any]]:
    loads = json.JSONDecoder(object_pairs_hook=_JsonObject.from_pairs).decode
    with f:
        for n, raw in enumerate(f, 1):
            where = f"{shown}:{n}"
            if len(raw) > MAX_JOB_LINE_BYTES or raw.count(b",") > MAX_JSON_VALUES:
                yield where, SceneError(f"{where}: a job line of {len(raw) / 2**20:.1f} MiB; "
                                        f"expected at most {MAX_JOB_LINE_BYTES // 2**20} MiB "
                                        f"and {MAX_JSON_VALUES:,} values")
                continue
            try:
                line = raw.decode("utf-8-sig" if n == 1 else "utf-8")
            except UnicodeDecodeError as e:   # binary: not a jobs file at all
                raise SceneError(f"{where}: expected UTF-8 JSON lines, found an invalid byte "
                                 f"at column {e.start + 1}") from None
            if not line.strip():
                continue
            try:
                # The C parser, unless the line may repeat a key (which it would hide): there
                # are at least as many '"' + ':' in the text as keys, as many only if none
                # repeats.
                data = json.loads(line)
                if _keys(data) != len(_KEY_END.findall(line)):
                    data = loads(line)
            except json.JSONDecodeError as e:
                data = SceneError(f"{where}: invalid JSON: {e.msg} (column {e.colno})")
            except RecursionError:
                data = SceneError(f"{where}: invalid JSON: nested too deeply")
            except ValueError as e:   # an integer past Python's digit limit
                data = SceneError(f"{where}: invalid JSON: {show(e, 100)}")
            yield where, data


def read_jobs(source: str | Path | Iterable[Mapping], *, width: int = 1280, height: int = 720,
              settings: Settings | Mapping[str, Any] | None = None,
              base_dir: str | Path | None = None, outputs: bool | str | Path = True,
              root: str | Path | None = None) -> list[Job]:
    """Validate every job of a jobs file (or a list of job dicts), loading each distinct
    scene once. Raises one SceneError / SettingsError (the first problem's type) listing
    every invalid line as ``file:line: what`` (``jobs[i]: what`` for a list).

    ``width``/``height``: the size of jobs that give none; ``settings``: the batch's, under
    each job's; ``base_dir``: where a list's scene paths start (default: the working
    directory); ``outputs``: False when frames are returned instead of written."""
    if not isinstance(settings, Settings):
        settings = Settings.from_dict(settings or {})
    if root is not None and isinstance(source, (str, Path)):
        source = confined(source, root, "jobs file", SceneError)
    entries, folder = _entries(source)
    # ``outputs``: the output folder the jobs' paths are checked against (True: the working
    # directory, as before an output folder is known), or False.
    out_dir = None if outputs is False else Path("." if outputs is True else outputs)
    reader = _Reader(settings, width, height, Path(base_dir or folder or "."), out_dir, root)
    jobs = []
    # Parsed lines are trees without cycles: the cycle collector, run again and again as
    # 100,000 of them pile up, would only cost time (a tenth of it).
    collecting = gc.isenabled()
    gc.disable()
    try:
        for where, data in entries:
            if isinstance(data, RawkError):
                reader.error(data)
            elif (job := reader.add(len(jobs), where, data)) is not None:
                jobs.append(job)
    finally:
        if collecting:
            gc.enable()
    if reader.errors:
        first, n = reader.errors[0], reader.error_count
        lines = [str(e) for e in reader.errors[:_MAX_LISTED]]
        if n > _MAX_LISTED:
            lines.append(f"... and {n - _MAX_LISTED} more invalid jobs")
        error = _kind(first)("\n".join(lines))
        error.lines = lines   # one message each (a message's own newlines are its text)
        raise error
    return jobs


# --------------------------------------------------------------------------- one worker


class _Session:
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
                scene = self.scenes[job.scene_key] = _load_scene(job.scene, job.base_dir, job.root)
            key = _canonical(job.settings)
            if key not in self.settings:
                self.settings[key] = Settings(**job.settings)
            r = self.renderer
            r.settings = self.settings[key]
            r.resize(job.width, job.height)
            # Into files, only the job's outputs are read back; in memory, the whole frame.
            wanted = [OUTPUTS[k][0] for k in job.outputs] if self.out_dir is not None else FRAME_OUTPUTS
            r.submit(scene, _camera(scene, job.camera, job.width, job.height), outputs=wanted)
        except RawkError as e:
            raise _located(e, job.where) from None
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
            raise _located(e, job.where) from None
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
    session = _Session(out_dir, gpu, f"pid {os.getpid()}")
    try:
        for job in jobs:
            session.submit(job)
            if len(session.pending) > 1:   # one frame in flight
                yield session.finish()
        while session.pending:
            yield session.finish()
    finally:
        session.close()


_HEARTBEAT = "heartbeat"


def _worker_main(conn: Connection, out_dir: Path | None, gpu: int | None,
                 interval: float = 1.0) -> None:
    """A local worker process: jobs come in through ``conn``, results (or the error) go out,
    and a heartbeat every ``interval`` seconds from a thread of its own, so the parent can
    tell a long frame from a stopped or hung process (which sends none)."""
    lock, stop = threading.Lock(), threading.Event()

    def send(message) -> None:
        with lock:
            conn.send(message)

    def beat() -> None:
        while not stop.wait(interval):
            try:
                send(_HEARTBEAT)
            except (OSError, ValueError):
                return

    threading.Thread(target=beat, name="rawk-heartbeat", daemon=True).start()
    try:
        session = _Session(out_dir, gpu, f"pid {os.getpid()}")
        while True:
            # Finish the older frame once the next is drawing, or when no job is waiting.
            if len(session.pending) > 1 or (session.pending and not conn.poll()):
                send(session.finish())
                continue
            job = conn.recv()
            if job is None:
                return
            session.submit(job)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):   # the parent went away or was interrupted
        pass
    except Exception as e:   # every failure goes to the parent, which raises it
        send(e if isinstance(e, RawkError)
             else RawkError(f"worker pid {os.getpid()}: {type(e).__name__}: {e}"))
    finally:
        stop.set()


@dataclass(eq=False)   # one worker is equal only to itself
class _Process:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    device: int | None
    held: dict[int, Job]   # sent and not yet reported back, by job index
    seen: float = 0.0      # when it last sent anything (time.monotonic)


_GONE = object()   # a reader's last message: the worker's end of the pipe closed


def _reader(p: _Process, inbox: "queue_module.Queue") -> None:
    """Moves one worker's messages to the parent's inbox. A thread of its own, so a worker
    stopped in the middle of a message blocks only this thread, until the worker is killed."""
    try:
        while True:
            inbox.put((p, p.conn.recv()))
    except (EOFError, OSError, ValueError):
        inbox.put((p, _GONE))


# Jobs a local worker holds: one drawing, one reading back, one waiting in the pipe so the
# worker never idles for the round trip to the parent.
_LOCAL_DEPTH = 3


def _local(jobs: list[Job], out_dir: Path | None, workers: int,
           gpus: Sequence[int] | None, timeout: float = WORKER_TIMEOUT) -> Iterator[FrameResult]:
    """Worker processes (spawned: a forked GL driver is not safe), jobs dealt out as each
    reports back; a worker that dies, or sends no heartbeat for ``timeout`` seconds (stopped,
    hung) and is killed, is replaced and its frames go back to the queue."""
    mp = multiprocessing.get_context("spawn")
    interval = min(1.0, timeout / 10)
    inbox: queue_module.Queue = queue_module.Queue()

    def start(device: int | None) -> _Process:
        ours, theirs = mp.Pipe()
        p = mp.Process(target=_worker_main, args=(theirs, out_dir, device, interval), daemon=True)
        p.start()
        theirs.close()
        proc = _Process(p, ours, device, {}, time.monotonic())
        threading.Thread(target=_reader, args=(proc, inbox), name="rawk-worker-reader",
                         daemon=True).start()
        return proc

    def retire(p: _Process) -> None:
        """A worker that is gone: its frames go back to the queue, a new worker takes its place."""
        p.process.join()
        p.conn.close()
        procs.remove(p)
        for job in p.held.values():
            attempts[job.index] += 1
            if attempts[job.index] >= MAX_ATTEMPTS:
                raise RawkError(f"{job.where}: a worker died {MAX_ATTEMPTS} times while "
                                f"rendering this frame (last exit code {p.process.exitcode})")
        queue.extendleft(sorted(p.held.values(), key=lambda j: -j.index))
        if queue:
            procs.append(start(p.device))

    queue, attempts = deque(jobs), Counter()
    procs = [start(gpus[i % len(gpus)] if gpus else None) for i in range(min(workers, len(jobs)))]
    killed: set[int] = set()
    try:
        while queue or any(p.held for p in procs):
            for p in procs:
                while queue and len(p.held) < _LOCAL_DEPTH and p.process.pid not in killed:
                    job = queue.popleft()
                    p.held[job.index] = job
                    try:
                        p.conn.send(job)
                    except OSError:   # it died: its reader says so
                        break
            due = min(p.seen + timeout for p in procs if p.process.pid not in killed) \
                if len(killed) < len(procs) else time.monotonic() + timeout
            try:
                p, msg = inbox.get(timeout=max(0.0, due - time.monotonic()) + 0.05)
            except queue_module.Empty:
                p, msg = None, None
            if p is not None and p in procs:
                p.seen = time.monotonic()
                if msg is _GONE:
                    killed.discard(p.process.pid)
                    retire(p)
                elif isinstance(msg, RawkError):
                    raise msg
                elif not isinstance(msg, str):   # a frame; a str is a heartbeat
                    del p.held[msg.index]
                    yield msg
            now = time.monotonic()
            for q in procs:
                if q.process.pid not in killed and now - q.seen > timeout:
                    warnings.warn(f"worker pid {q.process.pid} sent no heartbeat for "
                                  f"{timeout:g} s (stopped or hung): killed, its "
                                  f"{len(q.held)} frame(s) go to another worker", RawkWarning)
                    killed.add(q.process.pid)
                    q.process.kill()   # its reader then sees the pipe close
    finally:
        for p in procs:
            try:
                p.conn.send(None)
            except OSError:
                pass
        for p in procs:
            p.process.join(timeout=min(10.0, timeout))
            if p.process.is_alive():
                p.process.kill()
                p.process.join()
            p.conn.close()


class _RayWorker:
    """A Ray actor owning one Renderer, on the GPU Ray assigned it when it has one."""

    def __init__(self, out_dir: Path | None, use_gpu: bool) -> None:
        # Ray sets the actor's CUDA_VISIBLE_DEVICES to the GPU it assigned, so that GPU is
        # the actor's CUDA device 0, matched to its EGL device like any CUDA index.
        self.session = _Session(out_dir, 0 if use_gpu else None, f"ray actor pid {os.getpid()}")

    def render(self, job: Job) -> FrameResult:
        return self.session.render(job)


def _ray(jobs: list[Job], out_dir: Path | None, workers: int | None,
         address: bool | str) -> Iterator[FrameResult]:
    """Ray actors, one Renderer each; Ray restarts an actor that dies and retries its tasks."""
    if not jobs:
        return
    try:
        import ray
    except ImportError:
        raise RawkError(f"the Ray back end needs Ray: {install_hint('ray')}") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address is True else address, log_to_driver=False)
    actors = []
    try:
        resources = ray.cluster_resources()
        gpus = int(resources.get("GPU", 0))
        # No more actors than the cluster can place, or the extra ones would wait forever.
        capacity = max(1, gpus or int(resources.get("CPU", 1)))
        count = min(workers or capacity, capacity, len(jobs))
        cls = ray.remote(_RayWorker).options(num_cpus=1, num_gpus=1 if gpus else 0,
                                             max_restarts=MAX_ATTEMPTS,
                                             max_task_retries=MAX_ATTEMPTS)
        actors = [cls.remote(out_dir, bool(gpus)) for _ in range(count)]
        queue, running, held = deque(jobs), {}, Counter()
        while queue or running:
            for a, actor in enumerate(actors):
                # Two per actor: the next one is already in its mailbox when one ends.
                while queue and held[a] < 2:
                    job = queue.popleft()
                    running[actor.render.remote(job)] = (a, job)
                    held[a] += 1
            done, _ = ray.wait(list(running), num_returns=1)
            a, job = running.pop(done[0])
            held[a] -= 1
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayTaskError as e:
                raise (e.cause if isinstance(e.cause, Exception) else e) from None
            except ray.exceptions.RayActorError:
                raise RawkError(f"{job.where}: the Ray actor rendering this frame died "
                                f"{MAX_ATTEMPTS + 1} times") from None
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()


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
        backend = _ray(todo, out, workers, ray)
    elif count > 1:
        backend = _local(todo, out, count, gpus, timeout)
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
