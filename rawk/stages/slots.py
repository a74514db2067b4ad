"""The slots several stages share, declared once: the G-buffer's layouts and material ids,
the radiance targets, and the shadow maps' value. A stage imports these, never another
stage, so a replacement for any stage only has to honour what is written here.

Well-known slots (by the built-in stages; a custom stage may read any of them):

- ``depth`` R32F linear view depth (0 where nothing was hit), ``zbuffer`` the depth-stencil
  attachment (stencil = material id), ``gbuffer.normal`` / ``gbuffer.albedo`` /
  ``gbuffer.specular`` in the layout :data:`LAYOUTS` names (decode them with
  glsl/include/gbuffer.glsl and :func:`gbuffer_defines`), ``gbuffer.instance`` R32I;
- ``shadows`` a :class:`ShadowMaps` value; ``light`` (and ``light.specular``) the light
  buffer; ``hdr`` RGBA32F linear radiance; ``post`` radiance after post effects; ``color``
  RGBA8 display-ready.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import moderngl

from ..materials import SCREEN_SPACE_KINDS
from .base import Target, Value

# Material ids in the stencil and in gbuffer.albedo.a (exact in fp16 and as an 8-bit code:
# at most 255): opaque 0 and each screen-space kind's own (rawk/materials.py: skin 1,
# marble 2). 0 is also what the stencil is cleared to, so pixels that hit nothing read as
# opaque.
MATERIAL_ID = {"opaque": 0, **{k.name: k.id for k in SCREEN_SPACE_KINDS.values()}}

# The colour targets of each G-buffer layout (setting ``gbuffer``; their channels are those
# of glsl/include/gbuffer.glsl). full: 8 + 8 + 8 bytes; compact: 4 + 4 + 4. Both add the R32F
# depth and the depth-stencil zbuffer (4 + 4 bytes).
LAYOUTS: dict[str, dict[str, Target]] = {
    "full": {"gbuffer.normal": Target("rgba16f"),      # xyz view normal, w specular power
             "gbuffer.albedo": Target("rgba16f"),      # rgb linear albedo, a material id
             "gbuffer.specular": Target("rgba16f")},   # rgb specular colour
    "compact": {"gbuffer.normal": Target("rg16"),      # octahedral view normal
                "gbuffer.albedo": Target("rgba8"),     # rgb sqrt(albedo), a material id
                "gbuffer.specular": Target("rgba8")},   # rgb sqrt(specular colour), a power
}


def gbuffer_defines(settings) -> dict[str, bool]:
    """The defines glsl/include/gbuffer.glsl needs: every program that reads the G-buffer's
    colour targets (or writes them) is built with these."""
    return {"GBUFFER_COMPACT": settings.get("gbuffer") == "compact"}




def normal_samplers(settings) -> dict[str, str]:
    """The slots ``gbuffer_normal_power()`` reads, by sampler: the compact layout keeps the
    specular power in the specular target's alpha."""
    out = {"s_normal": "gbuffer.normal"}
    if settings.get("gbuffer") == "compact":
        out["s_specular"] = "gbuffer.specular"
    return out


# ``hdr`` is fp32 whatever the light buffer: frame.hdr reads it back as float32, and an
# fp16 target's conversion cost more than the rest of a 1080p readback (NVIDIA H100: 13 ms
# for numpy's fp16 -> fp32, against 1.6 ms to read; BENCHMARKS.md).
HDR = Target("rgba32f")


def radiance_target(settings) -> Target:
    """Format of the radiance targets the skin and bloom stages derive from ``hdr``: the
    light buffer's precision, fp32 when the user asked for fp32."""
    return Target("rgba32f" if settings.light_buffer == "rgba32f" else "rgba16f")


SHADOWS = Value("ShadowMaps")


@dataclass
class Batch:
    """Shadowed lights the light pass draws together, once ``prepare`` (if any) rendered
    the maps they need; ``vao(program)`` gives their vertex array."""
    count: int
    prepare: Callable[[], None] | None
    vao: Callable[[moderngl.Program], moderngl.VertexArray]


@dataclass
class ShadowMaps:
    """The ``shadows`` slot: every visible shadowed light's cube map, six layers of one
    2D array texture of distances (glsl/include/shadow.glsl samples it). With more such
    lights than the pool holds, ``batches`` after the first render their maps when a pass
    calls ``prepare``; ``layers`` maps ``id(light)`` to its first layer once the last batch
    is resident (the forward passes light with those)."""
    texture: moderngl.TextureArray
    resolution: int
    batches: list[Batch] = field(default_factory=list)
    layers: dict[int, int] = field(default_factory=dict)

    def uniforms(self, io, program, settings) -> None:
        """Bind the maps and set shadow.glsl's uniforms on ``program``."""
        io.bind(program, s_shadow=self.texture)
        io.uniforms(program, u_shadow_res=float(self.resolution), u_esm_k=settings.shadow.esm_k,
                    u_bias=settings.shadow.bias, u_view_to_world=io.view.view[:3, :3].T)
