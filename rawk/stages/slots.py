"""The slots several stages share, declared once: the G-buffer's layouts and material ids,
the radiance targets, and the shadow maps' value. A stage imports these, never another
stage, so a replacement for any stage only has to honour what is written here.

Well-known slots (by the built-in stages; a custom stage may read any of them):

- ``depth`` R32F linear view depth (0 where nothing was hit), ``zbuffer`` the depth-stencil
  attachment (stencil = material id), ``gbuffer.normal`` / ``gbuffer.albedo`` /
  ``gbuffer.specular`` in the layout :data:`LAYOUTS` names (decode them with
  glsl/include/gbuffer.glsl and :func:`gbuffer_defines`), ``gbuffer.instance`` R32I;
- ``shadows`` a :class:`ShadowMaps` value; ``sun_shadows`` a :class:`SunShadows` value;
  ``light`` (and ``light.specular``) the light
  buffer; ``hdr`` RGBA32F linear radiance; ``post`` radiance after post effects; ``color``
  RGBA8 display-ready.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import moderngl

import numpy as np

from ..materials import SCREEN_SPACE_KINDS
from ..scene.ambient import HemisphereAmbient, ambient_terms
from .base import Target, Value, members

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


def ambient_defines(scene) -> dict[str, bool]:
    """The define glsl/include/ambient.glsl needs: every program that adds ambient light is
    built with it. A colour compiles to the constant, reading no normal."""
    return {"AMBIENT_HEMISPHERE": isinstance(scene.ambient, HemisphereAmbient)}


def ambient_uniforms(scene, rotation) -> dict:
    """The uniforms of glsl/include/ambient.glsl, the sky's direction turned by ``rotation``
    (3x3, world -> the shading space: the view's for G-buffer normals)."""
    centre, half, up = ambient_terms(scene.ambient)
    return {"u_ambient": centre, "u_ambient_half": half,
            "u_ambient_up": tuple(map(float, rotation @ np.asarray(up, np.float64)))}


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


SUN_SHADOWS = Value("SunShadows")
# Directional lights one sun pass (and the forward shader) lights, and how many of them
# may be shadowed (glsl/include/cascades.glsl's arrays).
MAX_SUNS = 16
MAX_SHADOWED_SUNS = 4
MAX_CASCADES = 4


@dataclass
class SunShadows:
    """The ``sun_shadows`` slot: the cascades of every shadowed directional light, layers of
    one 2D array texture of depths along the light over the scene's depth range
    (glsl/include/cascades.glsl samples it). ``layers`` maps ``id(light)`` to its first
    layer (``cascades`` layers a light, in the order of ``matrices``)."""
    texture: moderngl.TextureArray
    resolution: int
    cascades: int
    ends: tuple           # view depth where each cascade ends, nearest first
    texels: tuple         # world size of a texel of each cascade
    matrices: dict        # id(light) -> (cascades, 4, 4) world -> cascade clip (z: [-1, 1] over the range)
    layers: dict          # id(light) -> first layer
    depth_ranges: dict    # id(light) -> the world length along the light stored depths span

    def uniforms(self, io, program, settings, suns, to_world) -> None:
        """Bind the maps and set cascades.glsl's uniforms on ``program`` for ``suns`` (the
        shadowed ones among them, in order), shading in the space ``to_world`` (4x4) maps
        to world space."""
        io.bind(program, s_sun_shadow=self.texture)
        pad = lambda v: tuple(v) + (v[-1],) * (MAX_CASCADES - len(v))
        mats = [np.eye(4)] * (MAX_SHADOWED_SUNS * MAX_CASCADES)
        # ESM's k is per unit of the cascade's width (2 half sides = texels x resolution), as a
        # cube map's is per unit of its light's extent: stored depths span depth_ranges.
        ks = np.zeros(MAX_SHADOWED_SUNS * MAX_CASCADES, np.float32)
        shadowed = [l for l in suns if id(l) in self.matrices]
        for k, light in enumerate(shadowed):
            for c, m in enumerate(self.matrices[id(light)]):
                mats[k * MAX_CASCADES + c] = m @ to_world
                ks[k * MAX_CASCADES + c] = (settings.shadow.esm_k * self.depth_ranges[id(light)]
                                            / (self.texels[c] * self.resolution))
        io.uniforms(program, u_sun_res=float(self.resolution), u_sun_cascades=self.cascades,
                    u_sun_ends=pad(self.ends), u_sun_texel=pad(self.texels), u_sun_bias=settings.sun.bias)
        table = members(program)
        for name, data in (("u_cascade", np.transpose(mats, (0, 2, 1))), ("u_sun_k", ks)):
            if name in table:
                table[name].write(np.ascontiguousarray(data, np.float32).tobytes())


def sun_defines() -> dict[str, int]:
    """The array sizes of glsl/lighting/sun.frag and glsl/include/cascades.glsl."""
    return {"MAX_SUNS": MAX_SUNS, "MAX_SHADOWED_SUNS": MAX_SHADOWED_SUNS, "MAX_CASCADES": MAX_CASCADES}


def sun_groups(suns) -> list[list]:
    """``suns`` in order, in groups one pass lights: at most MAX_SUNS, MAX_SHADOWED_SUNS of
    them shadowed."""
    groups: list[list] = [[]]
    for light in suns:
        group = groups[-1]
        if len(group) == MAX_SUNS or (light.shadows and sum(l.shadows for l in group) == MAX_SHADOWED_SUNS):
            groups.append(group := [])
        group.append(light)
    return groups if groups[0] else []


def sun_uniforms(io, program, suns, rotation, to_world, sun_shadows, settings) -> None:
    """The uniforms of a pass lighting ``suns`` (one of :func:`sun_groups`): directions of
    travel turned by ``rotation`` (3x3, world -> the shading space), colour * intensity,
    each shadowed one's index and first layer in ``sun_shadows`` (None: none is shadowed),
    whose cascades are set up for the shading space ``to_world`` (4x4) maps to world."""
    dirs = np.zeros((MAX_SUNS, 3), np.float32)
    colors = np.zeros((MAX_SUNS, 3), np.float32)
    shadow = np.full(MAX_SUNS, -1, np.int32)
    layer = np.zeros(MAX_SUNS, np.int32)
    k = 0
    for i, light in enumerate(suns):
        dirs[i] = rotation @ np.asarray(light.direction, np.float64)
        colors[i] = np.asarray(light.color, np.float64) * light.intensity
        if sun_shadows is not None and id(light) in sun_shadows.layers:
            shadow[i], layer[i] = k, sun_shadows.layers[id(light)]
            k += 1
    table = members(program)
    for name, data in (("u_sun_dir", dirs), ("u_sun_color", colors), ("u_sun_shadow", shadow),
                       ("u_sun_layer", layer)):
        if name in table:
            table[name].write(data.tobytes())
    io.uniforms(program, u_sun_count=len(suns))
    if sun_shadows is not None:
        sun_shadows.uniforms(io, program, settings, suns, to_world)
