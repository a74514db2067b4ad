"""Writing frames to disk: whole files or none (temporary file, then rename)."""
from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from .errors import RawkError, install_hint


def encode(path: Path, array: np.ndarray) -> bytes:
    """The bytes of ``array`` in the format the file name asks for (.png, .npy, .exr)."""
    suffix = path.suffix.lower()
    buf = io.BytesIO()
    if suffix == ".png":
        Image.fromarray(array).save(buf, format="PNG")
    elif suffix == ".npy":
        np.save(buf, array)
    elif suffix == ".exr":
        return _encode_exr(array)
    else:
        raise RawkError(f"{path}: unsupported output format {suffix or '(none)'!r}; expected .png, .npy or .exr")
    return buf.getvalue()


def require_exr() -> None:
    """Fail before rendering when an .exr output cannot be written."""
    try:
        import OpenEXR
        OpenEXR.File  # 3.2 and older lack the File API
    except (ImportError, AttributeError):
        raise RawkError(f"writing .exr needs OpenEXR 3.3 or newer: {install_hint('exr')}") from None


def _encode_exr(array: np.ndarray) -> bytes:
    require_exr()
    import OpenEXR
    channels = {"RGB": array} if array.ndim == 3 else {"Z": array}
    with tempfile.NamedTemporaryFile(suffix=".exr") as tmp:
        OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION}, channels).write(tmp.name)
        return Path(tmp.name).read_bytes()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_all(outputs: dict[Path, np.ndarray]) -> None:
    """Encode every output first (a bad format or a failed encode writes nothing), then move
    each into place atomically: every file is whole, old or new. (A failure between two
    renames can leave the first new and the second old.)"""
    write_files({Path(p): encode(Path(p), a) for p, a in outputs.items()})


def write_bytes(path: Path, data: bytes) -> None:
    write_files({Path(path): data})


def write_files(encoded: dict[Path, bytes]) -> None:
    temps: list[tuple[str, Path]] = []
    mode_mask = _umask()
    try:
        for path, data in encoded.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            temps.append((tmp, path))
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.chmod(tmp, 0o666 & ~mode_mask)   # mkstemp makes 0600; outputs are ordinary files
        for tmp, path in temps:
            os.replace(tmp, path)
    finally:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
