"""Mesh instances: the parts of one mesh placed in a scene."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np

from rawk.errors import SceneError
from rawk.meshes import Part
from rawk.scene.material import Material
from rawk.scene.values import Field, Invalid, boolean, matrix4, show_value, string
from rawk.scene.versioned import Versioned


def _material_or_none(value: Any) -> Material | None:
    if value is not None and not isinstance(value, Material):
        raise Invalid(f"expected a Material or None, got {type(value).__name__}")
    return value


# Instance ids are int32 in the instance output, where -1 marks pixels that hit nothing.
INSTANCE_ID_MAX = 2**31 - 1


def _instance_id(value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) \
            or not 0 <= value <= INSTANCE_ID_MAX:
        raise Invalid(f"expected an integer in [0, {INSTANCE_ID_MAX}], got {show_value(value)}")
    return int(value)


_instance_id.schema = {"type": "integer", "minimum": 0, "maximum": INSTANCE_ID_MAX}


class MeshInstance(Versioned):
    """Parts of one mesh placed in the scene.

    A part's world matrix is ``transform @ part.transform``. ``material`` overrides every
    part's own material; None keeps them. ``id`` is the instance's value in the
    ``instance`` output (unique in its scene), ``label`` its class in the ``semantic`` one.
    """

    _fields = {
        "transform": Field(matrix4, "Placement of the mesh in the world (see Transform).",
                           file={"$ref": "#/$defs/transform"}, default="identity"),
        "material": Field(_material_or_none, "The name of a material in `materials`, or a "
                          "material object; replaces the material of every part.",
                          file={"anyOf": [{"type": "string"}, {"$ref": "#/$defs/material"}]},
                          default="a primitive: the default material (every material key at "
                                   "its default); a model file: its own materials"),
        "dynamic": Field(boolean, "Marks a mesh the application moves; kept on the "
                         "MeshInstance, rendering does not depend on it."),
        "name": Field(string, "The mesh's name in statistics and messages.",
                      default="the primitive's name, or the model file's name without "
                               "its extension"),
        "id": Field(_instance_id, "The mesh's value in the `instance` output; unique in the "
                    "scene.", default="its index in `meshes`"),
        "label": Field(string, "The mesh's class; the `semantic` output numbers the labels "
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
        if not parts or not all(isinstance(p, Part) for p in parts):
            raise SceneError(f"mesh '{name}': expected a non-empty list of Part, got {parts!r:.80}")
        object.__setattr__(self, "_parts", parts)
        super().__init__(transform=np.eye(4) if transform is None else transform,
                         material=material, dynamic=dynamic, name=name, id=id, label=label)

    @property
    def parts(self) -> tuple[Part, ...]:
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
