"""Field validators of the scene objects, with the JSON Schema each one accepts.

A validator takes a user's value and returns it normalised (a tuple, a read-only array),
or raises :class:`Invalid`; the object that owns the field turns that into a
:class:`FieldError` naming it. rawk.scene_format builds the scene-file reference from the
validators' ``schema`` attributes and the :class:`Field` documentation.
"""

from __future__ import annotations

import difflib
import inspect
import json
import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np
from PIL import Image

from rawk.errors import SceneError
from rawk.paths import show

Vec3 = tuple[float, float, float]

# The GPU path is float32: a number past this is inf there.
FLOAT32_MAX = float(np.finfo(np.float32).max)


class FieldError(SceneError):
    """A SceneError about one field of one object; the loader maps it to a JSON path."""

    def __init__(self, owner: str, field: str, what: str, suffix: str = ""):
        self.owner, self.field, self.what, self.suffix = owner, field, what, suffix
        super().__init__(f"{owner}.{field}{suffix}: {what}")


class Invalid(Exception):
    """Raised by a field validator; its owner turns it into a FieldError."""

    def __init__(self, what: str, suffix: str = "", field: str | None = None):
        super().__init__(what)
        self.what, self.suffix, self.field = what, suffix, field


def show_value(value: Any) -> str:
    """The value as the user wrote it (JSON spelling where possible), shortened."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def suggest(name: str, options) -> str:
    close = difflib.get_close_matches(str(name), list(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def key_suffix(key: Any) -> str:
    """The JSON path step to ``key`` of an object: ``.key``, or ``["a key"]`` where it is not
    an identifier."""
    text = str(key)
    return f".{text}" if text.isidentifier() else f"[{json.dumps(text)}]"


def check_keys(value: Any, required: tuple[str, ...] = (), optional: tuple[str, ...] = ()) -> None:
    """Raise Invalid for a key of the object ``value`` outside ``required`` + ``optional``
    (its suffix the key's path step) or for a missing required key."""
    allowed = required + optional
    for key in value:
        if key not in allowed:
            listed = ", ".join(f"'{k}'" for k in allowed)
            hint = suggest(key, allowed) if len(str(key)) < 100 else ""
            raise Invalid(f"unknown key{hint}; expected one of {listed}", key_suffix(show(key, 60)))
    for key in required:
        if key not in value:
            raise Invalid(f"missing required key '{key}'")


def number(lo: float | None = None, hi: float | None = None, *,
           lo_open: bool = False, hi_open: bool = False) -> Callable[[Any], float]:
    """A validator for one finite number in the given (open or closed) range."""
    if lo is not None and hi is not None:
        desc = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        desc = f"a finite number {'>' if lo_open else '>='} {lo:g}"
    else:
        desc = "a finite number"

    def check(value: Any) -> float:
        # float and int first: the ABC check is slow, and 100,000 job lines meet this often.
        if type(value) not in (float, int) and (isinstance(value, (bool, np.bool_))
                                                or not isinstance(value, numbers.Real)):
            raise Invalid(f"expected {desc}, got {show_value(value)}")
        try:
            x = float(value)
        except OverflowError:
            x = math.inf
        if math.isfinite(x) and abs(x) > FLOAT32_MAX:
            raise Invalid(f"expected {desc} within float32's range (±3.4e38), got {show_value(value)}")
        if (not math.isfinite(x)
                or (lo is not None and (x <= lo if lo_open else x < lo))
                or (hi is not None and (x >= hi if hi_open else x > hi))):
            raise Invalid(f"expected {desc}, got {show_value(value)}")
        return x

    check.desc = desc
    # Without a bound of its own, a number is bounded by float32's range (the GPU's).
    check.schema = {"type": "number",
                    **({"minimum": -FLOAT32_MAX} if lo is None else
                       {"exclusiveMinimum" if lo_open else "minimum": lo}),
                    **({"maximum": FLOAT32_MAX} if hi is None else
                       {"exclusiveMaximum" if hi_open else "maximum": hi})}
    return check


def integer(lo: int, hi: int) -> Callable[[Any], int]:
    """A validator for one integer in [lo, hi]; a float is refused, even 40.0."""

    def check(value: Any) -> int:
        if (isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral)
                or not lo <= value <= hi):
            raise Invalid(f"expected an integer in [{lo}, {hi}], got {show_value(value)}")
        return int(value)

    check.schema = {"type": "integer", "minimum": lo, "maximum": hi}
    return check


