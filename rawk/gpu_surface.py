"""What a material's maps and model-file parameters add to a draw (:class:`Surface`): the
geometry pass's shader variant (defines), its textures and uniforms, and what the shadow
maps need of it (a cut-out's alpha, double-sidedness).

A material that uses none of them has no Surface: its parts are drawn exactly as before
these existed. Surfaces are built by :class:`rawk.gpu_scene.GpuScene` and shared by the
parts whose materials agree on every value (so those parts still batch together).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .scene import Material
from .scene.material import MAPS

# Every define of glsl/geometry/gbuffer.{vert,frag} besides TEXTURED, VERTEX_COLOR, IDS and
# the layout's; a plain program has each at 0.
DEFINES = ("UV", "METAL_ROUGH", "MR_MAP", "SPECULAR_MAP", "NORMAL_MAP", "EMISSION",
           "EMISSIVE_MAP", "OCCLUSION_MAP", "ALPHA_CUTOFF", "UV_TRANSFORM")
PLAIN = {name: False for name in DEFINES}

# Each map: the material field, its sampler, its uv-transform uniform, and whether it is
# sRGB colour (decoded by the hardware) or linear data.
SAMPLERS = {"texture": ("s_texture", "u_uv_base"),
            "metallic_roughness_map": ("s_metal_rough", "u_uv_mr"),
            "specular_map": ("s_specular_map", "u_uv_specular"),
            "normal_map": ("s_normal_map", "u_uv_normal"),
            "emissive_map": ("s_emissive_map", "u_uv_emissive"),
            "occlusion_map": ("s_occlusion_map", "u_uv_occlusion")}


@dataclass(eq=False)
class Surface:
    """The per-material additions of a part's draw (see the module docstring)."""
    key: tuple                       # equal keys: one Surface, and one batch
    order: int                       # sort key among surfaces (draw order of the batches)
    defines: dict[str, bool]         # the geometry pass's variant (DEFINES)
    maps: dict[str, object]          # sampler -> moderngl.Texture (besides s_texture)
    uniforms: dict[str, object]
    alpha_cutoff: float | None       # a cut-out: shadow maps test the base colour's alpha
    alpha: float                     # the alpha that the texture's alpha multiplies
    uv_base: np.ndarray              # the base colour texture's 2x3 uv transform
    double_sided: bool               # never culled, in shadow maps too
    tangents: bool = field(default=False)   # draws need the mesh's tangent buffer

    @property
    def shadowed_apart(self) -> bool:
        """Drawn into shadow maps by rawk/stages/shadow_surfaces.py: a cut-out or double-sided."""
        return self.alpha_cutoff is not None or self.double_sided

    @property
    def shadow_key(self) -> tuple:
        """What changes a shadow map when it changes."""
        return (self.alpha_cutoff, self.alpha, self.double_sided, self.uv_base.tobytes())


def describe(material: Material, geometry) -> tuple[dict[str, bool], dict[str, str], dict] | None:
    """(defines, {map field: sampler}, uniforms) of a material on a geometry, or None for a
    material that needs nothing beyond the plain pass. GL-free. The base colour texture is
    the batch's own (``s_texture``), not among the maps."""
    if material.kind == "transparent":   # blended as before: factors and `texture` only
        return None
    textured = geometry.texcoords is not None
    d = dict(PLAIN)
    maps: dict[str, str] = {}
    uniforms: dict = {}
    if material.metallic is not None and (
            material.metallic_roughness_map is not None
            or (material.metallic > 0 and (material.texture is not None or geometry.colors is not None))):
        d["METAL_ROUGH"] = True
        uniforms.update(u_base=tuple(material.albedo),
                        u_metal_rough=(material.metallic, material.roughness))
        if material.metallic_roughness_map is not None:
            d["MR_MAP"] = True
            maps["metallic_roughness_map"] = "s_metal_rough"
    if material.metallic is None and material.specular_map is not None:
        d["SPECULAR_MAP"] = True
        maps["specular_map"] = "s_specular_map"
    if material.normal_map is not None and textured:
        d["NORMAL_MAP"] = True
        maps["normal_map"] = "s_normal_map"
        uniforms["u_normal_scale"] = material.normal_scale
    if material.emits:
        d["EMISSION"] = True
        uniforms.update(u_emissive=tuple(material.emissive),
                        u_occlusion_strength=material.occlusion_strength)
        if material.emissive_map is not None and any(material.emissive):
            d["EMISSIVE_MAP"] = True
            maps["emissive_map"] = "s_emissive_map"
        if material.occlusion_map is not None:
            d["OCCLUSION_MAP"] = True
            maps["occlusion_map"] = "s_occlusion_map"
    if material.alpha_cutoff is not None:
        d["ALPHA_CUTOFF"] = True
        uniforms.update(u_alpha=material.opacity, u_alpha_cutoff=material.alpha_cutoff)
    sampled = list(maps) + ["texture"] * (material.texture is not None)
    if any(material.uv_transform(name).tobytes() != _IDENTITY for name in sampled):
        d["UV_TRANSFORM"] = True
        for name in sampled:
            uniforms[SAMPLERS[name][1]] = material.uv_transform(name)
    if not any(d.values()) and not material.double_sided:
        return None
    d["UV"] = bool(sampled)
    return d, maps, uniforms


_orders = itertools.count(1)
_IDENTITY = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]).tobytes()


def build(material: Material, geometry, texture: Callable, cache: dict) -> Surface | None:
    """The Surface of a material on a geometry, from ``cache`` when an equal one exists.
    ``texture(image, srgb, name)`` gives the GPU texture of map field ``name``, read as the
    material's sampler for it says."""
    described = describe(material, geometry)
    if described is None:
        return None
    defines, fields, uniforms = described
    maps = {sampler: texture(getattr(material, name), MAPS[name] == "srgb", name)
            for name, sampler in fields.items()}
    cutoff = material.alpha_cutoff
    key = (tuple(sorted(defines.items())), tuple((s, t.glo) for s, t in sorted(maps.items())),
           tuple((k, np.asarray(v).tobytes()) for k, v in sorted(uniforms.items())),
           cutoff, material.opacity if cutoff is not None else None, material.double_sided)
    found = cache.get(key)
    if found is None:
        found = Surface(key, next(_orders), defines, maps, uniforms, cutoff, material.opacity,
                        material.uv_transform("texture"), material.double_sided,
                        defines["NORMAL_MAP"])
        cache[key] = found
    return found


_emitting: list = [None, False]   # (the scene's state when last asked, the answer)


def scene_emits(scene) -> bool:
    """Whether any part of ``scene`` has a material that emits or occludes ambient light
    (``Material.emits``): the geometry pass then writes ``gbuffer.emission`` and resolve
    reads it. Scanned again only when something in the scene changed."""
    from .scene import last_stamp
    key = (id(scene), scene.structure_version, last_stamp())
    if _emitting[0] != key:
        _emitting[:] = [key, any(m.emits for inst in scene.meshes for m in inst.part_materials())]
    return _emitting[1]
