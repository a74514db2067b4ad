"""The scene model (camera, materials, lights, mesh instances) and the JSON scene loader.

Every object validates and normalises its fields on assignment and stamps ``version``
from one global counter, so the renderer can tell what changed since the last frame by
comparing integers.

Modules, each importing only those before it: ``values`` (field validators), ``ambient``
(constant or hemisphere ambient light), ``versioned`` (the objects' base), ``transforms``,
``camera``, ``material``, ``lights``; then :mod:`rawk.meshes` and :mod:`rawk.primitives`,
which build on ``values`` and ``material``; then ``instance``, ``scene`` and ``loader``
(scene files), which build on the meshes.
"""

# __all__, and the other names that modules import from rawk.scene.
from rawk.scene.ambient import HemisphereAmbient
from rawk.scene.camera import CAMERA_KEYS, POSE_FIELDS, Camera, camera_from_spec
from rawk.scene.instance import MeshInstance
from rawk.scene.lights import DirectionalLight, EllipsoidLight, Light, PointLight, SpotLight
from rawk.scene.loader import MAX_JSON_VALUES, parse_json
from rawk.scene.material import Material
from rawk.scene.scene import Scene
from rawk.scene.transforms import euler_matrix, transform_matrix
from rawk.scene.values import FLOAT32_MAX, FieldError
from rawk.scene.versioned import Versioned, last_stamp

__all__ = [
    "CAMERA_KEYS",
    "Camera",
    "camera_from_spec",
    "DirectionalLight",
    "EllipsoidLight",
    "FieldError",
    "HemisphereAmbient",
    "Light",
    "Material",
    "MeshInstance",
    "PointLight",
    "Scene",
    "SpotLight",
    "Versioned",
    "euler_matrix",
    "transform_matrix",
]
