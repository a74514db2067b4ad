"""What a glTF file holds besides meshes: its cameras and its KHR_lights_punctual lights,
placed by the world transforms of the nodes of its default scene.

:func:`model_cameras` gives the cameras as rawk Cameras, :func:`model_lights` the lights as
PointLight, SpotLight and DirectionalLight. Both give ``[]`` for a file of another format,
and for a glTF file without any. :meth:`rawk.Scene.for_model` uses them: the file's first
camera replaces the auto-framed one, and the file's lights replace the auto light rig.

Mappings (glTF's photometric units have no meaning in rawk's shading model, so values are
taken as given):

* A camera looks down its node's local −z with local +y up (scale in the node's transform
  is ignored). Perspective: ``fov_y`` = ``yfov`` in degrees, ``near`` = ``znear``, ``far`` =
  ``zfar`` (reaching past the model where the file leaves it out: an infinite projection,
  see :func:`model_cameras`); the
  ``aspectRatio`` is not kept (the render's size sets the aspect). Orthographic:
  ``view_height`` = 2·``ymag``; ``xmag`` is not kept (the aspect follows the render's size).
* A light sits at its node's origin and points down the node's local −z. ``color`` and
  ``intensity`` become rawk's ``color`` and ``intensity`` as they are (candela and lux read
  as plain factors). A point or spot light's ``radius`` is its ``range``; without one (glTF:
  infinite) it is the light's distance to the centre of ``bounds``' bounding sphere plus
  twice that sphere's radius, so the whole sphere lies well inside the light's volume.
* A spot's ``innerConeAngle`` and ``outerConeAngle`` (radians from the axis, defaults 0 and
  π/4) become ``inner_angle`` and ``outer_angle`` in degrees, clamped into rawk's domain
  0 < inner ≤ outer < 90: the outer angle to [0.01°, 89.9°], the inner one to
  [0.01°, outer].
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from rawk.errors import SceneError
from rawk.mesh_checks import gltf_tree
from rawk.scene.camera import Camera
from rawk.scene.lights import DirectionalLight, Light, PointLight, SpotLight

__all__ = ["model_cameras", "model_lights"]

_MIN_ANGLE, _MAX_ANGLE = 0.01, 89.9   # degrees: rawk's spot cone is in the open (0, 90)
_LIGHTS = "KHR_lights_punctual"


def _tree(path: str | Path) -> dict | None:
    """The glTF JSON of ``path``, or None for a file of another format."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".gltf", ".glb"):
        return None
    try:
        return gltf_tree(path, ext)
    except OSError as e:
        raise SceneError(f"{path}: cannot read model file ({e.strerror or e})") from None
    except SceneError as e:
        raise SceneError(f"{path}: {e}") from None


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _local_matrix(node: dict) -> np.ndarray:
    """A node's matrix (column-major in the file) or its T · R · S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T
    m = np.eye(4)
    m[:3, :3] = _quaternion_matrix(node.get("rotation", (0.0, 0.0, 0.0, 1.0))) * \
        np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)
    m[:3, 3] = np.asarray(node.get("translation", (0.0, 0.0, 0.0)), np.float64)
    return m


def _placed(tree: dict, key: str) -> list[tuple[Any, np.ndarray]]:
    """(the value of ``key`` in the node, world matrix) for each node of the default scene
    (``scene``, else the first; every root node without scenes) that has ``key``, in order
    of a depth-first walk. A node reached twice (a cycle, a shared child) counts once."""
    nodes = tree.get("nodes") or []
    scenes = tree.get("scenes") or []
    if scenes:
        index = tree.get("scene", 0)
        scene = scenes[index] if isinstance(index, int) and 0 <= index < len(scenes) else {}
        roots = scene.get("nodes") or [] if isinstance(scene, dict) else []
    else:
        children = {c for n in nodes if isinstance(n, dict) for c in n.get("children") or []}
        roots = [i for i in range(len(nodes)) if i not in children]
    out, seen = [], set()
    stack = [(r, np.eye(4)) for r in reversed(roots)]
    try:
        while stack:
            i, parent = stack.pop()
            if not isinstance(i, int) or not 0 <= i < len(nodes) or i in seen:
                continue
            seen.add(i)
            node = nodes[i]
            world = parent @ _local_matrix(node)
            value = (node.get("extensions") or {}).get(_LIGHTS, {}).get("light") \
                if key == _LIGHTS else node.get(key)
            if value is not None:
                out.append((value, world))
            stack.extend((c, world) for c in reversed(node.get("children") or []))
    except (AttributeError, TypeError, ValueError) as e:
        raise SceneError(f"has an invalid node ({type(e).__name__}: {e})") from None
    return out


def _frame(world: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origin, local −z, local +y) of a node's world matrix, the axes normalised."""
    forward, up = -world[:3, 2], world[:3, 1]
    return world[:3, 3].copy(), forward / np.linalg.norm(forward), up / np.linalg.norm(up)


