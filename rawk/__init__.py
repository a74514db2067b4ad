"""rawk: light pre-pass deferred lighting, ellipsoidal light shadows and screen-space skin
(Engel, "Deferred Lighting / Shadows / Materials", FMX 2011) for Python, on moderngl."""
from .errors import ContextError, RawkError, SceneError, SettingsError
from .renderer import Frame, Renderer
from .scene import Camera, EllipsoidLight, Material, MeshInstance, PointLight, Scene
from .settings import Settings

__version__ = "0.1.0"

__all__ = ["Camera", "ContextError", "EllipsoidLight", "Frame", "Material", "MeshInstance",
           "PointLight", "RawkError", "Renderer", "Scene", "SceneError", "Settings",
           "SettingsError", "__version__"]
