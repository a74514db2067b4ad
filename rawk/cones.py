"""Cone geometry of spot lights, for culling: which faces of a cube shadow map a cone
reaches, and which bounding spheres it may touch. Numpy only, no GL.

A cone is its apex, unit axis and half-angle; it reaches a cube face when the smallest angle
between its axis and the face's pyramid of directions (GL's cube-map order +X, -X, +Y, -Y,
+Z, -Z, glsl/include/cube_faces.glsl) is at most the half-angle.
"""
from __future__ import annotations

import math

import numpy as np

ALL_FACES = 0b111111


def _face_pyramids() -> list[tuple[np.ndarray, np.ndarray]]:
    """Per face: its major axis and its four corner directions in order round the face."""
    out = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            a = np.zeros(3)
            a[axis] = sign
            b, c = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]
            corners = [a + b + c, a - b + c, a - b - c, a + b - c]
            out.append((a, np.array([k / np.linalg.norm(k) for k in corners])))
    return out


_PYRAMIDS = _face_pyramids()


def _angle_to_pyramid(d: np.ndarray, axis: np.ndarray, corners: np.ndarray) -> float:
    """The smallest angle between unit ``d`` and the pyramid of directions whose largest
    component is along ``axis`` (0 inside it)."""
    if d @ axis >= np.abs(d).max() - 1e-15 and d @ axis > 0:
        return 0.0
    best = math.pi
    for i in range(4):
        e1, e2 = corners[i], corners[(i + 1) % 4]
        best = min(best, math.acos(np.clip(d @ e1, -1.0, 1.0)))
        m = np.cross(e1, e2)
        m /= np.linalg.norm(m)
        p = d - (d @ m) * m                      # d projected onto the side's plane
        norm = np.linalg.norm(p)
        if norm > 1e-12 and np.cross(e1, p) @ m >= 0 and np.cross(p, e2) @ m >= 0:
            best = min(best, math.acos(min(norm, 1.0)))   # the side's wedge holds p
    return best


def cone_faces(direction, half_angle: float, margin: float = 0.0) -> int:
    """Bit mask of the cube faces a cone of ``half_angle`` radians (widened by ``margin``)
    about the unit ``direction`` reaches; bit f for face f in cube-map order."""
    d = np.asarray(direction, np.float64)
    reach = half_angle + margin
    mask = 0
    for f, (axis, corners) in enumerate(_PYRAMIDS):
        if _angle_to_pyramid(d, axis, corners) <= reach:
            mask |= 1 << f
    return mask


def cone_touches(apex, direction, half_angle: float, spheres: np.ndarray) -> np.ndarray:
    """Which (cx, cy, cz, r) ``spheres`` may meet the infinite cone: the sphere holds the
    apex, or the angle from the axis to its centre is within the half-angle plus the angle
    the sphere subtends."""
    v = spheres[:, :3] - np.asarray(apex, np.float64)
    dist = np.linalg.norm(v, axis=1)
    r = spheres[:, 3]
    inside = dist <= r
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.clip((v @ np.asarray(direction, np.float64)) / dist, -1.0, 1.0)
        spread = np.arcsin(np.clip(r / dist, 0.0, 1.0))
    return inside | (np.arccos(cos) <= half_angle + spread + 1e-9)
