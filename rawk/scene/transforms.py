"""Placement matrices: Euler rotations and translate-rotate-scale transforms."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
from pyrr import matrix33

from rawk.scene.values import (FLOAT32_MAX, Field, FieldError, Invalid, Vec3, finite, show_value,
                               vector)


def euler_matrix(degrees_xyz=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotation by Euler degrees applied X then Y then Z: R = Rz @ Ry @ Rx (column vectors)."""
    try:
        rx, ry, rz = np.radians(vector(3)(degrees_xyz))
    except Invalid as e:
        raise FieldError("euler_matrix", "degrees_xyz", e.what, e.suffix) from None
    # pyrr's matrix33 rotations (radians) act on column vectors, as rawk's matrices do.
    return (matrix33.create_from_z_rotation(rz, dtype=np.float64)
            @ matrix33.create_from_y_rotation(ry, dtype=np.float64)
            @ matrix33.create_from_x_rotation(rx, dtype=np.float64))


def _scale(value: Any) -> Vec3:
    s = (finite(value),) * 3 if isinstance(value, numbers.Real) else vector(3)(value)
    if 0.0 in s:
        raise Invalid(f"expected a non-zero scale, got {show_value(value)}")
    return s


# As finite() checks: float32's range (the GPU's), without zero.
_non_zero = {"type": "number", "minimum": -FLOAT32_MAX, "maximum": FLOAT32_MAX, "not": {"const": 0}}
_scale.schema = {"anyOf": [_non_zero, {"type": "array", "items": _non_zero,
                                       "minItems": 3, "maxItems": 3}]}

# The parameters of transform_matrix, which are a scene file's "transform" keys.
TRANSFORM_FIELDS = {
    "translation": Field(vector(3), "Where the mesh's origin goes.", "m"),
    "rotation": Field(vector(3), "Euler angles about x, then y, then z (fixed axes).",
                      "degrees"),
    "scale": Field(_scale, "Uniform scale, or [x, y, z] along the mesh's own axes; a "
                   "negative factor mirrors."),
}


def transform_matrix(translation=(0.0, 0.0, 0.0), rotation=(0.0, 0.0, 0.0),
                     scale: float | Any = 1.0) -> np.ndarray:
    """The 4×4 matrix T @ R @ S: scale, then rotate (Euler degrees, X then Y then Z), then move."""
    values = {}
    for field, value in (("translation", translation), ("rotation", rotation), ("scale", scale)):
        try:
            values[field] = TRANSFORM_FIELDS[field](value)
        except Invalid as e:
            raise FieldError("transform", field, e.what, e.suffix) from None
    t, r, s = values["translation"], values["rotation"], values["scale"]
    m = np.eye(4)
    m[:3, :3] = euler_matrix(r) * np.asarray(s)  # R @ diag(s) scales the columns
    m[:3, 3] = t
    return m
