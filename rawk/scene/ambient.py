"""Ambient light: one colour from everywhere, or a hemisphere of two (sky and ground).

A hemisphere lights a surface of world-space unit normal N with

    A(N) = ground + (sky − ground) · (1 + N·up) / 2

(sky facing ``up``, ground facing away from it, their mean on the horizon); a constant
ambient ``[r, g, b]`` is the case sky = ground. The GPU (glsl/include/ambient.glsl, given
:func:`ambient_terms`) and the CPU reference (:func:`ambient_light`) both evaluate it as
centre + half · (N·up), which is the colour exactly when sky = ground.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from typing import Any, ClassVar, Union

import numpy as np

from rawk.scene.values import (Field, FieldError, Invalid, Vec3, check_keys, direction, radiance,
                               show_value, vector)

_colour = vector(3, radiance)


@dataclass(frozen=True)
class HemisphereAmbient:
    """A scene's ambient light as a sky and a ground colour (see the module docstring).
    Validated on construction, like the scene objects' fields."""

    _fields: ClassVar[dict[str, Field]] = {
        "sky": Field(_colour, "Ambient light on a surface facing `up`.", "linear RGB"),
        "ground": Field(_colour, "Ambient light on a surface facing away from `up`.",
                        "linear RGB"),
        "up": Field(direction, "The direction of the sky, in world space (normalised on "
                    "input; not all zero)."),
    }
    sky: Vec3
    ground: Vec3
    up: Vec3 = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            try:
                object.__setattr__(self, f.name, self._fields[f.name](getattr(self, f.name)))
            except Invalid as e:
                raise FieldError(type(self).__name__, f.name, e.what, e.suffix) from None


Ambient = Union[Vec3, HemisphereAmbient]
_REQUIRED = tuple(f.name for f in fields(HemisphereAmbient) if f.default is MISSING)
_OPTIONAL = tuple(f.name for f in fields(HemisphereAmbient) if f.default is not MISSING)


def ambient_value(value: Any) -> Ambient:
    """The validator of ``Scene.ambient``: a list of 3 colour values (constant), or an object
    (a mapping or a :class:`HemisphereAmbient`) of ``sky``, ``ground`` and optional ``up``."""
    if isinstance(value, HemisphereAmbient):
        return value
    if not isinstance(value, Mapping):
        if isinstance(value, (list, tuple, np.ndarray)):
            return _colour(value)
        raise Invalid(f"expected a list of 3 numbers ({radiance.desc} each) or an object of "
                      f"'sky', 'ground' and 'up', got {show_value(value)}")
    check_keys(value, _REQUIRED, _OPTIONAL)
    try:
        return HemisphereAmbient(**value)
    except FieldError as e:
        raise Invalid(e.what, f".{e.field}{e.suffix}") from None


# A scene file's "ambient": the list, or the object of $defs/hemisphere (its table).
ambient_value.schema = {"anyOf": [_colour.schema, {"$ref": "#/$defs/hemisphere"}]}


def ambient_terms(value: Ambient) -> tuple[Vec3, Vec3, Vec3]:
    """(centre, half, up) with A(N) = centre + half · (N·up): centre = (sky + ground) / 2,
    half = (sky − ground) / 2. For sky = ground, half is 0 and A(N) the colour exactly,
    whatever N."""
    if not isinstance(value, HemisphereAmbient):
        return tuple(value), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    sky, ground = np.asarray(value.sky), np.asarray(value.ground)
    return (tuple(map(float, (sky + ground) / 2)), tuple(map(float, (sky - ground) / 2)),
            value.up)


def ambient_light(value: Ambient, normals: np.ndarray) -> np.ndarray:
    """A(N) at each row of ``normals`` (unit, world space): (P, 3)."""
    centre, half, up = (np.asarray(t, np.float64) for t in ambient_terms(value))
    return centre + np.multiply.outer(np.asarray(normals, np.float64) @ up, half)
