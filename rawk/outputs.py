"""Writing frames to disk: whole files or none (temporary file, then rename)."""
from __future__ import annotations

import io
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from .errors import RawkError, install_hint
from .paths import OutputPlan, write_real


# The file types each Frame output can be written as (rawk render's flags, rawk batch's keys).
FILE_TYPES = {"color": (".png",), "hdr": (".npy", ".exr"), "depth": (".npy", ".exr", ".png"),
              "normal": (".npy", ".exr"), "albedo": (".npy", ".exr"),
              "instance": (".npy", ".png"), "semantic": (".npy", ".png")}

# Depth as a 16-bit PNG: millimetres (depth * DEPTH_PNG_SCALE, rounded), 0 where nothing was
# hit and where the depth is past what 16 bits hold (65.535 m): 0 always means "no depth".
DEPTH_PNG_SCALE = 1000.0
DEPTH_PNG_MAX = 65535


def depth_png(depth: np.ndarray) -> np.ndarray:
    """Linear depth (inf = nothing hit) as the uint16 millimetres of a depth PNG."""
    mm = np.round(np.where(np.isfinite(depth), depth, 0.0) * DEPTH_PNG_SCALE)
    return np.where((mm > 0) & (mm <= DEPTH_PNG_MAX), mm, 0).astype(np.uint16)


def id_png(ids: np.ndarray, what: str) -> np.ndarray:
    """An int32 id image as a 16-bit PNG's uint16: the int16 two's complement, so -1 (nothing
    hit) is 65535 and ``png.astype(np.uint16).view(np.int16)`` gives the ids back exactly."""
    if ids.size and (ids.min() < -1 or ids.max() > 32767):
        raise RawkError(f"{what}: ids {int(ids.min())}..{int(ids.max())} do not fit a 16-bit PNG "
                        "(expected -1..32767); write .npy instead")
    return ids.astype(np.int16).view(np.uint16)


def for_file(name: str, path: Path, array: np.ndarray) -> np.ndarray:
    """A Frame output as the file at ``path`` stores it (depth and ids in a PNG: above)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FILE_TYPES[name]:
        raise RawkError(f"{path}: {name} can be written as {' or '.join(FILE_TYPES[name])}, "
                        f"not {suffix or '(none)'!r}")
    if suffix == ".png" and name == "depth":
        return depth_png(array)
    if suffix == ".png" and name in ("instance", "semantic"):
        return id_png(array, f"{path}")
    return array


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


def write_all(outputs: dict[Path, np.ndarray]) -> None:
    """Encode every output first (a bad format or a failed encode writes nothing), then
    write them all or none (see :func:`write_files`)."""
    write_files({Path(p): encode(Path(p), a) for p, a in outputs.items()})


def write_bytes(path: Path, data: bytes) -> None:
    write_files({Path(path): data})


def write_files(encoded: dict[Path, bytes]) -> None:
    """Write each file whole, all of them or none: outputs resolve (symlinks followed) to
    distinct regular files (see rawk.paths.OutputPlan), folders are made as needed and
    removed again when writing fails."""
    plan = OutputPlan()
    real = {plan.add(p, str(p)): data for p, data in encoded.items()}
    write_real(real)
