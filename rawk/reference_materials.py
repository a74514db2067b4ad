"""The materials of rawk.reference where rays hit them, in float64: textures sampled
bilinearly or nearest as their samplers' ``mag`` says, wrapped per axis as GL wraps (sRGB
colour decoded before filtering, maps of linear data as they are), each at its own
transformed texture coordinates; glTF's metallic-roughness per texel; normal maps
on the interpolated tangent frame; emission and ambient occlusion; cut-out holes.

The same definitions as glsl/geometry/gbuffer.frag (docs/scene-format.md, "Model-file
materials"); what the GPU approximates (mipmaps, and with them the samplers' ``min``) is
left out.
"""
from __future__ import annotations

import numpy as np

from .model import SRGB_DECODE_KNEE, SRGB_GAMMA, SRGB_OFFSET, SRGB_SCALE, SRGB_SLOPE
from .scene import Material
from .scene.material import Sampler, metal_rough


def srgb_decode(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded to linear, as GL decodes an sRGB texture's texels."""
    return np.where(c <= SRGB_DECODE_KNEE, c / SRGB_SLOPE, ((c + SRGB_OFFSET) / SRGB_SCALE) ** SRGB_GAMMA)


# GL's wraps of an integer texel coordinate i on an axis of ``size`` texels (the GL 4.6
# spec's table 8.20, which GL 3.3 hardware follows), applied to each texel a filter reads.
def wrap_repeat(i: np.ndarray, size: int) -> np.ndarray:
    return np.mod(i, size)


def wrap_clamp_to_edge(i: np.ndarray, size: int) -> np.ndarray:
    return np.clip(i, 0, size - 1)


def wrap_mirrored_repeat(i: np.ndarray, size: int) -> np.ndarray:
    """(size - 1) - mirror(mod(i, 2 size) - size), mirror(a) = a if a >= 0 else -(1 + a)."""
    a = np.mod(i, 2 * size) - size
    return (size - 1) - np.where(a >= 0, a, -(1 + a))


WRAPS = {"repeat": wrap_repeat, "clamp_to_edge": wrap_clamp_to_edge,
         "mirrored_repeat": wrap_mirrored_repeat}


def sample(texture: np.ndarray, uv: np.ndarray, srgb: bool = True,
           sampler: Sampler = Sampler()) -> np.ndarray:
    """(P, 4) texels at uv (v = 0 at the image's bottom row), bilinear (or nearest: the
    sampler's ``mag``) and wrapped per axis as ``sampler`` says: rgb decoded from sRGB
    before filtering when ``srgb`` (as GL does for an sRGB texture), alpha and linear maps
    as stored (code / 255)."""
    h, w = texture.shape[:2]
    wrap_x, wrap_y = WRAPS[sampler.wrap_s], WRAPS[sampler.wrap_t]
    x, y = uv[:, 0] * w, (1.0 - uv[:, 1]) * h         # image rows run top-first

    def texel(row: np.ndarray, col: np.ndarray) -> np.ndarray:
        c = texture[wrap_y(row, h), wrap_x(col, w), :4] / 255.0
        if srgb:
            c[:, :3] = srgb_decode(c[:, :3])
        return c

    if sampler.mag == "nearest":
        return texel(np.floor(y).astype(np.int64), np.floor(x).astype(np.int64))
    x, y = x - 0.5, y - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    return ((texel(y0, x0) * (1 - fx) + texel(y0, x0 + 1) * fx) * (1 - fy)
            + (texel(y0 + 1, x0) * (1 - fx) + texel(y0 + 1, x0 + 1) * fx) * fy)


def map_uv(material: Material, name: str, uv: np.ndarray) -> np.ndarray:
    """Texture ``name``'s coordinates: its uv transform applied to the texcoords."""
    m = material.uv_transform(name)
    return uv @ m[:, :2].T + m[:, 2]


def sample_map(material: Material, name: str, uv: np.ndarray, srgb: bool = True) -> np.ndarray:
    """Texture field ``name`` of the material at its transformed texcoords, read through its
    sampler."""
    return sample(getattr(material, name), map_uv(material, name, uv), srgb, material.sampler(name))


def holes(material: Material, uv: np.ndarray) -> np.ndarray:
    """Where a cut-out material is a hole: opacity × the texture's alpha below the cut-off."""
    alpha = np.full(len(uv), material.opacity)
    if material.texture is not None:
        alpha *= sample_map(material, "texture", uv)[:, 3]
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
            # blended parts read `texture` without its uv transform (but through its sampler)
            albedo = albedo * sample(material.texture, uv, True, material.sampler("texture"))[:, :3]
        return {"albedo": albedo, "specular": np.tile(specular, (count, 1)),
                "power": np.full(count, power), "emission": np.zeros((count, 3)),
                "occlusion": np.ones(count), "normal": n}
    base = colors * material.albedo
    if material.texture is not None:
        base = base * sample_map(material, "texture", uv)[:, :3]
    if material.metallic is None:
        albedo, specular = base, np.tile(material.specular_rgb, (count, 1))
        power = np.full(count, material.specular_power)
        if material.specular_map is not None:
            specular = specular * sample_map(material, "specular_map", uv)[:, :3]
    else:
        metal, rough = np.full(count, material.metallic), np.full(count, material.roughness)
        if material.metallic_roughness_map is not None:
            mr = sample_map(material, "metallic_roughness_map", uv, srgb=False)
            metal, rough = metal * mr[:, 2], rough * mr[:, 1]
        albedo, specular, power = metal_rough(base, metal, rough)
    emission, occlusion = np.zeros((count, 3)), np.ones(count)
    if material.emits:
        emission = np.tile(material.emissive, (count, 1))
        if material.emissive_map is not None and any(material.emissive):
            emission = emission * sample_map(material, "emissive_map", uv)[:, :3]
        if material.occlusion_map is not None:
            occ = sample_map(material, "occlusion_map", uv, srgb=False)[:, 0]
            occlusion = 1.0 + material.occlusion_strength * (occ - 1.0)
    if material.normal_map is not None and tangent is not None:
        tn = sample_map(material, "normal_map", uv, srgb=False)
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
