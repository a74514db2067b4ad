"""rawk batch's jobs: a jobs file (or a list of job dicts) read and validated, line by line,
into :class:`Job` objects, each distinct scene loaded once; every invalid line is reported
in one error. The job line format is :mod:`rawk.batch`'s (and docs/scene-format.md's)."""
from __future__ import annotations

import difflib
import functools
import gc
import hashlib
import json
import os
import re
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any, NoReturn

from .errors import ContextError, RawkError, SceneError, SettingsError
from .outputs import FILE_TYPES
from .paths import OutputPlan, check_text, confined, file_digest, open_regular, show
from .scene import (CAMERA_KEYS, MAX_JSON_VALUES, Camera, FieldError, Scene, camera_from_spec,
                    parse_json)
from .settings import Settings, validate_overrides

__all__ = ["MANIFEST", "OUTPUTS", "JOB_KEYS", "MAX_SIZE", "MAX_JOBS_FILE_BYTES", "MAX_JOB_LINE_BYTES",
           "Job", "read_jobs", "load_scene", "canonical", "located", "error_type"]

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
_MAX_LISTED = 20   # invalid lines listed in one error
# A job's width and height: larger is refused when the jobs are read, not when the frame is
# reached (GPUs' GL_MAX_VIEWPORT_DIMS is at most 32768).
MAX_SIZE = 32768
# Jobs files are read a line at a time: 100,000 lines of a few hundred bytes are ~30 MiB.
# A line's parsed objects take some 20 times its bytes; an inline scene is small (its meshes
# are files), so a line of more is junk.
MAX_JOBS_FILE_BYTES = 512 * 2**20
MAX_JOB_LINE_BYTES = 16 * 2**20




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
        return hashlib.sha256((canonical(self.line) + self.key_tail).encode()).hexdigest()[:32]




# --------------------------------------------------------------------------- reading jobs


def error_type(e: Exception) -> type[RawkError]:
    """The public error type of ``e`` (the CLI's exit code follows it)."""
    return next((t for t in (SceneError, SettingsError, ContextError) if isinstance(e, t)),
                RawkError)


def located(e: Exception, where: str) -> RawkError:
    """``e`` as its public error type, its message prefixed with the job's location."""
    return error_type(e)(f"{where}: {e}")


def canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"),
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def _digest(*parts: Any) -> str:
    return hashlib.sha256("\n".join(map(canonical, parts)).encode()).hexdigest()[:32]


def load_scene(spec: str | dict, base_dir: str, root: str | Path | None = None) -> Scene:
    if isinstance(spec, str):
        return Scene.load(spec, root=root)
    return Scene.from_dict(spec, base_dir=base_dir, source="scene", root=root)


def _file_sha256(path: str) -> str:
    """The SHA-256 of the scene file just loaded (Scene.load bounded its size)."""
    found = file_digest(path)
    if found is None:
        _fail(f"{show(path)}: the scene file went away while the jobs were read")
    return found[1]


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
            self.error(located(e, where))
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
        settings_key = canonical(raw_settings) if "settings" in data else "{}"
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
            scene = load_scene(spec, str(self.base_dir), self.root)
            # An edited scene file changes its jobs' keys (an inline scene is in the line).
            digest = "" if scene_key != spec else _file_sha256(spec)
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
            tail = "\n" + canonical(digest) + "\n" + canonical(effective)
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
                    data = parse_json(raw, where)   # as a scene file's: its objects list repeats
            except SceneError as e:
                data = e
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
        error = error_type(first)("\n".join(lines))
        error.lines = lines   # one message each (a message's own newlines are its text)
        raise error
    return jobs

