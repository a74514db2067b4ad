"""The scene model (camera, materials, lights, mesh instances) and the JSON scene loader.

Every object here validates and normalises its fields on assignment and stamps
``version`` from one global counter, so the renderer can tell what changed since the
last frame by comparing integers.
"""

from __future__ import annotations

import difflib
import inspect
import io
import itertools
import json
import math
import numbers
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import trimesh
from PIL import Image
from pyrr import matrix33, matrix44

from rawk import meshes
from rawk.errors import SceneError, SettingsError
from rawk.materials import SCREEN_SPACE_KINDS
from rawk.paths import check_regular, check_text, confined, read_regular, show
from rawk.settings import validate_overrides

__all__ = [
    "CAMERA_KEYS",
    "Camera",
    "camera_from_spec",
    "EllipsoidLight",
    "FieldError",
    "Light",
    "Material",
    "MeshInstance",
    "PointLight",
    "Scene",
    "Versioned",
    "euler_matrix",
    "transform_matrix",
]

Vec3 = tuple[float, float, float]

# One counter for every object: a later change always has a larger version.
_stamps = itertools.count(1)
_last_stamp = 0


def _stamp() -> int:
    global _last_stamp
    _last_stamp = next(_stamps)
    return _last_stamp


def last_stamp() -> int:
    """The newest version stamped on any object: unchanged means nothing anywhere changed."""
    return _last_stamp

# Scene files this large are certainly not hand-written scenes; refuse before parsing.
_MAX_SCENE_FILE_BYTES = 64 * 2**20
_MAX_TEXTURE_FILE_BYTES = 256 * 2**20
# Parsed, a JSON value takes some 40 to 100 bytes: a file of more values than this is junk
# (meshes belong in model files), refused before parsing, so loading stays within a few
# hundred MiB whatever the file holds. Counted as commas: at least one per value but one.
MAX_JSON_VALUES = 2_000_000
# The GPU path is float32: a number past this is inf there.
FLOAT32_MAX = float(np.finfo(np.float32).max)


# --------------------------------------------------------------------------- validation


class FieldError(SceneError):
    """A SceneError about one field of one object; the loader maps it to a JSON path."""

    def __init__(self, owner: str, field: str, what: str, suffix: str = ""):
        self.owner, self.field, self.what, self.suffix = owner, field, what, suffix
        super().__init__(f"{owner}.{field}{suffix}: {what}")


class _Invalid(Exception):
    """Raised by a field validator; its owner turns it into a FieldError."""

    def __init__(self, what: str, suffix: str = "", field: str | None = None):
        super().__init__(what)
        self.what, self.suffix, self.field = what, suffix, field


