"""Lights: point, ellipsoidal and spot light volumes, and directional (sun) lights."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from rawk.scene.transforms import euler_matrix
from rawk.scene.values import (Field, Invalid, Vec3, boolean, direction, number, positive,
                               radiance, reflectance, vector)
from rawk.scene.versioned import Versioned


class Light(Versioned):
    """Base of the light types. A local light (every type but :class:`DirectionalLight`)
    is an ellipsoidal volume with ``radii`` around ``position``, turned by
    :meth:`rotation_matrix`; a directional one has only a ``direction``."""

    color: Vec3
    intensity: float
    shadows: bool
    # True for lights that have a direction and no position or volume (the sun).
    directional: ClassVar[bool] = False

    def rotation_matrix(self) -> np.ndarray:
        """3×3 rotation of the light's ellipsoid (its local axes in world space)."""
        raise NotImplementedError


# Cone angles from the spot's axis, in degrees: a spot is narrower than a hemisphere.
_angle = number(0.0, 90.0, lo_open=True, hi_open=True)

_LIGHT_FIELDS = {
    "position": Field(vector(3), "Centre of the light's volume.", "m"),
    "color": Field(vector(3, reflectance), "Colour of the light.", "linear RGB"),
    "intensity": Field(radiance, "Factor on `color` (see Shading model)."),
    "shadows": Field(boolean, "Whether the light casts shadows (a cube shadow map; the "
                     "`shadow.*` settings)."),
}


class PointLight(Light):
    """A spherical light volume of ``radius``: attenuation reaches zero at the sphere."""

    _fields = {**_LIGHT_FIELDS, "radius": Field(positive, "Radius of the light's sphere: "
                                                "its light fades to zero there.", "m")}
    position: Vec3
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
        "radii": Field(vector(3, positive), "Semi-axes of the ellipsoid along its own x, y "
                       "and z axes: its light fades to zero at its surface.", "m"),
        "rotation": Field(vector(3), "Euler angles of the ellipsoid's axes, about x, then y, "
                          "then z (fixed axes).", "degrees"),
    }
    position: Vec3
    radii: Vec3
    rotation: Vec3

    def __init__(self, position, radii=(1.0, 1.0, 1.0), rotation=(0.0, 0.0, 0.0),
                 color=(1.0, 1.0, 1.0), intensity: float = 1.0, shadows: bool = False):
        super().__init__(position=position, radii=radii, rotation=rotation, color=color,
                         intensity=intensity, shadows=shadows)

    def rotation_matrix(self) -> np.ndarray:
        return euler_matrix(self.rotation)


def axis_frame(direction) -> np.ndarray:
    """A right-handed rotation whose third column is the unit vector ``direction``."""
    d = np.asarray(direction, np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ d) * d
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(d, x), d])


class SpotLight(Light):
    """A cone of light from ``position`` along ``direction``: the point light's attenuation
    of ``radius`` times smoothstep(cos outer_angle, cos inner_angle, cos angle), the angle
    between the axis and the direction from the light to the lit point. Its volume is the
    sphere of ``radius`` in a frame whose z axis is the spot's axis (:meth:`rotation_matrix`)."""

    _fields = {
        **_LIGHT_FIELDS,
        "position": Field(vector(3), "Apex of the cone: where the light is.", "m"),
        "direction": Field(direction, "Axis of the cone, from the light outwards (normalised "
                           "on input; not all zero)."),
        "inner_angle": Field(_angle, "Half-angle of the fully lit core, from the axis: in "
                             "(0, 90), at most `outer_angle`.", "degrees"),
        "outer_angle": Field(_angle, "Half-angle of the cone, from the axis: no light past it; "
                             "in (0, 90). Between the two the light fades by a smoothstep of the "
                             "angle's cosine.", "degrees"),
        "radius": Field(positive, "Reach of the light: it fades to zero at this distance, as a "
                        "point light's does.", "m"),
        "shadows": Field(boolean, "Whether the light casts shadows (the faces of a cube shadow "
                         "map that its cone reaches; the `shadow.*` settings)."),
    }
    position: Vec3
    direction: Vec3
    inner_angle: float
    outer_angle: float
    radius: float

    def __init__(self, position, direction, inner_angle: float = 20.0, outer_angle: float = 30.0,
                 radius: float = 1.0, color=(1.0, 1.0, 1.0), intensity: float = 1.0,
                 shadows: bool = False):
        super().__init__(position=position, direction=direction, inner_angle=inner_angle,
                         outer_angle=outer_angle, radius=radius, color=color,
                         intensity=intensity, shadows=shadows)

    def _check(self, values: dict[str, Any]) -> None:
        if values["inner_angle"] > values["outer_angle"]:
            raise Invalid(f"expected at most outer_angle ({values['outer_angle']:g}), got "
                          f"{values['inner_angle']:g}", field="inner_angle")

    @property
    def radii(self) -> Vec3:
        return (self.radius,) * 3

    @property
    def cone(self) -> tuple[float, float]:
        """(cos inner_angle, cos outer_angle): the smoothstep's edges."""
        return math.cos(math.radians(self.inner_angle)), math.cos(math.radians(self.outer_angle))

    def rotation_matrix(self) -> np.ndarray:
        return axis_frame(self.direction)


class DirectionalLight(Light):
    """Light from infinitely far along ``direction`` (the way it travels): N·L with no
    attenuation over the whole scene, shadowed by cascaded shadow maps (the ``sun.*``
    settings)."""

    _fields = {
        "direction": Field(direction, "The way the light travels (towards the scene; "
                           "normalised on input; not all zero): L = −direction."),
        "color": _LIGHT_FIELDS["color"],
        "intensity": _LIGHT_FIELDS["intensity"],
        "shadows": Field(boolean, "Whether the light casts shadows (cascaded shadow maps; the "
                         "`sun.*` settings)."),
    }
    directional: ClassVar[bool] = True
    direction: Vec3

    def __init__(self, direction, color=(1.0, 1.0, 1.0), intensity: float = 1.0,
                 shadows: bool = False):
        super().__init__(direction=direction, color=color, intensity=intensity, shadows=shadows)

    def rotation_matrix(self) -> np.ndarray:
        return axis_frame(self.direction)


# The light classes by the "type" that names them in scene files.
LIGHT_TYPES = {"point": PointLight, "ellipsoid": EllipsoidLight, "spot": SpotLight,
               "directional": DirectionalLight}
