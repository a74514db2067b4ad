"""The built-in shapes (plane, box, sphere, cylinder, capsule) and their parameters."""

from __future__ import annotations

import functools

import numpy as np

from rawk.errors import SceneError
from rawk.geometry import Geometry
from rawk.scene.values import (FLOAT32_MAX, Field, FieldError, Invalid, integer, number, suggest,
                               vector)

__all__ = ["DEFAULTS", "PRIMITIVES", "SEGMENTS", "primitive", "primitive_fields"]

# Parameters of each primitive, as the scene file spells them.
PRIMITIVES: dict[str, tuple[str, ...]] = {
    "plane": ("size",),
    "box": ("extents",),
    "sphere": ("radius", "segments"),
    "cylinder": ("radius", "height", "segments"),
    "capsule": ("radius", "height", "segments"),
}
DEFAULTS = {"size": (1.0, 1.0), "extents": (1.0, 1.0, 1.0), "radius": 0.5, "height": 1.0}
SEGMENTS = {"sphere": 40, "cylinder": 48, "capsule": 40}


@functools.cache
def primitive_fields() -> dict[str, Field]:
    """Each primitive parameter's validator and documentation (built once);
    docs/scene-format.md is generated from them."""
    # Vertices are float32 on the GPU: a larger size would leave no finite vertex.
    size = number(0.0, FLOAT32_MAX, lo_open=True)
    return {
        "size": Field(vector(2, size), "[x, z] side lengths of the plane, which lies "
                      "in y = 0 facing +y.", "m"),
        "extents": Field(vector(3, size), "[x, y, z] side lengths of the box.", "m"),
        "radius": Field(size, "Radius (of the sphere, or of the cylinder or capsule around "
                        "the y axis).", "m"),
        "height": Field(size, "Length along y, end to end (a capsule's includes its two "
                        "hemispheres, so it is at least 2 × radius).", "m"),
        "segments": Field(integer(3, 1024), "Facets around the y axis (a sphere has "
                          "half as many rings)."),
    }


def primitive(kind: str, **params) -> Geometry:
    """A built-in shape centred at the origin (plane in y = 0; cylinder and capsule along y).

    plane: ``size`` [x, z] (default [1, 1]); box: ``extents`` [x, y, z] (default [1, 1, 1]);
    sphere: ``radius`` (0.5); cylinder, capsule: ``radius`` (0.5), ``height`` (1, end to end);
    sphere, cylinder, capsule: ``segments`` around the axis (3..1024). Same parameters give
    the same Geometry.
    """
    if kind not in PRIMITIVES:
        raise SceneError(f"unknown primitive {kind!r}{suggest(kind, PRIMITIVES)}; "
                         f"expected one of {', '.join(PRIMITIVES)}")
    for name in params:
        if name not in PRIMITIVES[kind]:
            raise SceneError(f"{kind}: unknown parameter {name!r}"
                             f"{suggest(name, PRIMITIVES[kind])}; expected one of "
                             f"{', '.join(PRIMITIVES[kind])}")
    checks = primitive_fields()
    values = {}
    for name in PRIMITIVES[kind]:
        value = params.get(name, SEGMENTS[kind] if name == "segments" else DEFAULTS.get(name))
        try:
            values[name] = checks[name](value)
        except Invalid as e:
            raise FieldError(kind, name, e.what, e.suffix) from None
    if kind == "capsule" and values["height"] < 2.0 * values["radius"]:
        raise FieldError(kind, "height", f"expected a number >= 2 * radius "
                         f"({2.0 * values['radius']:g}; height is end to end), "
                         f"got {values['height']:g}")
    return _build(kind, tuple(values.items()))


