"""rawk: light pre-pass deferred lighting, ellipsoidal light shadows and screen-space skin
(Engel, "Deferred Lighting / Shadows / Materials", FMX 2011) for Python, on moderngl.

Importing rawk loads no OpenGL: the GL names (``rawk.Renderer``) load rawk.renderer, and
with it moderngl, when first used, so the CPU reference (rawk.reference) runs without it."""
from __future__ import annotations

import importlib
import importlib.util

from .errors import ContextError, PipelineError, RawkError, SceneError, SettingsError
from .frame import Frame
from .scene import (Camera, DirectionalLight, EllipsoidLight, HemisphereAmbient, Material,
                    MeshInstance, PointLight, Scene, SpotLight)
from .settings import Settings

__version__ = "0.1.0"

__all__ = ["Camera", "ContextError", "DirectionalLight", "EllipsoidLight", "Frame",
           "HemisphereAmbient", "Material", "MeshInstance", "PipelineError", "PointLight",
           "RawkError", "Renderer", "Scene", "SceneError", "Settings", "SettingsError", "SpotLight",
           "__version__"]

# Names whose module needs OpenGL: loaded on first access (PEP 562).
_GL_NAMES = {"Renderer": "renderer"}


def __getattr__(name: str):
    module = _GL_NAMES.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f".{module}", __name__), name)
        globals()[name] = value
        return value
    # A submodule not imported yet (``import rawk; rawk.stages``) is imported now: it was an
    # attribute as soon as rawk was imported while rawk imported the renderer eagerly.
    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