def _show(value: Any) -> str:
    """The value as the user wrote it (JSON spelling where possible), shortened."""
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _suggest(name: str, options) -> str:
    close = difflib.get_close_matches(str(name), list(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _number(lo: float | None = None, hi: float | None = None, *,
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
            raise _Invalid(f"expected {desc}, got {_show(value)}")
        try:
            x = float(value)
        except OverflowError:
            x = math.inf
        if math.isfinite(x) and abs(x) > FLOAT32_MAX:
            raise _Invalid(f"expected {desc} within float32's range (±3.4e38), got {_show(value)}")
        if (not math.isfinite(x)
                or (lo is not None and (x <= lo if lo_open else x < lo))
                or (hi is not None and (x >= hi if hi_open else x > hi))):
            raise _Invalid(f"expected {desc}, got {_show(value)}")
        return x

    check.desc = desc
    # Without a bound of its own, a number is bounded by float32's range (the GPU's).
    check.schema = {"type": "number",
                    **({"minimum": -FLOAT32_MAX} if lo is None else
                       {"exclusiveMinimum" if lo_open else "minimum": lo}),
                    **({"maximum": FLOAT32_MAX} if hi is None else
                       {"exclusiveMaximum" if hi_open else "maximum": hi})}
    return check


def _integer(lo: int, hi: int) -> Callable[[Any], int]:
    """A validator for one integer in [lo, hi]; a float is refused, even 40.0."""

    def check(value: Any) -> int:
        if (isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral)
                or not lo <= value <= hi):
            raise _Invalid(f"expected an integer in [{lo}, {hi}], got {_show(value)}")
        return int(value)

    check.schema = {"type": "integer", "minimum": lo, "maximum": hi}
    return check


_finite = _number()
_non_negative = _number(0.0)
_positive = _number(0.0, lo_open=True)
# Colours and factors are bounded so that their products (albedo × colour × intensity, the
# ambient and background terms, summed over lights) stay finite in float32 and fp16 buffers.
def _capped(base: Callable[[Any], float], cap: float, why: str) -> Callable[[Any], float]:
    """``base`` with an upper limit reported on its own (the lower one keeps its message)."""

    def check(value: Any) -> float:
        x = base(value)
        if x > cap:
            raise _Invalid(f"expected at most {cap:g} ({why}), got {_show(value)}")
        return x

    check.desc = base.desc
    check.schema = {**base.schema, "maximum": cap}
    return check


_reflectance = _capped(_non_negative, 1e3, "so lighting stays finite in float32")
_radiance = _capped(_non_negative, 1e4, "so lighting stays finite in float32")


def _vector(n: int, element: Callable[[Any], float] = _finite) -> Callable[[Any], tuple]:
    """A validator for a list of n numbers, each checked by `element`."""

    def check(value: Any) -> tuple[float, ...]:
        if isinstance(value, np.ndarray):
            value = value.tolist() if value.ndim == 1 else value
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise _Invalid(f"expected a list of {n} numbers ({element.desc} each), "
                           f"got {_show(value)}")
        out = []
        for i, item in enumerate(value):
            try:
                out.append(element(item))
            except _Invalid as e:
                raise _Invalid(e.what, f"[{i}]") from None
        return tuple(out)

    check.schema = {"type": "array", "items": element.schema, "minItems": n, "maxItems": n}
    return check


def _boolean(value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _Invalid(f"expected true or false, got {_show(value)}")
    return bool(value)


def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise _Invalid(f"expected a string, got {_show(value)}")
    return value


_boolean.schema = {"type": "boolean"}
_string.schema = {"type": "string"}


def _choice(*options: str) -> Callable[[Any], str]:
    def check(value: Any) -> str:
        if value not in options:
            listed = ", ".join(f"'{o}'" for o in options)
            hint = _suggest(value, options) if isinstance(value, str) else ""
            raise _Invalid(f"expected one of {listed}, got {_show(value)}{hint}")
        return value

    check.schema = {"enum": list(options)}
    return check


def _matrix4(value: Any) -> np.ndarray:
    """A finite, invertible affine 4×4 matrix as a read-only float64 array."""
    expected = "expected an invertible affine 4x4 matrix (4 rows of 4 numbers, last row 0,0,0,1)"
    if isinstance(value, np.ndarray):
        if value.shape != (4, 4) or value.dtype.kind not in "iuf":
            raise _Invalid(f"{expected}, got an array of shape {value.shape} of {value.dtype}")
        m = value.astype(np.float64)
        bad = np.argwhere(~np.isfinite(m))
        if len(bad):
            i, j = bad[0]
            raise _Invalid(f"expected a finite number, got {_show(float(m[i, j]))}", f"[{i}][{j}]")
    else:
        if not isinstance(value, (list, tuple)) or len(value) != 4:
            raise _Invalid(f"{expected}, got {_show(value)}")
        row_check = _vector(4)
        rows = []
        for i, row in enumerate(value):
            try:
                rows.append(row_check(row))
            except _Invalid as e:
                raise _Invalid(e.what, f"[{i}]{e.suffix}") from None
        m = np.array(rows, dtype=np.float64)
    if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0), rtol=0.0, atol=1e-9):
        raise _Invalid(f"{expected}, got last row {_show(m[3].tolist())}", "[3]")
    singular = np.linalg.svd(m[:3, :3], compute_uv=False)
    if not singular[0] > 0.0 or singular[-1] / singular[0] < 1e-9:
        raise _Invalid(f"{expected}, got a singular matrix (a zero or degenerate scale)")
    m.setflags(write=False)
    return m


# Singularity is beyond a schema; the last row is exact there (the loader allows 1e-9).
_matrix4.schema = {"type": "array", "minItems": 4,
                   "prefixItems": [_vector(4).schema] * 3 + [{"const": [0, 0, 0, 1]}],
                   "items": False}


def _texture(value: Any) -> np.ndarray | None:
    """None, or an H×W×4 uint8 RGBA array (sRGB-encoded, row 0 = top), read-only."""
    if value is None:
        return None
    if isinstance(value, Image.Image):
        value = np.asarray(value.convert("RGBA"))
    if not isinstance(value, np.ndarray) or value.dtype != np.uint8:
        raise _Invalid("expected None, a PIL image or a uint8 array (H×W, H×W×3 or H×W×4), "
                       f"got {type(value).__name__}")
    if value.ndim == 2:
        value = value[:, :, None]
    if value.ndim != 3 or value.shape[2] not in (1, 2, 3, 4) or 0 in value.shape:
        raise _Invalid(f"expected a non-empty H×W×C uint8 image with 1 to 4 channels, "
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


class _Field:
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
                            "'schema' attribute or pass file=... to its _Field") from None


def _file_keys(cls: type, exclude: tuple[str, ...] = ()) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(required, optional) scene-file keys of a class's fields, in its constructor's
    order: a parameter without a default is required."""
    params = inspect.signature(cls.__init__).parameters
    keys = [k for k in params if k in cls._fields and k not in exclude
            and getattr(cls._fields[k], "file", None) is not False]
    return (tuple(k for k in keys if params[k].default is inspect.Parameter.empty),
            tuple(k for k in keys if params[k].default is not inspect.Parameter.empty))


# --------------------------------------------------------------------------- base


class Versioned:
    """Validated fields, each assignment stamping ``version`` from a global counter.

    Subclasses list their fields in ``_fields`` (name -> validator) and may check
    relations between fields in ``_check``. Assigning anything else is an error, so a
    misspelt field name cannot be silently ignored.
    """

    _fields: ClassVar[dict[str, Callable[[Any], Any]]] = {}
    version: int

    def __init__(self, **values: Any):
        object.__setattr__(self, "version", 0)
        self.update(**values)

    def __setattr__(self, name: str, value: Any) -> None:
        if name.startswith("_"):
            object.__setattr__(self, name, value)
        else:
            self.update(**{name: value})

    def update(self, **values: Any) -> None:
        """Set several fields at once (validated together, one version stamp)."""
        owner = type(self).__name__
        for name in values:
            if name not in self._fields:
                raise AttributeError(f"{owner} has no settable field '{name}'"
                                     f"{_suggest(name, self._fields)}")
        new = {}
        field = ""
        try:
            for name, value in values.items():
                field = name
                new[name] = self._fields[name](value)
            self._check({**{k: getattr(self, k) for k in self._fields if k not in new}, **new}
                        if len(new) < len(self._fields) else new)
        except _Invalid as e:
            raise FieldError(owner, e.field or field, e.what, e.suffix) from None
        for name, value in new.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "version", _stamp())

    def _check(self, values: dict[str, Any]) -> None:
        """Check relations between fields; raise _Invalid(..., field=name) if broken."""

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={getattr(self, k)!r}" for k in self._fields
                           if not isinstance(getattr(self, k), np.ndarray))
        return f"{type(self).__name__}({fields})"


# --------------------------------------------------------------------------- transforms


def euler_matrix(degrees_xyz=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotation by Euler degrees applied X then Y then Z: R = Rz @ Ry @ Rx (column vectors)."""
    try:
        rx, ry, rz = np.radians(_vector(3)(degrees_xyz))
    except _Invalid as e:
        raise FieldError("euler_matrix", "degrees_xyz", e.what, e.suffix) from None
    # pyrr's matrix33 rotations (radians) act on column vectors, as rawk's matrices do.
    return (matrix33.create_from_z_rotation(rz, dtype=np.float64)
            @ matrix33.create_from_y_rotation(ry, dtype=np.float64)
            @ matrix33.create_from_x_rotation(rx, dtype=np.float64))


def _scale(value: Any) -> Vec3:
    s = (_finite(value),) * 3 if isinstance(value, numbers.Real) else _vector(3)(value)
    if 0.0 in s:
        raise _Invalid(f"expected a non-zero scale, got {_show(value)}")
    return s


_non_zero = {"type": "number", "not": {"const": 0}}
_scale.schema = {"anyOf": [_non_zero, {"type": "array", "items": _non_zero,
                                       "minItems": 3, "maxItems": 3}]}

# The parameters of transform_matrix, which are a scene file's "transform" keys.
_TRANSFORM_FIELDS = {
    "translation": _Field(_vector(3), "Where the mesh's origin goes.", "m"),
    "rotation": _Field(_vector(3), "Euler angles about x, then y, then z (fixed axes).",
                       "degrees"),
    "scale": _Field(_scale, "Uniform scale, or [x, y, z] along the mesh's own axes; a "
                    "negative factor mirrors."),
}


def transform_matrix(translation=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0),
                     scale: float | Any = 1.0) -> np.ndarray:
    """The 4×4 matrix T @ R @ S: scale, then rotate (Euler degrees, X then Y then Z), then move."""
    values = {}
    for field, value in (("translation", translation), ("rotation", rotation), ("scale", scale)):
        try:
            values[field] = _TRANSFORM_FIELDS[field](value)
        except _Invalid as e:
            raise FieldError("transform", field, e.what, e.suffix) from None
    t, r, s = values["translation"], values["rotation"], values["scale"]
    m = np.eye(4)
    m[:3, :3] = euler_matrix(r) * np.asarray(s)  # R @ diag(s) scales the columns
    m[:3, 3] = t
    return m


# --------------------------------------------------------------------------- camera

# OpenCV's camera axes (x right, y down, z forward) are OpenGL's (x right, y up, looking
# down -z) with y and z negated: the same diagonal converts a pose either way.
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
CONVENTIONS = ("opencv", "opengl")
PROJECTIONS = ("perspective", "orthographic")


def _intrinsics(value: Any) -> np.ndarray | None:
    """None, or a pinhole K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] as a read-only array."""
    if value is None:
        return None
    expected = "expected a 3x3 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
    rows = value.tolist() if isinstance(value, np.ndarray) and value.ndim == 2 else value
    if not isinstance(rows, (list, tuple)) or len(rows) != 3:
        raise _Invalid(f"{expected}, got {_show(value)}")
    k = []
    for i, row in enumerate(rows):
        try:
            k.append(_vector(3)(row))
        except _Invalid as e:
            raise _Invalid(e.what, f"[{i}]{e.suffix}") from None
    k = np.array(k, np.float64)
    for (i, j), want in {(0, 1): 0.0, (1, 0): 0.0, (2, 0): 0.0, (2, 1): 0.0, (2, 2): 1.0}.items():
        if k[i, j] != want:
            what = " (skew is not supported)" if (i, j) == (0, 1) else ""
            raise _Invalid(f"expected {want:g}{what}, got {_show(k[i, j])}", f"[{i}][{j}]")
    for i, name in ((0, "fx"), (1, "fy")):
        if not k[i, i] > 0.0:
            raise _Invalid(f"expected a focal length {name} > 0 (pixels), got {_show(k[i, i])}",
                           f"[{i}][{i}]")
    k.setflags(write=False)
    return k


_intrinsics.schema = {"$comment": "3×3 matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], fx and fy > 0",
                      "type": "array", "minItems": 3, "maxItems": 3,
                      "prefixItems": [{"type": "array", "minItems": 3, "maxItems": 3,
                                       "prefixItems": [{"type": "number", "exclusiveMinimum": 0},
                                                       {"const": 0}, {"type": "number"}]},
                                      {"type": "array", "minItems": 3, "maxItems": 3,
                                       "prefixItems": [{"const": 0},
                                                       {"type": "number", "exclusiveMinimum": 0},
                                                       {"type": "number"}]},
                                      {"const": [0, 0, 1]}]}