finite = number()
non_negative = number(0.0)
positive = number(0.0, lo_open=True)
# Colours and factors are bounded so that their products (albedo × colour × intensity, the
# ambient and background terms, summed over lights) stay finite in float32 and fp16 buffers.
def capped(base: Callable[[Any], float], cap: float, why: str) -> Callable[[Any], float]:
    """``base`` with an upper limit reported on its own (the lower one keeps its message)."""

    def check(value: Any) -> float:
        x = base(value)
        if x > cap:
            raise Invalid(f"expected at most {cap:g} ({why}), got {show_value(value)}")
        return x

    check.desc = base.desc
    check.schema = {**base.schema, "maximum": cap}
    return check


reflectance = capped(non_negative, 1e3, "so lighting stays finite in float32")
radiance = capped(non_negative, 1e4, "so lighting stays finite in float32")


def vector(n: int, element: Callable[[Any], float] = finite) -> Callable[[Any], tuple]:
    """A validator for a list of n numbers, each checked by `element`."""

    def check(value: Any) -> tuple[float, ...]:
        if isinstance(value, np.ndarray):
            value = value.tolist() if value.ndim == 1 else value
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise Invalid(f"expected a list of {n} numbers ({element.desc} each), "
                          f"got {show_value(value)}")
        out = []
        for i, item in enumerate(value):
            try:
                out.append(element(item))
            except Invalid as e:
                raise Invalid(e.what, f"[{i}]") from None
        return tuple(out)

    check.schema = {"type": "array", "items": element.schema, "minItems": n, "maxItems": n}
    return check


def direction(value: Any) -> Vec3:
    """A non-zero vector of three finite numbers, normalised to unit length."""
    v = vector(3)(value)
    scale = max(abs(x) for x in v)
    if not scale > 0.0:
        raise Invalid(f"expected a non-zero direction, got {show_value(list(value))}")
    v = [x / scale for x in v]                 # no square overflows, whatever the magnitudes
    length = math.sqrt(sum(x * x for x in v))
    return tuple(x / length for x in v)


direction.schema = {**vector(3).schema, "not": {"const": [0, 0, 0]},
                    "$comment": "list of 3 numbers, not all zero"}


def boolean(value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise Invalid(f"expected true or false, got {show_value(value)}")
    return bool(value)


def string(value: Any) -> str:
    if not isinstance(value, str):
        raise Invalid(f"expected a string, got {show_value(value)}")
    return value


boolean.schema = {"type": "boolean"}
string.schema = {"type": "string"}


def choice(*options: str) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if value not in options:
            listed = ", ".join(f"'{o}'" for o in options)
            hint = suggest(value, options) if isinstance(value, str) else ""
            raise Invalid(f"expected one of {listed}, got {show_value(value)}{hint}")
        return value

    check.schema = {"enum": list(options)}
    return check


def matrix4(value: Any) -> np.ndarray:
    """A finite, invertible affine 4×4 matrix as a read-only float64 array."""
    expected = "expected an invertible affine 4x4 matrix (4 rows of 4 numbers, last row 0,0,0,1)"
    if isinstance(value, np.ndarray):
        if value.shape != (4, 4) or value.dtype.kind not in "iuf":
            raise Invalid(f"{expected}, got an array of shape {value.shape} of {value.dtype}")
        m = value.astype(np.float64)
        bad = np.argwhere(~np.isfinite(m))
        if len(bad):
            i, j = bad[0]
            raise Invalid(f"expected a finite number, got {show_value(float(m[i, j]))}", f"[{i}][{j}]")
    else:
        if not isinstance(value, (list, tuple)) or len(value) != 4:
            raise Invalid(f"{expected}, got {show_value(value)}")
        row_check = vector(4)
        rows = []
        for i, row in enumerate(value):
            try:
                rows.append(row_check(row))
            except Invalid as e:
                raise Invalid(e.what, f"[{i}]{e.suffix}") from None
        m = np.array(rows, dtype=np.float64)
    if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=1e-9):
        raise Invalid(f"{expected}, got last row {show_value(m[3].tolist())}", "[3]")
    singular = np.linalg.svd(m[:3, :3], compute_uv=False)
    if not singular[0] > 0.0 or singular[-1] / singular[0] < 1e-9:
        raise Invalid(f"{expected}, got a singular matrix (a zero or degenerate scale)")
    m.setflags(write=False)
    return m


