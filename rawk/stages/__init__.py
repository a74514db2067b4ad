"""Render stages and the contract they are written against.

A stage subclasses :class:`Stage`, declares the slots it reads and writes, and draws in
``execute(io)`` through the :class:`FrameIO` it is handed; the pipeline orders the stages
from those declarations (docs/stages.md walks through writing one). The built-in stages
below make up the default pipeline; :func:`default_stages` gives a fresh list of them.
"""
from .aa import AntiAliasStage
from .base import FORMATS, OVER, FrameIO, Stage, Target, Value, View
from .bloom import BloomStage
from .display import DisplayStage
from .geometry import GeometryStage
from .lighting import LightingStage
from .resolve import ResolveStage
from .shadows import ShadowStage
from .skin import ScatterStage, SkinStage, scatter_stages
from .slots import (HDR, LAYOUTS, MATERIAL_ID, Batch, ShadowMaps, SunShadows, ambient_defines,
                    ambient_uniforms, gbuffer_defines, radiance_target)
from .sun import SunShadowStage
from .table import stage_table
from .transparent import ForwardStage, TransparentStage


def default_stages() -> list[Stage]:
    # ForwardStage replaces geometry, lighting, resolve and the scattering passes under
    # pipeline=forward. scatter_stages(): one ScatterStage per screen-space kind of
    # rawk/materials.py (skin, marble), each named after its kind.
    return [GeometryStage(), ShadowStage(), SunShadowStage(), LightingStage(), ResolveStage(),
            ForwardStage(), *scatter_stages(), TransparentStage(), BloomStage(), DisplayStage(),
            AntiAliasStage()]


__all__ = ["Stage", "Target", "Value", "OVER", "FORMATS", "FrameIO", "View", "ShadowMaps", "SunShadows", "Batch",
           "HDR", "LAYOUTS", "MATERIAL_ID", "gbuffer_defines", "ambient_defines", "ambient_uniforms",
           "radiance_target", "default_stages", "stage_table",
           "GeometryStage", "ShadowStage", "SunShadowStage", "LightingStage", "ResolveStage", "ForwardStage",
           "ScatterStage", "SkinStage", "scatter_stages",
           "TransparentStage", "BloomStage", "DisplayStage", "AntiAliasStage"]