def _pose(value: Any, convention: str) -> tuple[Vec3, Vec3, Vec3]:
    """(position, target, up) of a rigid cam_to_world matrix in ``convention``."""
    m = _matrix4(value)
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), rtol=0.0, atol=1e-6) or np.linalg.det(r) < 0.0:
        raise _Invalid("expected a rigid pose (a rotation and a translation: orthonormal "
                       "columns, determinant +1, no scale)")
    if convention == "opencv":
        m = m @ _CV_TO_GL
    position = m[:3, 3]
    # The look-at of (position, position + forward, camera y) rebuilds this rotation.
    return tuple(position), tuple(position - m[:3, 2]), tuple(m[:3, 1])


class Camera(Versioned):
    """A pinhole or orthographic camera.

    Placed by look-at (``position``, ``target``, ``up``) or by a camera-to-world pose
    (:meth:`from_pose`, :meth:`from_intrinsics`, :meth:`orthographic`, which turn the pose
    into the same three fields). Its projection is one of: perspective with the vertical
    field of view ``fov_y`` (degrees, square pixels); perspective from intrinsics ``K``
    (pixels, OpenCV's convention: the centre of the top-left pixel is (0, 0)), for the
    render's width and height; orthographic with ``view_height`` world units from the
    bottom to the top edge of the image (the width follows the aspect ratio).
    """

    _fields = {
        "position": _Field(_vector(3), "The eye point.", "m",
                           default="**required**, unless `cam_to_world` places the camera"),
        "target": _Field(_vector(3), "The point looked at; not `position`.", "m",
                         default="**required**, unless `cam_to_world` places the camera"),
        "up": _Field(_vector(3), "The direction that is up in the picture; any length, not "
                     "parallel to `target` − `position`."),
        "fov_y": _Field(_number(0.0, 180.0, lo_open=True, hi_open=True),
                        "Vertical field of view; the horizontal one follows from the frame's "
                        "aspect ratio.", "degrees"),
        "near": _Field(_positive, "Distance to the near clipping plane.", "m"),
        "far": _Field(_positive, "Distance to the far clipping plane; more than `near`.", "m"),
        "projection": _Field(_choice(*PROJECTIONS), "`perspective` (by `fov_y`, or by `K`) or "
                             "`orthographic` (by `view_height`)."),
        "K": _Field(_intrinsics, "Pinhole intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in "
                    "pixels of the rendered size, OpenCV's convention (the centre of the top-left "
                    "pixel is (0, 0)); replaces `fov_y`. No skew.", "pixels",
                    default="none: `fov_y` sets the projection"),
        "view_height": _Field(_positive, "Height of the orthographic view, bottom to top edge "
                              "(the width follows the aspect ratio).", "m"),
    }
    position: Vec3
    target: Vec3
    up: Vec3
    fov_y: float
    near: float
    far: float
    projection: str
    K: np.ndarray | None
    view_height: float

    def __init__(self, position, target, up=(0.0, 1.0, 0.0), fov_y: float = 50.0,
                 near: float = 0.05, far: float = 100.0, projection: str = "perspective",
                 K: Any = None, view_height: float = 2.0):
        super().__init__(position=position, target=target, up=up, fov_y=fov_y, near=near, far=far,
                         projection=projection, K=K, view_height=view_height)

    @classmethod
    def from_pose(cls, cam_to_world, convention: str = "opencv", **fields: Any) -> Camera:
        """A camera placed by a rigid 4×4 camera-to-world matrix: ``"opencv"`` (x right, y
        down, z forward) or ``"opengl"`` (x right, y up, looking down −z) camera axes."""
        try:
            convention = _choice(*CONVENTIONS)(convention)
        except _Invalid as e:
            raise FieldError(cls.__name__, "convention", e.what) from None
        try:
            position, target, up = _pose(cam_to_world, convention)
        except _Invalid as e:
            raise FieldError(cls.__name__, "cam_to_world", e.what, e.suffix) from None
        return cls(position=position, target=target, up=up, **fields)

    @classmethod
    def from_intrinsics(cls, K, cam_to_world, convention: str = "opencv", near: float = 0.05,
                        far: float = 100.0) -> Camera:
        """A pinhole camera from K (fx ≠ fy and any principal point allowed) and a pose."""
        return cls.from_pose(cam_to_world, convention, K=K, near=near, far=far)

    @classmethod
    def orthographic(cls, view_height: float, position=None, target=None, up=(0.0, 1.0, 0.0),
                     cam_to_world=None, convention: str = "opencv", near: float = 0.05,
                     far: float = 100.0) -> Camera:
        """An orthographic camera ``view_height`` world units tall, by look-at or a pose."""
        fields = dict(projection="orthographic", view_height=view_height, near=near, far=far)
        if cam_to_world is not None:
            if position is not None or target is not None:
                raise FieldError(cls.__name__, "cam_to_world",
                                 "expected either cam_to_world or position/target, got both")
            return cls.from_pose(cam_to_world, convention, **fields)
        return cls(position=position, target=target, up=up, **fields)

    def _check(self, v: dict[str, Any]) -> None:
        if not v["far"] > v["near"]:
            raise _Invalid(f"expected a number > near ({v['near']:g}), got {v['far']:g}",
                           field="far")
        if v["K"] is not None and v["projection"] != "perspective":
            raise _Invalid("expected no K with an orthographic projection (K is a pinhole's)",
                           field="K")
        # Plain float arithmetic: numpy's overhead on 3-vectors dominated validating job lines.
        t, p = v["target"], v["position"]
        fx, fy, fz = t[0] - p[0], t[1] - p[1], t[2] - p[2]
        if not (fx or fy or fz):
            raise _Invalid(f"expected a point different from position, got {_show(v['target'])}",
                           field="target")
        ux, uy, uz = v["up"]
        if not (ux or uy or uz):
            raise _Invalid("expected a non-zero direction, got [0, 0, 0]", field="up")
        cross = math.hypot(fy * uz - fz * uy, fz * ux - fx * uz, fx * uy - fy * ux)
        sine = cross / math.hypot(fx, fy, fz) / math.hypot(ux, uy, uz)
        if not sine >= 1e-6:
            raise _Invalid(f"expected a direction not parallel to the view direction "
                           f"(target - position), got {_show(v['up'])}", field="up")

    def view_matrix(self) -> np.ndarray:
        """World → view (OpenGL look-at; the camera looks down −z)."""
        # pyrr's matrix44 is laid out for row vectors (v @ M): transposed for M @ v.
        return np.ascontiguousarray(matrix44.create_look_at(
            self.position, self.target, self.up, dtype=np.float64).T)

    def cam_to_world(self, convention: str = "opencv") -> np.ndarray:
        """The rigid 4×4 camera-to-world pose, camera axes as ``convention`` names them."""
        convention = _choice(*CONVENTIONS)(convention)
        m = np.linalg.inv(self.view_matrix())
        return m @ _CV_TO_GL if convention == "opencv" else m

    def world_to_cam(self, convention: str = "opencv") -> np.ndarray:
        """The inverse of :meth:`cam_to_world`."""
        return np.linalg.inv(self.cam_to_world(convention))

    def intrinsics(self, width: int, height: int) -> np.ndarray | None:
        """K of this camera at ``width`` × ``height`` pixels (OpenCV's pixel convention);
        None for an orthographic camera."""
        if self.projection == "orthographic":
            return None
        if self.K is not None:
            return np.array(self.K)
        f = height / (2.0 * math.tan(math.radians(self.fov_y) / 2.0))
        return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])

    def projection_matrix(self, aspect: float, size: tuple[int, int] | None = None) -> np.ndarray:
        """View → clip (OpenGL, depth mapped to [−1, 1], +y the image's top); aspect =
        width/height. A camera with ``K`` needs the image ``size`` (width, height)."""
        try:
            aspect = _positive(aspect)
        except _Invalid as e:
            raise FieldError("Camera.projection_matrix", "aspect", e.what) from None
        n, f = self.near, self.far
        # pyrr lays out its matrices for row vectors (v @ M): each is transposed for M @ v.
        if self.projection == "orthographic":
            half_h = self.view_height / 2.0
            m = matrix44.create_orthogonal_projection(-half_h * aspect, half_h * aspect, -half_h,
                                                      half_h, n, f, dtype=np.float64)
        elif self.K is None:
            m = matrix44.create_perspective_projection(self.fov_y, aspect, n, f, dtype=np.float64)
        else:
            if size is None:
                raise FieldError("Camera.projection_matrix", "size",
                                 "expected the image (width, height): K is in pixels")
            w, h = size
            (fx, _, cx), (_, fy, cy), _ = self.K
            # The near plane's edges: pixel u's centre is window x = u + 0.5, so the image's
            # left edge lies cx + 0.5 pixels left of the principal point (OpenCV's pixels).
            m = matrix44.create_perspective_projection_from_bounds(
                -n * (cx + 0.5) / fx, n * (w - cx - 0.5) / fx,
                -n * (h - cy - 0.5) / fy, n * (cy + 0.5) / fy, n, f, dtype=np.float64)
        return np.ascontiguousarray(m.T)

    def metadata(self, width: int, height: int) -> dict[str, Any]:
        """What a dataset frame records of this camera (JSON-ready, conventions named)."""
        k = self.intrinsics(width, height)
        return {
            "projection": self.projection,
            "width": width, "height": height, "near": self.near, "far": self.far,
            "K": None if k is None else k.tolist(),
            "view_height": self.view_height if self.projection == "orthographic" else None,
            "cam_to_world": {c: self.cam_to_world(c).tolist() for c in CONVENTIONS},
            "world_to_cam": {c: self.world_to_cam(c).tolist() for c in CONVENTIONS},
            "projection_matrix_opengl": self.projection_matrix(width / height,
                                                               (width, height)).tolist(),
            "pixel_convention": "OpenCV: the centre of the top-left pixel is (0, 0), "
                                "x right, y down",
        }


