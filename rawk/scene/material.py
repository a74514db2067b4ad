"""Materials: the surface parameters of the shading model."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from rawk.materials import SCREEN_SPACE_KINDS
from rawk.scene.values import (Field, Invalid, Vec3, capped, choice, non_negative, number,
                               reflectance, show_value, string, texture, vector)
from rawk.scene.versioned import Versioned


def _specular(value: Any) -> float | Vec3:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return reflectance(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return vector(3, reflectance)(value)
    raise Invalid(f"expected a number >= 0 or a list of 3 numbers >= 0, got {show_value(value)}")


_specular.schema = {"anyOf": [reflectance.schema, vector(3, reflectance).schema]}


class Material(Versioned):
    """Surface parameters of the shading model.

    The effective albedo is ``albedo`` × ``texture`` (decoded sRGB → linear, sampled at the
    geometry's texcoords, v = 0 at the image's bottom row) × the geometry's vertex colours.
    ``texture`` is an H×W×4 uint8 RGBA array, sRGB-encoded, row 0 the top row (as files
    store it), read-only and shared between materials loaded from the same file.
    """

    _fields = {
        "albedo": Field(vector(3, reflectance), "Diffuse reflectance, times the texture "
                        "and the mesh's vertex colours.", "linear RGB"),
        "specular": Field(_specular, "Specular reflectance: one number (grey) or a colour.",
                          "linear RGB"),
        "specular_power": Field(capped(non_negative, 1e6, "the shader clamps to 65504"), "Exponent of the Blinn-Phong highlight: "
                                "larger is smaller and sharper."),
        "kind": Field(choice("opaque", *SCREEN_SPACE_KINDS, "transparent"),
                      "`opaque`; a screen-space kind (`skin`, `marble`): opaque, with its "
                      "subsurface scattering profile applied in screen space (the `sss.*` "
                      "settings); `transparent`: blended over what is behind it with "
                      "`opacity` (the `transparency` setting)."),
        "opacity": Field(number(0.0, 1.0), "Coverage of a `transparent` material (1 hides "
                         "what is behind); other kinds ignore it."),
        "texture": Field(texture, "Image file multiplying `albedo` (decoded from sRGB; "
                         "alpha ignored), relative to the scene file; any format Pillow "
                         "reads.", file={"type": "string"}, default="none"),
        # A scene file names a material by its key in "materials".
        "name": Field(string, "The material's name.", file=False),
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
