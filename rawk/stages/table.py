"""The README's stage table, generated from the stages' declarations: each stage's name,
when it runs, the slots it reads, the slots it writes with their formats (for a set of
settings: the defaults unless given) and what it does. Two columns are words, not
declarations. "runs when" (``needed`` is code) is the stage's ``when`` attribute, else
:data:`WHEN` (the built-in stages'), else "always" for a stage with no ``needed`` of its
own; "does" is its ``does`` attribute, else :data:`DOES`, else its class docstring's first
line."""
from __future__ import annotations

from typing import Sequence

from .base import OVER, Stage, Target, Value

# The built-in stages' ``needed``, in words (and what runs them together).
WHEN = {
    "geometry": "`pipeline=prepass`",
    "shadows": "a light has `shadows: true`",
    "lighting": "`pipeline=prepass` and a light can contribute",
    "resolve": "`pipeline=prepass`; takes in display's pass when display comes next (`resolve+display`)",
    "forward": "`pipeline=forward` (instead of geometry, lighting, resolve and the scattering kinds)",
    "transparent": "a `transparent` material",
    "bloom": "`bloom.strength` > 0",
    "display": "always",
    "aa": "`aa` ≠ none",
}

# What the built-in stages do, in a line.
DOES = {
    "geometry": "every opaque and screen-space-kind part into the G-buffer, one instanced draw per mesh "
                "(`gbuffer=compact`: RG16 octahedral normals and two RGBA8 targets); `depth` is "
                "the linear view depth where the pixel's ray meets the triangle's plane, the "
                "stencil the material id",
    "shadows": "renders the cube maps (six layers of one array texture a light) that changed, "
               "within `shadow.cache_mb`",
    "lighting": "the light buffer: RGB Σ Att·N·L·C, A Σ lum(Att·N·L·(N·H)ⁿ·C) (`specular=rgb`: "
                "RGB specular in `light.specular`), by per-light boxes, tiles or a compute pass",
    "resolve": "`hdr` = ambient·albedo + light·albedo + specular (background where nothing was hit); "
               "a hemisphere `ambient` is taken at each pixel's normal (then `gbuffer.normal` is read)",
    "forward": "every part lit in one pass by the lights touching it (the baseline)",
    "transparent": "forward-lit blended objects over `hdr` (`sorted`, or `wboit` with two sums)",
    "bloom": "`post` = `hdr` + bloom (`frame.hdr` stays as it was)",
    "display": "`color` from `post` or `hdr`: exposure, tone map, sRGB",
    "aa": "FXAA or MLAA of `color`",
}

_FORMAT = {"rgba8": "RGBA8", "rg16": "RG16", "rgba16f": "RGBA16F", "rgba32f": "RGBA32F",
           "r32f": "R32F", "r32i": "R32I", "depth24": "DEPTH24", "depth24s8": "DEPTH24 + STENCIL8"}


def when(stage: Stage) -> str:
    """When ``stage`` runs, in words."""
    text = getattr(stage, "when", None) or WHEN.get(stage.name)
    if text:
        return text
    return "always" if type(stage).needed is Stage.needed else "when its `needed` is true"


def does(stage: Stage) -> str:
    """What ``stage`` does, in a line."""
    text = getattr(stage, "does", None) or DOES.get(stage.name)
    if not text:
        doc = (type(stage).__doc__ or "").strip()
        text = doc.splitlines()[0] if doc else ""
    return text


def _target(target: Target) -> str:
    size = "" if target.scale == 1 else f" at {_fraction(target.scale)} size"
    return _FORMAT.get(target.format, target.format) + size


def _fraction(scale: float) -> str:
    inverse = 1.0 / scale
    return f"1/{inverse:.0f}" if inverse == round(inverse) else f"{scale:g}"


def _writes(stage: Stage, settings) -> str:
    reads = set(stage.reads(settings))
    out = []
    for slot, target in stage.writes(settings).items():
        if target is OVER:
            out.append(f"over `{slot}`")
        elif isinstance(target, Value):
            out.append(f"`{slot}` ({target.kind})")
        else:
            out.append(f"`{slot}` {_target(target)}" + (" (in place)" if slot in reads else ""))
    for slot, target in stage.optional_writes(settings).items():
        out.append(f"`{slot}` {_target(target)} (when read)")
    return ", ".join(out) or "–"


def _reads(stage: Stage, settings) -> str:
    out = [f"`{slot}`" for slot in stage.reads(settings)]
    out += [f"`{slot}` (if written)" for slot in stage.optional_reads(settings)]
    return ", ".join(out) or "the scene"


def stage_table(settings=None, stages: Sequence[Stage] | None = None) -> str:
    """A Markdown table of ``stages`` (default: :func:`rawk.stages.default_stages`) as
    ``settings`` (default: ``Settings()``) declare them, one row a stage in list order."""
    from ..settings import Settings
    from . import default_stages
    settings = Settings() if settings is None else settings
    stages = default_stages() if stages is None else stages
    rows = ["| stage | runs when | reads | writes | does |", "|---|---|---|---|---|"]
    for st in stages:
        rows.append(f"| `{st.name}` | {when(st)} | {_reads(st, settings)} | {_writes(st, settings)} "
                    f"| {does(st)} |")
    return "\n".join(rows)


__all__ = ["stage_table", "when", "does", "WHEN", "DOES"]