# Scene-file and job-line camera keys besides the Camera fields: a pose that places it.
POSE_FIELDS = {
    "cam_to_world": _Field(_matrix4, "Rigid camera-to-world pose (4×4, row-major), in place of "
                           "`position`/`target`/`up`.", "m",
                           default="none: `position` and `target` place the camera"),
    "convention": _Field(_choice(*CONVENTIONS), "Camera axes of `cam_to_world`: `opencv` (x "
                         "right, y down, z forward) or `opengl` (x right, y up, looking down "
                         "−z); only with `cam_to_world`.", default="opencv"),
}
CAMERA_KEYS = tuple(Camera._fields) + tuple(POSE_FIELDS)


def camera_from_spec(spec: Mapping[str, Any], base: Camera | None = None) -> Camera:
    """A Camera from scene-file/job-line keys over ``base``'s fields (its placement is
    replaced whole by a ``cam_to_world``); FieldErrors name the key."""
    spec = dict(spec)
    if "convention" in spec and "cam_to_world" not in spec:
        raise FieldError("camera", "convention", "expected it only with 'cam_to_world'")
    if "cam_to_world" in spec:
        placed = [k for k in ("position", "target", "up") if k in spec]
        if placed:
            raise FieldError("camera", placed[0], "expected either 'cam_to_world' or "
                             "'position'/'target'/'up', got both")
        try:
            convention = _choice(*CONVENTIONS)(spec.pop("convention", "opencv"))
        except _Invalid as e:
            raise FieldError("camera", "convention", e.what) from None
        try:
            position, target, up = _pose(spec.pop("cam_to_world"), convention)
        except _Invalid as e:
            raise FieldError("camera", "cam_to_world", e.what, e.suffix) from None
        spec.update(position=position, target=target, up=up)
    # A base's intrinsics do not carry over to an orthographic camera, nor past a new fov_y.
    drop_k = spec.get("projection") == "orthographic" or ("fov_y" in spec and "K" not in spec)
    if base is not None:
        # A copy of the (valid) base with only the given keys validated: a batch of 100,000
        # job lines builds one camera per line.
        unknown = [k for k in spec if k not in Camera._fields]
        if unknown:
            raise FieldError("Camera", unknown[0], f"unknown camera field; expected one of "
                             f"{', '.join(CAMERA_KEYS)}")
        camera = object.__new__(Camera)
        camera.__dict__.update(base.__dict__)   # its version is stamped anew by update()
        camera.update(**({"K": None} if drop_k and "K" not in spec else {}), **spec)
        return camera
    fields = dict(spec)
    for key in ("position", "target"):
        if key not in fields:
            raise SceneError(f"camera: missing required key '{key}' (or give 'cam_to_world')")
    return Camera(**fields)


# --------------------------------------------------------------------------- material