@functools.lru_cache(maxsize=256)  # Geometry is immutable, so equal primitives can share
def _build(kind: str, items: tuple) -> Geometry:
    p = dict(items)
    if kind == "plane":
        return _plane(*p["size"])
    if kind == "box":
        return _box(*p["extents"])
    r, segments = p["radius"], p["segments"]
    if kind == "sphere":
        theta = np.linspace(0.0, np.pi, max(2, segments // 2) + 1)
        profile = np.stack([r * np.sin(theta), r * np.cos(theta), np.sin(theta), np.cos(theta),
                            1.0 - theta / np.pi], axis=1)
        return _from_parts("sphere", [_revolve(profile, segments)])
    h = p["height"] / 2.0
    if kind == "cylinder":
        side = _revolve(np.array([[r, h, 1, 0, 1], [r, -h, 1, 0, 0]], float), segments)
        top = _revolve(np.array([[0, h, 0, 1, 0], [r, h, 0, 1, 0]], float), segments, cap=(r, 1))
        bottom = _revolve(np.array([[r, -h, 0, -1, 0], [0, -h, 0, -1, 0]], float), segments,
                          cap=(r, -1))
        return _from_parts("cylinder", [side, top, bottom])
    # capsule: two hemispheres whose equators are joined by the straight side
    theta = np.linspace(0.0, np.pi / 2.0, max(2, segments // 4) + 1)
    top = np.stack([r * np.sin(theta), h - r + r * np.cos(theta), np.sin(theta), np.cos(theta)], 1)
    bottom = top[::-1] * (1, -1, 1, -1)
    profile = np.concatenate([top, bottom])
    profile = np.column_stack([profile, (profile[:, 1] + h) / (2.0 * h)])
    return _from_parts("capsule", [_revolve(profile, segments)])


def _revolve(profile: np.ndarray, segments: int, cap: tuple[float, int] | None = None):
    """Surface of revolution about y of profile rows (rho, y, n_rho, n_y, v), listed
    top to bottom along the outline so that faces wind counter-clockwise outside.
    Caps get planar texcoords instead of (angle, v)."""
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    s, c = np.sin(phi), np.cos(phi)
    rho = np.where(np.abs(profile[:, :1]) < 1e-12, 0.0, profile[:, :1])  # exact poles
    ones = np.ones_like(phi)
    pos = np.stack([rho * s, profile[:, 1:2] * ones, rho * c], axis=-1).reshape(-1, 3)
    nrm = np.stack([profile[:, 2:3] * s, profile[:, 3:4] * ones, profile[:, 2:3] * c],
                   axis=-1).reshape(-1, 3)
    if cap is None:
        uv = np.stack([np.broadcast_to(phi / (2.0 * np.pi), (len(profile), len(phi))),
                       np.broadcast_to(profile[:, 4:5], (len(profile), len(phi)))],
                      axis=-1).reshape(-1, 2)
    else:
        radius, side = cap
        uv = np.stack([pos[:, 0] / (2 * radius) + 0.5, -side * pos[:, 2] / (2 * radius) + 0.5], 1)
    cols = segments + 1
    i, j = np.meshgrid(np.arange(len(profile) - 1), np.arange(segments), indexing="ij")
    a = (i * cols + j).ravel()
    b, d = a + cols, a + 1
    tris = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, d], 1)])
    return pos, nrm, uv, tris


def _from_parts(name: str, pieces) -> Geometry:
    offset, tris = 0, []
    for pos, _, _, t in pieces:
        tris.append(t + offset)
        offset += len(pos)
    return Geometry.from_arrays(np.concatenate([p[0] for p in pieces]), np.concatenate(tris),
                                normals=np.concatenate([p[1] for p in pieces]),
                                texcoords=np.concatenate([p[2] for p in pieces]), name=name)


def _plane(sx: float, sz: float) -> Geometry:
    x, z = sx / 2.0, sz / 2.0
    pos = np.array([[-x, 0, z], [x, 0, z], [x, 0, -z], [-x, 0, -z]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)  # v = 1 at the far (−z) edge
    return Geometry.from_arrays(pos, [[0, 1, 2], [0, 2, 3]], normals=np.tile([0, 1, 0], (4, 1)),
                                texcoords=uv, name="plane")


# Per face: outward normal n and in-face axes u, v with u × v = n (so quads wind CCW).
_BOX_FACES = [
    ((1, 0, 0), (0, 0, -1), (0, 1, 0)), ((-1, 0, 0), (0, 0, 1), (0, 1, 0)),
    ((0, 1, 0), (1, 0, 0), (0, 0, -1)), ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)), ((0, 0, -1), (-1, 0, 0), (0, 1, 0)),
]


def _box(ex: float, ey: float, ez: float) -> Geometry:
    half = np.array([ex, ey, ez]) / 2.0
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    pos, nrm, uv, tris = [], [], [], []
    for k, (n, u, v) in enumerate(_BOX_FACES):
        n, u, v = (np.array(a, float) for a in (n, u, v))
        pos.append((n + corners[:, :1] * u + corners[:, 1:] * v) * half)
        nrm.append(np.tile(n, (4, 1)))
        uv.append((corners + 1.0) / 2.0)
        tris += [[4 * k, 4 * k + 1, 4 * k + 2], [4 * k, 4 * k + 2, 4 * k + 3]]
    return Geometry.from_arrays(np.concatenate(pos), tris, normals=np.concatenate(nrm),
                                texcoords=np.concatenate(uv), name="box")