# Singularity is beyond a schema; the last row is exact there (the loader allows 1e-9).
matrix4.schema = {"type": "array", "minItems": 4,
                  "prefixItems": [vector(4).schema] * 3 + [{"const": [0, 0, 0, 1]}],
                  "items": False}


def texture(value: Any) -> np.ndarray | None:
    """None, or an H×W×4 uint8 RGBA array (sRGB-encoded, row 0 = top), read-only."""
    if value is None:
        return None
    if isinstance(value, Image.Image):
        value = np.asarray(value.convert("RGBA"))
    if not isinstance(value, np.ndarray) or value.dtype != np.uint8:
        raise Invalid("expected None, a PIL image or a uint8 array (H×W, H×W×3 or H×W×4), "
                      f"got {type(value).__name__}")
    if value.ndim == 2:
        value = value[:, :, None]
    if value.ndim != 3 or value.shape[2] not in (1, 2, 3, 4) or 0 in value.shape:
        raise Invalid(f"expected a non-empty H×W×C uint8 image with 1 to 4 channels, "
                      f"got shape {value.shape}")
    if value.shape[2] == 4 and value.flags.c_contiguous and not value.flags.writeable:
        return value  # already normalised: keep the identity so textures stay shared
    channels = value.shape[2]
    grey, alpha = channels in (1, 2), channels in (2, 4)
    rgb = np.repeat(value[:, :, :1], 3, axis=2) if grey else value[:, :, :3]
    a = value[:, :, -1:] if alpha else np.full(value.shape[:2] + (1,), 255, np.uint8)
    out = np.ascontiguousarray(np.concatenate([rgb, a], axis=2))
    out.setflags(write=False)
    return out


class Field:
    """A field's validator and its user documentation.

    docs/scene-format.md and the JSON Schemas in rawk/schemas are generated from these
    (see rawk.scene_format), so a field is described where it is validated. ``file`` is
    the key's JSON Schema in scene files where that differs from the validator's (a
    texture is a path there), or False for a field scene files do not have; ``default``
    says what a file that leaves the key out gets, where that is not the constructor's
    default.
    """

    __slots__ = ("check", "doc", "unit", "file", "default")

    def __init__(self, check: Callable[[Any], Any], doc: str, unit: str = "", *,
                 file: dict | bool | None = None, default: str | None = None):
        self.check, self.doc, self.unit, self.file, self.default = check, doc, unit, file, default

    def __call__(self, value: Any) -> Any:
        return self.check(value)

    @property
    def schema(self) -> dict:
        """The key's JSON Schema in scene files (shared dicts: copy before changing)."""
        if self.file is not None:
            return self.file
        try:
            return self.check.schema
        except AttributeError:
            raise TypeError(f"validator {self.check.__name__} has no JSON Schema: give it a "
                            "'schema' attribute or pass file=... to its Field") from None


def file_keys(cls: type, exclude: tuple[str, ...] = ()) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) scene-file keys of a class's fields, in its constructor's
    order: a parameter without a default is required."""
    params = inspect.signature(cls.__init__).parameters
    keys = [k for k in params if k in cls._fields and k not in exclude
            and getattr(cls._fields[k], "file", None) is not False]
    return (tuple(k for k in keys if params[k].default is inspect.Parameter.empty),
            tuple(k for k in keys if params[k].default is not inspect.Parameter.empty))