def _specular(value: Any) -> float | Vec3:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return _reflectance(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return _vector(3, _reflectance)(value)
    raise _Invalid(f"expected a number >= 0 or a list of 3 numbers >= 0, got {_show(value)}")


_specular.schema = {"anyOf": [_reflectance.schema, _vector(3, _reflectance).schema]}


class Material(Versioned):
    """Surface parameters of the shading model.

    The effective albedo is ``albedo`` × ``texture`` (decoded sRGB → linear, sampled at the
    geometry's texcoords, v = 0 at the image's bottom row) × the geometry's vertex colours.
    ``texture`` is an H×W×4 uint8 RGBA array, sRGB-encoded, row 0 the top row (as files
    store it), read-only and shared between materials loaded from the same file.
    """

    _fields = {
        "albedo": _Field(_vector(3, _reflectance), "Diffuse reflectance, times the texture "
                         "and the mesh's vertex colours.", "linear RGB"),
        "specular": _Field(_specular, "Specular reflectance: one number (grey) or a colour.",
                           "linear RGB"),
        "specular_power": _Field(_capped(_non_negative, 1e6, "the shader clamps to 65504"), "Exponent of the Blinn-Phong highlight: "
                                 "larger is smaller and sharper."),
        "kind": _Field(_choice("opaque", *SCREEN_SPACE_KINDS, "transparent"),
                       "`opaque`; `skin`: opaque, with screen-space subsurface scattering "
                       "(the `sss.*` settings); `transparent`: blended over what is behind it "
                       "with `opacity` (the `transparency` setting)."),
        "opacity": _Field(_number(0.0, 1.0), "Coverage of a `transparent` material (1 hides "
                          "what is behind); other kinds ignore it."),
        "texture": _Field(_texture, "Image file multiplying `albedo` (decoded from sRGB; "
                          "alpha ignored), relative to the scene file; any format Pillow "
                          "reads.", file={"type": "string"}, default="none"),
        # A scene file names a material by its key in "materials".
        "name": _Field(_string, "The material's name.", file=False),
    }
    albedo: Vec3
    specular: float | Vec3
    specular_power: float
    kind: str
    opacity: float
    texture: np.ndarray | None
    name: str

    def __init__(self, albedo=(0.5, 0.5, 0.5), specular: float | Any = 0.0,
                 specular_power: float = 16.0, kind: str = "opaque", opacity: float = 1.0,
                 texture: Any = None, name: str = ""):
        super().__init__(albedo=albedo, specular=specular, specular_power=specular_power,
                         kind=kind, opacity=opacity, texture=texture, name=name)

    @property
    def specular_rgb(self) -> Vec3:
        """Specular colour as RGB (a scalar specular is grey)."""
        s = self.specular
        return (s, s, s) if isinstance(s, float) else s


# --------------------------------------------------------------------------- lights


class Light(Versioned):
    """Base of the light types: an ellipsoidal volume with ``radii`` around ``position``."""

    position: Vec3
    color: Vec3
    intensity: float
    shadows: bool
    radii: Vec3

    def rotation_matrix(self) -> np.ndarray:
        """3×3 rotation of the light's ellipsoid (its local axes in world space)."""
        raise NotImplementedError


_LIGHT_FIELDS = {
    "position": _Field(_vector(3), "Centre of the light's volume.", "m"),
    "color": _Field(_vector(3, _reflectance), "Colour of the light.", "linear RGB"),
    "intensity": _Field(_radiance, "Factor on `color` (see Shading model)."),
    "shadows": _Field(_boolean, "Whether the light casts shadows (a cube shadow map; the "
                      "`shadow.*` settings)."),
}


class PointLight(Light):
    """A spherical light volume of ``radius``: attenuation reaches zero at the sphere."""

    _fields = {**_LIGHT_FIELDS, "radius": _Field(_positive, "Radius of the light's sphere: "
                                                 "its light fades to zero there.", "m")}
    radius: float

    def __init__(self, position, color=(1.0, 1.0, 1.0), intensity: float = 1.0,
                 radius: float = 1.0, shadows: bool = False):
        super().__init__(position=position, color=color, intensity=intensity, radius=radius,
                         shadows=shadows)

    @property
    def radii(self) -> Vec3:
        return (self.radius,) * 3

    def rotation_matrix(self) -> np.ndarray:
        return np.eye(3)


class EllipsoidLight(Light):
    """An ellipsoidal light volume: ``radii`` along its local axes, turned by Euler ``rotation``."""

    _fields = {
        **_LIGHT_FIELDS,
        "radii": _Field(_vector(3, _positive), "Semi-axes of the ellipsoid along its own x, y "
                        "and z axes: its light fades to zero at its surface.", "m"),
        "rotation": _Field(_vector(3), "Euler angles of the ellipsoid's axes, about x, then y, "
                           "then z (fixed axes).", "degrees"),
    }
    radii: Vec3
    rotation: Vec3

    def __init__(self, position, radii=(1.0, 1.0, 1.0), rotation=(0.0, 0.0, 0.0),
                 color=(1.0, 1.0, 1.0), intensity: float = 1.0, shadows: bool = False):
        super().__init__(position=position, radii=radii, rotation=rotation, color=color,
                         intensity=intensity, shadows=shadows)

    def rotation_matrix(self) -> np.ndarray:
        return euler_matrix(self.rotation)


# --------------------------------------------------------------------------- mesh instance


def _material_or_none(value: Any) -> Material | None:
    if value is not None and not isinstance(value, Material):
        raise _Invalid(f"expected a Material or None, got {type(value).__name__}")
    return value


# Instance ids are int32 in the instance output, where -1 marks pixels that hit nothing.
INSTANCE_ID_MAX = 2**31 - 1


def _instance_id(value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) \
            or not 0 <= value <= INSTANCE_ID_MAX:
        raise _Invalid(f"expected an integer in [0, {INSTANCE_ID_MAX}], got {_show(value)}")
    return int(value)


_instance_id.schema = {"type": "integer", "minimum": 0, "maximum": INSTANCE_ID_MAX}




class MeshInstance(Versioned):
    """Parts of one mesh placed in the scene.

    A part's world matrix is ``transform @ part.transform``. ``material`` overrides every
    part's own material; None keeps them. ``id`` is the instance's value in the
    ``instance`` output (unique in its scene), ``label`` its class in the ``semantic`` one.
    """

    _fields = {
        "transform": _Field(_matrix4, "Placement of the mesh in the world (see Transform).",
                            file={"$ref": "#/$defs/transform"}, default="identity"),
        "material": _Field(_material_or_none, "The name of a material in `materials`, or a "
                           "material object; replaces the material of every part.",
                           file={"anyOf": [{"type": "string"}, {"$ref": "#/$defs/material"}]},
                           default="a primitive: the default material (every material key at "
                                   "its default); a model file: its own materials"),
        "dynamic": _Field(_boolean, "Marks a mesh the application moves; kept on the "
                          "MeshInstance, rendering does not depend on it."),
        "name": _Field(_string, "The mesh's name in statistics and messages.",
                       default="the primitive's name, or the model file's name without "
                               "its extension"),
        "id": _Field(_instance_id, "The mesh's value in the `instance` output; unique in the "
                     "scene.", default="its index in `meshes`"),
        "label": _Field(_string, "The mesh's class; the `semantic` output numbers the labels "
                        "1, 2, … in sorted order (0: no label).", default="no label"),
    }
    transform: np.ndarray
    material: Material | None
    dynamic: bool
    name: str
    id: int
    label: str

    def __init__(self, parts, transform=None, material: Material | None = None,
                 dynamic: bool = False, name: str = "mesh", id: int = 0, label: str = ""):
        parts = tuple(parts)
        if not parts or not all(isinstance(p, meshes.Part) for p in parts):
            raise SceneError(f"mesh '{name}': expected a non-empty list of Part, got {parts!r:.80}")
        object.__setattr__(self, "_parts", parts)
        super().__init__(transform=np.eye(4) if transform is None else transform,
                         material=material, dynamic=dynamic, name=name, id=id, label=label)

    @property
    def parts(self) -> tuple[meshes.Part, ...]:
        return self._parts

    def part_materials(self) -> list[Material]:
        """The material each part is drawn with."""
        return [p.material if self.material is None else self.material for p in self._parts]

    def bounds(self) -> np.ndarray:
        """World-space (2, 3) min/max of the parts' transformed bounding boxes."""
        corners = []
        for part in self._parts:
            lo, hi = part.geometry.bounds
            box = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
            corners.append(box @ (self.transform @ part.transform).T)
        pts = np.concatenate(corners)[:, :3]
        return np.array([pts.min(axis=0), pts.max(axis=0)])


# --------------------------------------------------------------------------- scene


def _camera_or_none(value: Any) -> Camera | None:
    if value is not None and not isinstance(value, Camera):
        raise _Invalid(f"expected a Camera or None (auto-frame), got {type(value).__name__}")
    return value


def _settings_field(value: Any) -> dict[str, Any]:
    """Dotted-key overrides, checked (and flattened, parsed) by rawk.settings."""
    return validate_overrides({} if value is None else value, "Scene.settings")


# Auto-framing looks from the front (+z) and above, at the bounds' sphere with a margin.
_VIEW_DIRECTION = np.array([0.0, 0.5, 1.0]) / math.sqrt(1.25)
_FRAME_MARGIN = 1.05


def _direction(azimuth: float, elevation: float) -> np.ndarray:
    """A unit vector `azimuth` degrees right of the front (+z), `elevation` degrees up."""
    az, el = math.radians(azimuth), math.radians(elevation)
    return np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])


# Scene.for_model's three-point rig: (direction from the model, colour, strength).
_LIGHT_RIG = (
    (_direction(40.0, 40.0), (1.0, 0.96, 0.9), 1.0),     # key: front right, above; warm
    (_direction(-50.0, 15.0), (0.9, 0.95, 1.0), 0.35),   # fill: front left, low; cool
    (_direction(160.0, 50.0), (1.0, 1.0, 1.0), 0.6),     # rim: behind, high
)


