"""The render stages, in the order the pipeline runs them."""
from .base import Stage, Target
from .display import DisplayStage
from .geometry import GeometryStage
from .lighting import LightingStage
from .resolve import ResolveStage


def default_stages() -> list[Stage]:
    return [GeometryStage(), LightingStage(), ResolveStage(), DisplayStage()]


__all__ = ["Stage", "Target", "default_stages", "GeometryStage", "LightingStage",
           "ResolveStage", "DisplayStage"]
