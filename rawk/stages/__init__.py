"""The render stages, in the order the pipeline runs them."""
from .base import Stage, Target
from .display import DisplayStage
from .geometry import GeometryStage
from .lighting import LightingStage
from .resolve import ResolveStage
from .shadows import ShadowStage


def default_stages() -> list[Stage]:
    return [GeometryStage(), ShadowStage(), LightingStage(), ResolveStage(), DisplayStage()]


__all__ = ["Stage", "Target", "default_stages", "GeometryStage", "ShadowStage", "LightingStage",
           "ResolveStage", "DisplayStage"]
