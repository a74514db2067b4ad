"""The scene: meshes, lights, a camera, scene-wide colours and setting overrides."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from rawk.errors import SceneError
from rawk.model import LUMINANCE
from rawk.meshes import Geometry, Part, load_mesh_file, parts_from_trimesh
from rawk.paths import check_text
from rawk.scene.ambient import Ambient, ambient_value
from rawk.scene.camera import Camera
from rawk.scene.instance import MeshInstance
from rawk.scene.lights import Light, PointLight
from rawk.scene.material import Material
from rawk.scene.values import Field, Invalid, Vec3, radiance, vector
from rawk.scene.versioned import Versioned, last_stamp, next_stamp
from rawk.settings import validate_overrides


def _camera_or_none(value: Any) -> Camera | None:
    if value is not None and not isinstance(value, Camera):
        raise Invalid(f"expected a Camera or None (auto-frame), got {type(value).__name__}")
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
        "camera": Field(_camera_or_none, "The camera that renders the scene.",
                        file={"$ref": "#/$defs/camera"},
                        default="framed to fit the meshes (see Camera)"),
        "ambient": Field(ambient_value, "Light reaching every surface from everywhere, times its "
                         "albedo: one colour, or a sky and a ground colour (see Ambient light).",
                         "linear RGB"),
        "background": Field(vector(3, radiance), "Radiance where no mesh is hit.",
                            "linear RGB"),
        "settings": Field(_settings_field, "Setting overrides, by dotted key or nested by group.",
                          file={"$ref": "#/$defs/settings"}, default="{} (the preset's)"),
    }
    camera: Camera | None
    ambient: Ambient
    background: Vec3
    settings: dict[str, Any]
    structure_version: int

    def __init__(self, camera: Camera | None = None, ambient=(0.0, 0.0, 0.0),
                 background=(0.0, 0.0, 0.0), settings: Mapping[str, Any] | None = None):
        object.__setattr__(self, "_meshes", [])
        object.__setattr__(self, "_lights", [])
        object.__setattr__(self, "structure_version", next_stamp())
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
        if isinstance(mesh_or_path, Geometry):
            parts = [Part(mesh_or_path, Material(name="default"), np.eye(4))]
            default_name = mesh_or_path.name
        elif isinstance(mesh_or_path, (trimesh.Trimesh, trimesh.Scene)):
            parts = parts_from_trimesh(mesh_or_path)
            default_name = "mesh"
        elif isinstance(mesh_or_path, (str, Path)):
            parts = load_mesh_file(mesh_or_path)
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
            raise SceneError(f"add_light: expected a PointLight or EllipsoidLight or SpotLight or "
                             f"DirectionalLight, got {type(light).__name__}")
        self._append(self._lights, light)
        return light

    def _append(self, items: list, obj: Any) -> None:
        items.append(obj)
        object.__setattr__(self, "structure_version", next_stamp())

    def remove(self, obj: MeshInstance | Light) -> None:
        """Take a mesh instance or light out of the scene."""
        for items in (self._meshes, self._lights):
            for i, item in enumerate(items):
                if item is obj:
                    del items[i]
                    object.__setattr__(self, "structure_version", next_stamp())
                    return
        raise SceneError(f"remove: {type(obj).__name__} {getattr(obj, 'name', '')!r} is not in "
                         "this scene")

    def _derived(self) -> tuple[frozenset[str], tuple[Light, ...], tuple[Light, ...]]:
        # What stages ask of the scene every frame, recomputed only after anything changed.
        stamp = last_stamp()
        if getattr(self, "_derived_stamp", None) != stamp:
            kinds = frozenset(m.kind for inst in self._meshes for m in inst.part_materials())
            giving = [l for l in self._lights if l.intensity > 0 and any(l.color)]
            casting = tuple(l for l in giving if l.shadows and not l.directional)
            suns = tuple(l for l in giving if l.directional)
            self._derived_value = (kinds, casting, suns)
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
        """The local lights (all but directional ones) with ``shadows`` on that give any
        light, in scene order: the cube shadow maps' lights."""
        return self._derived()[1]

    def directional_lights(self) -> tuple[Light, ...]:
        """The directional lights that give any light, in scene order."""
        return self._derived()[2]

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
        """A scene showing one model file. Its camera is the file's first glTF camera
        (:func:`rawk.gltf_extras.model_cameras`, given the model's bounds) where it has one,
        else one framed by :meth:`frame_camera` (fov 45°, 16:9).
        Its lights are the file's KHR_lights_punctual lights
        (:func:`rawk.gltf_extras.model_lights`) where it has any, else a key, a fill and a rim
        point light scaled to the model's bounds. The bounds leave out stray vertices far
        from the rest (past twice the extent of the 2nd-98th percentile box), and a flat
        model is seen from along its normal."""
        from rawk.gltf_extras import model_cameras, model_lights
        check_text(path, "model file", SceneError)
        scene = cls(ambient=ambient)
        scene.add_mesh(path)
        bounds, view = scene._robust_view()
        centre, radius = _bounding_sphere(bounds)
        radius = max(radius, 1e-6 * max(1.0, float(np.abs(centre).max())))
        cameras = model_cameras(path, bounds)
        scene.camera = cameras[0] if cameras else \
            scene.frame_camera(fov_y=45.0, bounds=bounds, direction=view)
        lights = model_lights(path, bounds)
        for light in lights:
            scene.add_light(light)
        if lights:
            return scene
        # Each light sits 2 radii from the centre with a 4-radius volume, so the whole
        # bounding sphere is inside it; its intensity makes strength · albedo the radiance of
        # a surface at the centre facing it (the key: 0.8 albedo -> 0.8 radiance).
        distance, light_radius = 2.0 * radius, 4.0 * radius
        falloff = (1.0 - (distance / light_radius) ** 2) ** 2
        for direction, color, strength in _LIGHT_RIG:
            wr, wg, wb = LUMINANCE
            lum = wr * color[0] + wg * color[1] + wb * color[2]
            scene.add_light(PointLight(position=centre + distance * direction, color=color,
                                       intensity=strength / (falloff * lum),
                                       radius=light_radius))
        return scene

    @classmethod
    def load(cls, path: str | Path, root: str | Path | None = None) -> Scene:
        """Load a JSON scene file; mesh and texture paths are relative to the file.

        ``root``: every file the scene names (meshes, textures) must resolve, symlinks
        followed, inside this folder, as must ``path`` itself: for scenes from others."""
        from rawk.scene import loader   # the loader builds Scenes, so it imports this module
        return loader.load(path, root)

    @classmethod
    def from_dict(cls, data: Any, base_dir: str | Path = ".", source: str = "<dict>",
                  root: str | Path | None = None) -> Scene:
        """Build a scene from parsed scene-file JSON (see docs/scene-format.md); ``root`` as
        in :meth:`load`."""
        from rawk.scene import loader
        return loader.from_dict(data, base_dir, source, root)
