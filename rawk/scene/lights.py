"""Lights: point and ellipsoidal light volumes."""

from __future__ import annotations

import numpy as np

from rawk.scene.transforms import euler_matrix
from rawk.scene.values import Field, Vec3, boolean, positive, radiance, reflectance, vector
from rawk.scene.versioned import Versioned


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
    radii: Vec3
    rotation: Vec3

    def __init__(self, position, radii=(1.0, 1.0, 1.0), rotation=(0.0, 0.0, 0.0),
                 color=(1.0, 1.0, 1.0), intensity: float = 1.0, shadows: bool = False):
        super().__init__(position=position, radii=radii, rotation=rotation, color=color,
                         intensity=intensity, shadows=shadows)

    def rotation_matrix(self) -> np.ndarray:
        return euler_matrix(self.rotation)


# The light classes by the "type" that names them in scene files.
LIGHT_TYPES = {"point": PointLight, "ellipsoid": EllipsoidLight}
