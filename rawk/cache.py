"""rawk's cache folder (``RAWK_CACHE_DIR``, else ``$XDG_CACHE_HOME/rawk`` or ``~/.cache/rawk``):
small JSON files of measured choices. A cache file that cannot be read as a JSON object is
ignored with one warning, and rewritten when the choice is measured again."""
from __future__ import annotations

import json
import os
import stat
import warnings
from pathlib import Path

from .errors import RawkWarning

_MAX_BYTES = 1 << 20
_warned: set[str] = set()


def gpu_key(ctx) -> str:
    """The key a measured choice is remembered under: the GPU and its driver version (a
    driver update measures again)."""
    return f"{ctx.info['GL_RENDERER']} | {ctx.info['GL_VERSION']}"


def folder() -> Path:
    return Path(os.environ.get("RAWK_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "rawk"))


def read(name: str) -> dict:
    """The object stored in cache file ``name``; {} when there is none or it is corrupt."""
    path = folder() / name
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        return {}
    try:
        st = os.fstat(fd)
        raw = os.read(fd, _MAX_BYTES + 1) if stat.S_ISREG(st.st_mode) else None
    except OSError:
        raw = None
    finally:
        os.close(fd)
    try:
        data = json.loads(raw) if raw is not None and len(raw) <= _MAX_BYTES else None
    except (ValueError, RecursionError):
        data = None
    if isinstance(data, dict):
        return data
    if str(path) not in _warned:
        _warned.add(str(path))
        warnings.warn(f"{path}: not a cache file rawk wrote (expected a JSON object); ignored, "
                      "and replaced once the choice it holds is measured again", RawkWarning)
    return {}


def write(name: str, data: dict) -> None:
    """Store ``data`` in cache file ``name`` whole (temporary, then rename); an unwritable
    cache only means measuring again next time."""
    path = folder() / name
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, path)
    except OSError:
        pass