def _bounding_sphere(bounds: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the sphere through the corners of a (2, 3) min/max box."""
    return bounds.mean(axis=0), float(np.linalg.norm(bounds[1] - bounds[0])) / 2.0


class Scene(Versioned):
    """Meshes, lights, a camera and the scene-wide colours and setting overrides.

    ``version`` changes when a scene field is assigned; ``structure_version`` when a mesh
    or light is added or removed. Objects in the scene carry their own versions.
    """

    _fields = {
        "camera": _Field(_camera_or_none, "The camera that renders the scene.",
                         file={"$ref": "#/$defs/camera"},
                         default="framed to fit the meshes (see Camera)"),
        "ambient": _Field(_vector(3, _radiance), "Light reaching every surface from "
                          "everywhere, times its albedo.", "linear RGB"),
        "background": _Field(_vector(3, _radiance), "Radiance where no mesh is hit.",
                             "linear RGB"),
        "settings": _Field(_settings_field, "Setting overrides, by dotted key or nested by group.",
                           file={"$ref": "#/$defs/settings"}, default="{} (the preset's)"),
    }
    camera: Camera | None
    ambient: Vec3
    background: Vec3
    settings: dict[str, Any]
    structure_version: int

    def __init__(self, camera: Camera | None = None, ambient=(0.0, 0.0, 0.0),
                 background=(0.0, 0.0, 0.0), settings: Mapping[str, Any] | None = None):
        object.__setattr__(self, "_meshes", [])
        object.__setattr__(self, "_lights", [])
        object.__setattr__(self, "structure_version", _stamp())
        super().__init__(camera=camera, ambient=ambient, background=background, settings=settings)

    @property
    def meshes(self) -> tuple[MeshInstance, ...]:
        return tuple(self._meshes)

    @property
    def lights(self) -> tuple[Light, ...]:
        return tuple(self._lights)

    def add_mesh(self, mesh_or_path, material: Material | None = None, transform=None,
                 dynamic: bool = False, name: str | None = None, id: int | None = None,
                 label: str = "") -> MeshInstance:
        """Add a Geometry, trimesh Trimesh/Scene, mesh file path (relative to the cwd) or Parts.
        ``id`` (unique in the scene) defaults to the mesh's index in :attr:`meshes`, or the
        smallest free id when another mesh already has that one."""
        if isinstance(mesh_or_path, meshes.Geometry):
            parts = [meshes.Part(mesh_or_path, Material(name="default"), np.eye(4))]
            default_name = mesh_or_path.name
        elif isinstance(mesh_or_path, (trimesh.Trimesh, trimesh.Scene)):
            parts = meshes.parts_from_trimesh(mesh_or_path)
            default_name = "mesh"
        elif isinstance(mesh_or_path, (str, Path)):
            parts = meshes.load_mesh_file(mesh_or_path)
            default_name = Path(mesh_or_path).stem
        elif isinstance(mesh_or_path, (list, tuple)):
            parts, default_name = list(mesh_or_path), "mesh"
        else:
            raise SceneError("add_mesh: expected a Geometry, trimesh.Trimesh, trimesh.Scene, "
                             f"file path or list of Part, got {type(mesh_or_path).__name__}")
        taken = {m.id for m in self._meshes}
        if id is None:
            id = len(self._meshes) if len(self._meshes) not in taken else \
                next(i for i in itertools.count() if i not in taken)
        elif id in taken:
            raise SceneError(f"add_mesh: id {id!r} is already the id of a mesh of this scene; "
                             "expected an id unique in the scene")
        instance = MeshInstance(parts, transform=transform, material=material, dynamic=dynamic,
                                name=default_name if name is None else name, id=id, label=label)
        self._append(self._meshes, instance)
        return instance

    def add_light(self, light: Light) -> Light:
        if not isinstance(light, Light):
            raise SceneError(f"add_light: expected a PointLight or EllipsoidLight, "
                             f"got {type(light).__name__}")
        self._append(self._lights, light)
        return light

    def _append(self, items: list, obj: Any) -> None:
        items.append(obj)
        object.__setattr__(self, "structure_version", _stamp())

    def remove(self, obj: MeshInstance | Light) -> None:
        """Take a mesh instance or light out of the scene."""
        for items in (self._meshes, self._lights):
            for i, item in enumerate(items):
                if item is obj:
                    del items[i]
                    object.__setattr__(self, "structure_version", _stamp())
                    return
        raise SceneError(f"remove: {type(obj).__name__} {getattr(obj, 'name', '')!r} is not in "
                         "this scene")

    def _derived(self) -> tuple[frozenset[str], tuple[Light, ...]]:
        # What stages ask of the scene every frame, recomputed only after anything changed.
        stamp = last_stamp()
        if getattr(self, "_derived_stamp", None) != stamp:
            kinds = frozenset(m.kind for inst in self._meshes for m in inst.part_materials())
            casting = tuple(l for l in self._lights if l.shadows and l.intensity > 0 and any(l.color))
            self._derived_value = (kinds, casting)
            self._derived_stamp = stamp
        return self._derived_value

    def check_ids(self) -> None:
        """Raise SceneError when two meshes share an id (an id may be assigned after its
        mesh was added, so renders that write instance ids check again)."""
        seen: dict[int, str] = {}
        for m in self._meshes:
            if m.id in seen:
                raise SceneError(f"mesh ids: '{seen[m.id]}' and '{m.name}' share id {m.id}; "
                                 "expected each mesh's id unique in the scene")
            seen[m.id] = m.name

    def instance_table(self) -> dict[str, Any]:
        """The ``instance`` and ``semantic`` outputs' tables: each mesh's id, name and label,
        and the label ids (1, 2, ... in sorted order; 0 is a mesh without a label)."""
        labels = {label: i + 1 for i, label in enumerate(sorted({m.label for m in self._meshes} - {""}))}
        return {"instances": [{"id": m.id, "name": m.name, "label": m.label} for m in self._meshes],
                "labels": {"": 0, **labels}}

    def material_kinds(self) -> frozenset[str]:
        """The material kinds ("opaque", "transparent", and the screen-space kinds of
        rawk/materials.py: "skin", "marble") the scene's parts are drawn with."""
        return self._derived()[0]

    def shadow_casting_lights(self) -> tuple[Light, ...]:
        """The lights with ``shadows`` on that give any light, in scene order."""
        return self._derived()[1]

    def bounds(self) -> np.ndarray | None:
        """World-space (2, 3) min/max over all meshes (conservative), or None without meshes."""
        if not self._meshes:
            return None
        boxes = np.array([m.bounds() for m in self._meshes])
        return np.array([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def frame_camera(self, fov_y: float = 50.0, aspect: float = 16.0 / 9.0, *,
                     bounds: np.ndarray | None = None,
                     direction: np.ndarray | None = None) -> Camera:
        """A camera from the front (+z) and above (or from ``direction``), aimed at the
        bounds' centre, that fits the bounds' sphere (of ``bounds`` where given) in both the
        vertical and the horizontal field of view at ``aspect``."""
        bounds = self.bounds() if bounds is None else bounds
        if bounds is None:
            return Camera(position=(0.0, 2.0, 6.0), target=(0.0, 1.0, 0.0), fov_y=fov_y)
        view = _VIEW_DIRECTION if direction is None else np.asarray(direction, np.float64)
        centre, radius = _bounding_sphere(bounds)
        radius = max(radius, 1e-6 * max(1.0, float(np.abs(centre).max())))   # a single point
        half_y = math.radians(fov_y) / 2.0
        half = min(half_y, math.atan(aspect * math.tan(half_y)))
        distance = _FRAME_MARGIN * radius / math.sin(half)
        up = (0.0, 1.0, 0.0) if abs(view[1]) < 0.99 else (0.0, 0.0, -1.0)
        # The near plane sits well in front of the sphere (room to orbit or dolly in) but not
        # closer than needed: far/near stays small, so depth precision is fine at any scale.
        return Camera(position=centre + distance * view, target=centre, fov_y=fov_y, up=up,
                      near=max(distance - 2.0 * radius, 1e-3 * radius),
                      far=distance + 2.0 * radius)

    def _robust_view(self) -> tuple[np.ndarray | None, np.ndarray]:
        """Bounds that a few stray vertices do not decide, and a view direction that does not
        see a flat model edge-on, from the meshes' world-space vertices."""
        points = []
        for m in self._meshes:
            for part in m.parts:
                pos = part.geometry.positions
                if len(pos) > 20000:   # a sample is enough for percentiles
                    pos = pos[:: len(pos) // 20000 + 1]
                world = (m.transform @ part.transform)
                points.append(pos.astype(np.float64) @ world[:3, :3].T + world[:3, 3])
        if not points:
            return None, _VIEW_DIRECTION
        pts = np.concatenate(points)
        lo, hi = np.percentile(pts, 2, axis=0), np.percentile(pts, 98, axis=0)
        reach = 2.0 * max(float((hi - lo).max()), 1e-12)
        inside = np.all((pts >= lo - reach) & (pts <= hi + reach), axis=1)
        pts = pts[inside]
        bounds = np.array([pts.min(axis=0), pts.max(axis=0)])
        view = _VIEW_DIRECTION
        if len(pts) >= 3:
            centred = pts - pts.mean(axis=0)
            _, sv, axes = np.linalg.svd(centred[:: max(1, len(centred) // 5000)],
                                        full_matrices=False)
            normal = axes[-1]
            # Flat (its thinnest extent under a tenth of its widest) and seen nearly edge-on
            # from the usual direction: look along its normal instead, tilted a little.
            if sv[0] > 0 and sv[-1] < 0.1 * sv[0] and abs(normal @ view) < 0.5:
                if normal @ view < 0 or (normal @ view == 0 and normal.sum() < 0):
                    normal = -normal
                view = normal + 0.3 * _VIEW_DIRECTION
                view = view / np.linalg.norm(view)
        return bounds, view

    @classmethod
    def for_model(cls, path: str | Path, ambient=(0.03, 0.03, 0.03)) -> Scene:
        """A scene showing one model file: framed by :meth:`frame_camera` (fov 45°, 16:9)
        and lit by a key, a fill and a rim point light scaled to the model's bounds. The
        bounds leave out stray vertices far from the rest (past twice the extent of the
        2nd-98th percentile box), and a flat model is seen from along its normal."""
        check_text(path, "model file", SceneError)
        scene = cls(ambient=ambient)
        scene.add_mesh(path)
        bounds, view = scene._robust_view()
        scene.camera = scene.frame_camera(fov_y=45.0, bounds=bounds, direction=view)
        centre, radius = _bounding_sphere(bounds)
        radius = max(radius, 1e-6 * max(1.0, float(np.abs(centre).max())))
        # Each light sits 2 radii from the centre with a 4-radius volume, so the whole
        # bounding sphere is inside it; its intensity makes strength · albedo the radiance of
        # a surface at the centre facing it (the key: 0.8 albedo -> 0.8 radiance).
        distance, light_radius = 2.0 * radius, 4.0 * radius
        falloff = (1.0 - (distance / light_radius) ** 2) ** 2
        for direction, color, strength in _LIGHT_RIG:
            lum = 0.2126 * color[0] + 0.7152 * color[1] + 0.0722 * color[2]
            scene.add_light(PointLight(position=centre + distance * direction, color=color,
                                       intensity=strength / (falloff * lum),
                                       radius=light_radius))
        return scene

    @classmethod
    def load(cls, path: str | Path, root: str | Path | None = None) -> Scene:
        """Load a JSON scene file; mesh and texture paths are relative to the file.

        ``root``: every file the scene names (meshes, textures) must resolve, symlinks
        followed, inside this folder, as must ``path`` itself: for scenes from others."""
        src = show(path)
        if root is not None:
            path = confined(path, root, "scene file", SceneError)
        raw = read_regular(path, "scene file", _MAX_SCENE_FILE_BYTES, SceneError)
        if raw.count(b",") > MAX_JSON_VALUES:
            raise SceneError(f"{src}: more than {MAX_JSON_VALUES:,} JSON values; expected a "
                             "scene (meshes belong in model files, which paths name)")
        data = parse_json(raw, src)
        del raw
        return cls.from_dict(data, base_dir=Path(path).parent, source=src, root=root)

    @classmethod
    def from_dict(cls, data: Any, base_dir: str | Path = ".", source: str = "<dict>",
                  root: str | Path | None = None) -> Scene:
        """Build a scene from parsed scene-file JSON (see docs/scene-format.md); ``root`` as
        in :meth:`load`."""
        return _Loader(Path(base_dir), source, root).scene(data)


def parse_json(raw: bytes, src: str, where: str = "") -> Any:
    """Parsed JSON text (UTF-8, a BOM allowed), every failure a one-line SceneError:
    invalid bytes, syntax, integers past Python's digit limit, nesting too deep."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise SceneError(f"{src}{where}: expected UTF-8 JSON text, found an invalid byte at "
                         f"offset {e.start}") from None
    try:
        return json.loads(text, object_pairs_hook=_JsonObject.from_pairs)
    except json.JSONDecodeError as e:
        at = f"line {e.lineno} column {e.colno}" if not where else f"column {e.colno}"
        raise SceneError(f"{src}{where}: {at}: invalid JSON: {e.msg}") from None
    except RecursionError:
        raise SceneError(f"{src}{where}: invalid JSON: nested too deeply") from None
    except ValueError as e:   # an integer of thousands of digits (Python's int limit)
        raise SceneError(f"{src}{where}: invalid JSON: {show(e, 100)}") from None


# --------------------------------------------------------------------------- scene file


class _JsonObject(dict):
    """A parsed JSON object that remembers keys it saw twice (json keeps the last one)."""

    duplicates: tuple[str, ...] = ()

    @classmethod
    def from_pairs(cls, pairs: list[tuple[str, Any]]) -> _JsonObject:
        obj = cls(pairs)
        if len(obj) != len(pairs):
            seen: set[str] = set()
            obj.duplicates = tuple(k for k, _ in pairs if k in seen or seen.add(k))
        return obj


class _SceneSettingsError(SceneError, SettingsError):
    """A scene file's "settings" is invalid: both a scene and a settings error."""


def _key_path(path: str, key: str) -> str:
    return f"{path}.{key}" if key.isidentifier() else f"{path}[{json.dumps(key)}]"


# The keys of each object of a scene file, from the fields of the class it builds (what
# rawk.scene_format documents); a key listed here has no field behind it.
_TOP_KEYS = ("rawk_scene",) + _file_keys(Scene)[1] + ("materials", "meshes", "lights")
_CAMERA_KEYS = CAMERA_KEYS
_MATERIAL_KEYS = _file_keys(Material)[1]
_MESH_KEYS = _file_keys(MeshInstance, exclude=("parts",))[1]
_TRANSFORM_KEYS = tuple(inspect.signature(transform_matrix).parameters)
_LIGHT_TYPES = {"point": PointLight, "ellipsoid": EllipsoidLight}
_LIGHT_KEYS = {kind: _file_keys(cls) for kind, cls in _LIGHT_TYPES.items()}


class _Loader:
    """Turns scene-file JSON into a Scene; every error names source, JSON path and expectation."""

    def __init__(self, base_dir: Path, source: str, root: str | Path | None = None):
        self.base_dir, self.source, self.root = base_dir, source, root

    def file(self, rel: str, path: str, what: str) -> str:
        """A file the scene names, relative to its folder: a real file name, inside the root
        when there is one (checked first, so the message tells nothing of files outside)."""
        try:
            check_text(rel, what, SceneError)
            full = os.path.join(self.base_dir, rel)
            return full if self.root is None else confined(full, self.root, what, SceneError)
        except SceneError as e:
            self.fail(path, str(e))

    def fail(self, path: str, what: str):
        raise SceneError(f"{self.source}: {path}: {what}")

    def object(self, value: Any, path: str, required: tuple[str, ...] = (),
               optional: tuple[str, ...] = ()) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(path, f"expected an object, got {_show(value)}")
        allowed = required + optional
        for key in value:
            if key not in allowed:
                listed = ", ".join(f"'{k}'" for k in allowed)
                hint = _suggest(key, allowed) if len(key) < 100 else ""
                self.fail(_key_path(path, show(key, 60)),
                          f"unknown key{hint}; expected one of {listed}")
        for key in required:
            if key not in value:
                self.fail(path, f"missing required key '{key}'")
        return value

    def build(self, make: Callable[..., Any], path: str, **kwargs: Any) -> Any:
        """Call a constructor, mapping its errors to JSON paths: a FieldError to its field
        under `path`, any other SceneError (a mesh left with no valid triangles, say) to
        `path` itself, so every error of a file names the file and where in it."""
        try:
            return make(**kwargs)
        except FieldError as e:
            self.fail(f"{path}.{e.field}{e.suffix}", e.what)
        except SceneError as e:
            self.fail(path, str(e))

    def check(self, validator: Callable[[Any], Any], value: Any, path: str) -> Any:
        try:
            return validator(value)
        except _Invalid as e:
            self.fail(path + e.suffix, e.what)

    def scan(self, data: Any) -> None:
        """Reject NaN/Infinity and duplicate keys anywhere. Depth first with one iterator per
        open container (JSON may nest deeply, and memory stays that of the nesting, not of the
        elements); a value's JSON path is spelled out only when it is reported, from the
        chain of (parent, key) links."""

        def spell(node) -> str:
            keys = []
            while node is not None:
                node, key = node
                keys.append(key)
            out = "$"
            for key in reversed(keys):
                out = f"{out}[{key}]" if isinstance(key, int) else _key_path(out, show(key, 60))
            return out

        def children(value, where):
            if isinstance(value, dict):
                for key in getattr(value, "duplicates", ()):
                    self.fail(spell((where, key)), "duplicate key; expected each key once")
                return ((v, (where, k)) for k, v in value.items())
            return ((v, (where, i)) for i, v in enumerate(value))

        if isinstance(data, float) and not math.isfinite(data):
            self.fail("$", f"expected a finite number, got {_show(data)}")
        if not isinstance(data, (dict, list)):
            return
        stack = [children(data, None)]
        while stack:
            for value, where in stack[-1]:
                if isinstance(value, float):
                    if not math.isfinite(value):
                        self.fail(spell(where), f"expected a finite number, got {_show(value)}")
                elif isinstance(value, (dict, list)):
                    stack.append(children(value, where))
                    break
            else:
                stack.pop()

    def sequence(self, value: Any, path: str) -> list:
        if not isinstance(value, list):
            self.fail(path, f"expected a list, got {_show(value)}")
        return value

    def scene(self, data: Any) -> Scene:
        # The top level's keys first: junk under an unknown key is refused without a walk.
        if isinstance(data, dict):
            for key in getattr(data, "duplicates", ()):
                self.fail(_key_path("$", show(key, 60)), "duplicate key; expected each key once")
        self.object(data, "$", required=("rawk_scene",), optional=_TOP_KEYS[1:])
        self.scan(data)
        top = data
        version = top["rawk_scene"]
        if type(version) is not int or version != 1:
            self.fail("$.rawk_scene",
                      f"expected 1 (the scene format version), got {_show(version)}")

        camera = None
        if "camera" in top:
            posed = isinstance(top["camera"], dict) and "cam_to_world" in top["camera"]
            placement = () if posed else ("position", "target")
            fields = self.object(top["camera"], "$.camera", required=placement,
                                 optional=tuple(k for k in _CAMERA_KEYS if k not in placement))
            camera = self.build(camera_from_spec, "$.camera", spec=fields)
        colours = {k: self.check(_vector(3, _radiance), top[k], f"$.{k}")
                   for k in ("ambient", "background") if k in top}
        settings = {}
        if "settings" in top:
            try:
                settings = validate_overrides(top["settings"], f"{self.source}: $.settings")
            except SettingsError as e:
                raise _SceneSettingsError(str(e)) from e

        raw_materials = top.get("materials", {})
        if not isinstance(raw_materials, dict):
            self.fail("$.materials", f"expected an object of named materials, got "
                                     f"{_show(raw_materials)}")
        materials = {name: self.material(spec, _key_path("$.materials", name), name)
                     for name, spec in raw_materials.items()}
        instances = [self.mesh(spec, f"$.meshes[{i}]", materials, i)
                     for i, spec in enumerate(self.sequence(top.get("meshes", []), "$.meshes"))]
        lights = [self.light(spec, f"$.lights[{i}]")
                  for i, spec in enumerate(self.sequence(top.get("lights", []), "$.lights"))]

        scene = Scene(camera=camera, settings=settings, **colours)
        owners: dict[int, int] = {}
        for i, instance in enumerate(instances):
            if instance.id in owners:
                self.fail(f"$.meshes[{i}].id", f"expected an id unique in the scene, got "
                          f"{instance.id}, the id of $.meshes[{owners[instance.id]}] (a mesh "
                          "without \"id\" takes its index)")
            owners[instance.id] = i
            scene._append(scene._meshes, instance)
        for light in lights:
            scene._append(scene._lights, light)
        return scene

    def material(self, spec: Any, path: str, name: str) -> Material:
        fields = dict(self.object(spec, path, optional=_MATERIAL_KEYS))
        if "texture" in fields:
            fields["texture"] = self.image(fields["texture"], f"{path}.texture")
        return self.build(Material, path, name=name, **fields)

    def image(self, value: Any, path: str) -> np.ndarray:
        rel = self.check(_string, value, path)
        file = self.file(rel, path, "texture")
        if not os.path.exists(file):
            self.fail(path, f"expected an image file, found no file '{show(rel)}' (looked for "
                            f"{show(file)})")
        try:
            data = read_regular(file, "texture", _MAX_TEXTURE_FILE_BYTES, SceneError)
        except SceneError as e:
            self.fail(path, f"expected a readable image file: {e}")
        try:
            with Image.open(io.BytesIO(data)) as img:
                return np.asarray(img.convert("RGBA"))
        except Exception as e:  # Pillow raises many types for unreadable or hostile images
            self.fail(path, f"expected a readable image file, '{show(rel)}' failed: "
                            f"{show(e, 200)}")

    def mesh(self, spec: Any, path: str, materials: dict[str, Material], index: int) -> MeshInstance:
        if not isinstance(spec, dict):
            self.fail(path, f"expected an object, got {_show(spec)}")
        if ("primitive" in spec) == ("path" in spec):
            self.fail(path, "expected exactly one of 'primitive' or 'path'")
        if "primitive" in spec:
            kind = self.check(_choice(*meshes.PRIMITIVES), spec["primitive"], f"{path}.primitive")
            params = meshes.PRIMITIVES[kind]
            for key in spec:
                owners = [k for k, ps in meshes.PRIMITIVES.items() if key in ps and k != kind]
                if key not in params and owners:
                    self.fail(_key_path(path, key), f"unknown key for a {kind} ('{key}' is a "
                              f"parameter of {' and '.join(owners)}); expected one of "
                              f"{', '.join(repr(k) for k in params)}")
            self.object(spec, path, optional=("primitive",) + params + _MESH_KEYS)
            geometry = self.build(meshes.primitive, path, kind=kind,
                                  **{k: spec[k] for k in params if k in spec})
            parts = [meshes.Part(geometry, Material(name="default"), np.eye(4))]
            default_name = kind
        else:
            self.object(spec, path, optional=("path",) + _MESH_KEYS)
            rel = self.check(_string, spec["path"], f"{path}.path")
            file = self.file(rel, f"{path}.path", "mesh file")
            try:
                parts = meshes.load_mesh_file(file)
            except SceneError as e:
                self.fail(f"{path}.path", str(e))
            default_name = Path(rel).stem

        material = None
        if "material" in spec:
            ref, mpath = spec["material"], f"{path}.material"
            if isinstance(ref, str):
                if ref not in materials:
                    listed = ", ".join(f"'{k}'" for k in materials) or "none defined"
                    self.fail(mpath, f"expected the name of a material in $.materials ({listed}), "
                                     f"got {_show(ref)}{_suggest(ref, materials)}")
                material = materials[ref]
            elif isinstance(ref, dict):
                material = self.material(ref, mpath, name="")
            else:
                self.fail(mpath, f"expected a material name or a material object, got {_show(ref)}")

        transform = np.eye(4)
        if "transform" in spec:
            transform = self.transform(spec["transform"], f"{path}.transform")
        return self.build(MeshInstance, path, parts=parts, transform=transform, material=material,
                          dynamic=spec.get("dynamic", False),
                          name=spec.get("name", default_name), id=spec.get("id", index),
                          label=spec.get("label", ""))

    def transform(self, spec: Any, path: str) -> np.ndarray:
        fields = self.object(spec, path, optional=_TRANSFORM_KEYS + ("matrix",))
        if "matrix" not in fields:
            return self.build(transform_matrix, path, **fields)
        if len(fields) > 1:
            self.fail(path, "expected either 'matrix' or 'translation'/'rotation'/'scale', "
                            f"got both ({', '.join(sorted(fields))})")
        return self.check(_matrix4, fields["matrix"], f"{path}.matrix")

    def light(self, spec: Any, path: str) -> Light:
        if not isinstance(spec, dict):
            self.fail(path, f"expected an object, got {_show(spec)}")
        if "type" not in spec:
            self.fail(path, "missing required key 'type' (expected 'point' or 'ellipsoid')")
        kind = self.check(_choice(*_LIGHT_TYPES), spec["type"], f"{path}.type")
        required, optional = _LIGHT_KEYS[kind]
        fields = dict(self.object(spec, path, required=("type",) + required, optional=optional))
        del fields["type"]
        return self.build(_LIGHT_TYPES[kind], path, **fields)