@contextmanager
def _reading(path, what: str, index):
    """Reading one camera or light of a file: what goes wrong is a SceneError naming the file
    and the entry."""
    try:
        if not isinstance(index, int) or index < 0:
            raise IndexError(f"{what} index {index!r}")
        yield
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as e:
        raise SceneError(f"{path}: {what} {index!r} is invalid ({type(e).__name__}: {e})") from None
    except SceneError as e:
        raise SceneError(f"{path}: {what} {index!r}: {e}") from None


def model_cameras(path: str | Path, bounds=None) -> list[Camera]:
    """The cameras of a glTF/GLB file's default scene as rawk Cameras, in node order (see the
    module's docstring for the mapping). ``bounds``, a (2, 3) min/max box (the model's),
    places the far plane of a perspective camera without ``zfar``: the camera's distance to
    the centre of the box's bounding sphere plus twice its radius (100 without ``bounds``;
    at least 10 × near either way). ``[]`` for other formats and for a file without
    cameras."""
    tree = _tree(path)
    if not tree:
        return []
    cameras = tree.get("cameras") or []
    out = []
    for index, world in _placed(tree, "camera"):
        with _reading(path, "camera", index):
            spec = cameras[index]
            position, forward, up = _frame(world)
            placement = dict(position=position, target=position + forward, up=up)
            if spec.get("type") == "orthographic":
                o = spec["orthographic"]
                out.append(Camera.orthographic(2.0 * float(o["ymag"]), near=float(o["znear"]),
                                               far=float(o["zfar"]), **placement))
            else:
                p = spec["perspective"]
                near = float(p["znear"])
                far = float(p["zfar"]) if "zfar" in p else max(_reach(position, bounds, 100.0),
                                                                10.0 * near)
                out.append(Camera(fov_y=math.degrees(float(p["yfov"])), near=near, far=far,
                                  **placement))
    return out


def _bounding_sphere(bounds) -> tuple[np.ndarray, float]:
    b = np.asarray(bounds, np.float64)
    return b.mean(axis=0), float(np.linalg.norm(b[1] - b[0])) / 2.0


def _reach(position: np.ndarray, bounds, default: float) -> float:
    """The distance from ``position`` to the centre of ``bounds``' bounding sphere plus
    twice the sphere's radius; ``default`` without bounds."""
    if bounds is None:
        return default
    centre, sphere = _bounding_sphere(bounds)
    return float(np.linalg.norm(position - centre)) + 2.0 * max(sphere, 1e-6)


def _light(spec: dict, world: np.ndarray, bounds) -> Light:
    position, direction, _ = _frame(world)
    common = dict(color=tuple(float(c) for c in spec.get("color", (1.0, 1.0, 1.0))),
                  intensity=float(spec.get("intensity", 1.0)))
    kind = spec["type"]
    if kind == "directional":
        return DirectionalLight(direction=direction, **common)
    radius = float(spec["range"]) if "range" in spec else _reach(position, bounds, 10.0)
    if kind == "point":
        return PointLight(position=position, radius=radius, **common)
    if kind != "spot":
        raise ValueError(f"unknown light type {kind!r}")
    cone = spec.get("spot") or {}
    outer = min(max(math.degrees(float(cone.get("outerConeAngle", math.pi / 4))), _MIN_ANGLE),
                _MAX_ANGLE)
    inner = min(max(math.degrees(float(cone.get("innerConeAngle", 0.0))), _MIN_ANGLE), outer)
    return SpotLight(position=position, direction=direction, inner_angle=inner,
                     outer_angle=outer, radius=radius, **common)


def model_lights(path: str | Path, bounds=None) -> list[Light]:
    """The KHR_lights_punctual lights of a glTF/GLB file's default scene as rawk lights, in
    node order (see the module's docstring for the mapping); ``bounds``, a (2, 3) min/max box
    (the model's), sizes the lights without a ``range`` (radius 10 without ``bounds``).
    ``[]`` for other formats and for a file without lights."""
    tree = _tree(path)
    if not tree:
        return []
    lights = ((tree.get("extensions") or {}).get(_LIGHTS) or {}).get("lights") or []
    out = []
    for index, world in _placed(tree, _LIGHTS):
        with _reading(path, "light", index):
            out.append(_light(lights[index], world, bounds))
    return out
