"""The render stages, in the order the pipeline runs them."""
from .aa import AntiAliasStage
from .base import Stage, Target
from .bloom import BloomStage
from .display import DisplayStage
from .geometry import GeometryStage
from .lighting import LightingStage
from .resolve import ResolveStage
from .shadows import ShadowStage
from .skin import SkinStage
from .transparent import ForwardStage, TransparentStage


def default_stages() -> list[Stage]:
    # ForwardStage replaces geometry, lighting, resolve and skin under pipeline=forward.
    return [GeometryStage(), ShadowStage(), LightingStage(), ResolveStage(), ForwardStage(),
            SkinStage(), TransparentStage(), BloomStage(), DisplayStage(), AntiAliasStage()]


__all__ = ["Stage", "Target", "default_stages", "GeometryStage", "ShadowStage", "LightingStage",
           "ResolveStage", "ForwardStage", "SkinStage", "TransparentStage", "BloomStage", "DisplayStage", "AntiAliasStage"]
