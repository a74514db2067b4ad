"""The materials of rawk.reference where rays hit them, in float64: textures sampled
bilinearly (sRGB colour decoded before filtering, maps of linear data as they are), each at
its own transformed texture coordinates; glTF's metallic-roughness per texel; normal maps
on the interpolated tangent frame; emission and ambient occlusion; cut-out holes.

The same definitions as glsl/geometry/gbuffer.frag (docs/scene-format.md, "Model-file
materials"); what the GPU approximates (mipmaps) is left out.
"""
from __future__ import annotations

import numpy as np

from .model import SRGB_DECODE_KNEE, SRGB_GAMMA, SRGB_OFFSET, SRGB_SCALE, SRGB_SLOPE
from .scene import Material
from .scene.material import metal_rough


def srgb_decode(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded to linear, as GL decodes an sRGB texture's texels."""
    return np.where(c <= SRGB_DECODE_KNEE, c / SRGB_SLOPE, ((c + SRGB_OFFSET) / SRGB_SCALE) ** SRGB_GAMMA)


def sample(texture: np.ndarray, uv: np.ndarray, srgb: bool = True) -> np.ndarray:
    """(P, 4) bilinear, repeat-wrapped texels at uv (v = 0 at the image's bottom row): rgb
    decoded from sRGB before filtering when ``srgb`` (as GL does for an sRGB texture), alpha
    and linear maps as stored (code / 255)."""
    h, w = texture.shape[:2]
    x = uv[:, 0] * w - 0.5
    y = (1.0 - uv[:, 1]) * h - 0.5          # image rows run top-first
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def texel(dy: int, dx: int) -> np.ndarray:
        c = texture[(y0 + dy) % h, (x0 + dx) % w, :4] / 255.0
        if srgb:
            c[:, :3] = srgb_decode(c[:, :3])
        return c

    return ((texel(0, 0) * (1 - fx) + texel(0, 1) * fx) * (1 - fy)
            + (texel(1, 0) * (1 - fx) + texel(1, 1) * fx) * fy)


def map_uv(material: Material, name: str, uv: np.ndarray) -> np.ndarray:
    """Texture ``name``'s coordinates: its uv transform applied to the texcoords."""
    m = material.uv_transform(name)
    return uv @ m[:, :2].T + m[:, 2]


def holes(material: Material, uv: np.ndarray) -> np.ndarray:
    """Where a cut-out material is a hole: opacity × the texture's alpha below the cut-off."""
    alpha = np.full(len(uv), material.opacity)
    if material.texture is not None:
        alpha *= sample(material.texture, map_uv(material, "texture", uv))[:, 3]
    return alpha < material.alpha_cutoff


def shading(material: Material, uv: np.ndarray, colors: np.ndarray, n: np.ndarray,
            tangent: np.ndarray | None, bitangent: np.ndarray | None) -> dict[str, np.ndarray]:
    """The shading inputs of ``material`` at P points: texcoords uv (P, 2), interpolated
    vertex colours (P, 3), the unit normal n (P, 3) before the two-sided flip, and the
    interpolated tangent and bitangent (P, 3) of a normal-mapped part (else None). Returns
    albedo, specular (P, 3), power (P,), emission (P, 3), occlusion (P,) and normal (P, 3)."""
    count = len(uv)
    if material.kind == "transparent":       # blended: the factors and `texture` only
        albedo, specular, power = material.constants()
        albedo = colors * albedo
        if material.texture is not None:
            albedo = albedo * sample(material.texture, uv)[:, :3]
        return {"albedo": albedo, "specular": np.tile(specular, (count, 1)),
                "power": np.full(count, power), "emission": np.zeros((count, 3)),
                "occlusion": np.ones(count), "normal": n}
    base = colors * material.albedo
    if material.texture is not None:
        base = base * sample(material.texture, map_uv(material, "texture", uv))[:, :3]
    if material.metallic is None:
        albedo, specular = base, np.tile(material.specular_rgb, (count, 1))
        power = np.full(count, material.specular_power)
        if material.specular_map is not None:
            specular = specular * sample(material.specular_map,
                                         map_uv(material, "specular_map", uv))[:, :3]
    else:
        metal, rough = np.full(count, material.metallic), np.full(count, material.roughness)
        if material.metallic_roughness_map is not None:
            mr = sample(material.metallic_roughness_map,
                        map_uv(material, "metallic_roughness_map", uv), srgb=False)
            metal, rough = metal * mr[:, 2], rough * mr[:, 1]
        albedo, specular, power = metal_rough(base, metal, rough)
    emission, occlusion = np.zeros((count, 3)), np.ones(count)
    if material.emits:
        emission = np.tile(material.emissive, (count, 1))
        if material.emissive_map is not None and any(material.emissive):
            emission = emission * sample(material.emissive_map,
                                         map_uv(material, "emissive_map", uv))[:, :3]
        if material.occlusion_map is not None:
            occ = sample(material.occlusion_map, map_uv(material, "occlusion_map", uv),
                         srgb=False)[:, 0]
            occlusion = 1.0 + material.occlusion_strength * (occ - 1.0)
    if material.normal_map is not None and tangent is not None:
        tn = sample(material.normal_map, map_uv(material, "normal_map", uv), srgb=False)
        tn = tn[:, :3] * 2.0 - 1.0
        mapped = (_unit(tangent) * (tn[:, 0:1] * material.normal_scale)
                  + _unit(bitangent) * (tn[:, 1:2] * material.normal_scale) + n * tn[:, 2:3])
        length = np.linalg.norm(mapped, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = np.where(length > 1e-12, mapped / length, n)
    return {"albedo": albedo, "specular": specular, "power": power, "emission": emission,
            "occlusion": occlusion, "normal": n}


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, v / length, 0.0)
