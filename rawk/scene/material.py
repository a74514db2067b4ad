"""Materials: the surface parameters of the shading model.

Besides rawk's own parameters (albedo, a Blinn-Phong specular colour and power), a material
may carry what model files bring: glTF 2.0's metallic-roughness parameters (mapped onto the
Blinn-Phong model by :func:`metal_rough`), a tangent-space normal map, emission, ambient
occlusion, an alpha cut-out, per-texture coordinate transforms and samplers (wrap and filter
modes). Each is off by default,
and a material using none of them renders as it always did.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from rawk.materials import SCREEN_SPACE_KINDS
from rawk.model import HALF_MAX
from rawk.scene.values import (Field, Invalid, Vec3, boolean, capped, choice, finite,
                               non_negative, number, radiance, reflectance, show_value,
                               string, suggest, texture, vector)
from rawk.scene.versioned import Versioned

# glTF 2.0's metallic-roughness model on the Blinn-Phong one (docs/scene-format.md,
# "Model-file materials"): the reflectance of a dielectric at normal incidence, and the
# largest specular power roughness maps to (2^12 - 1, the compact G-buffer's largest).
DIELECTRIC_F0 = 0.04
ROUGH_POWER_MAX = 4095.0

# The textures a material may hold beside `texture` (the base colour), and how each is
# stored: sRGB-encoded colour (decoded on sampling) or linear data.
MAPS = {"texture": "srgb", "metallic_roughness_map": "linear", "normal_map": "linear",
        "emissive_map": "srgb", "occlusion_map": "linear", "specular_map": "srgb"}


def roughness_power(roughness):
    """The Blinn-Phong power standing for a GGX lobe of perceptual roughness r: with
    alpha = r^2, n = 2 / alpha^2 - 2 (equal peaks of the normalised lobes), clamped to
    [0, ROUGH_POWER_MAX]. Works on numbers and numpy arrays."""
    a2 = np.asarray(roughness, np.float64) ** 4
    power = 2.0 / np.maximum(a2, 2.0 / (ROUGH_POWER_MAX + 2.0)) - 2.0
    power = np.clip(power, 0.0, ROUGH_POWER_MAX)
    return float(power) if np.ndim(power) == 0 else power


def metal_rough(base, metallic, roughness):
    """(albedo, specular colour, power) of base colour, metallic and roughness:
    albedo = base (1 - m), specular = mix(DIELECTRIC_F0, base, m), power = roughness_power.
    Arrays broadcast (base (..., 3), metallic and roughness (...))."""
    base = np.asarray(base, np.float64)
    m = np.asarray(metallic, np.float64)[..., None]
    albedo = base * (1.0 - m)
    specular = DIELECTRIC_F0 * (1.0 - m) + base * m
    return albedo, specular, roughness_power(roughness)


def _specular(value: Any) -> float | Vec3:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return reflectance(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return vector(3, reflectance)(value)
    raise Invalid(f"expected a number >= 0 or a list of 3 numbers >= 0, got {show_value(value)}")


_specular.schema = {"anyOf": [reflectance.schema, vector(3, reflectance).schema]}
_unit = number(0.0, 1.0)


def _optional(check):
    """``check``, or None for "not used"."""
    def optional(value: Any):
        return None if value is None else check(value)
    optional.schema = check.schema
    return optional


_IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)


def _per_texture(value: Any, entry: Callable[[Any], Any], default: Any, what: str) -> tuple | None:
    """None, or {texture field: ``entry(v)``} as a sorted tuple of pairs (immutable); entries
    equal to ``default`` are dropped. ``what`` names a value in the error messages."""
    if value is None:
        return None
    pairs = value.items() if isinstance(value, dict) else value
    try:
        pairs = list(pairs)
    except TypeError:
        raise Invalid(f"expected a dict of texture name to {what}, got {show_value(value)}") from None
    out = {}
    for pair in pairs:
        if not isinstance(pair, (tuple, list)) or len(pair) != 2 or pair[0] not in MAPS:
            raise Invalid(f"expected texture names among {', '.join(MAPS)}, got {show_value(pair)}")
        try:
            checked = entry(pair[1])
        except Invalid as e:
            raise Invalid(e.what, f"[{pair[0]!r}]{e.suffix}") from None
        if checked != default:
            out[pair[0]] = checked
    return tuple(sorted(out.items())) or None


def _uv_matrix(matrix: Any) -> tuple:
    """A 2x3 affine uv matrix (6 numbers, row-major; an array of any shape is flattened)."""
    if isinstance(matrix, np.ndarray):
        matrix = list(np.asarray(matrix, np.float64).reshape(-1))
    return vector(6)(matrix)


def _uv_transforms(value: Any) -> tuple | None:
    """None, or {texture field: 2x3 affine uv matrix} (identity entries dropped)."""
    return _per_texture(value, _uv_matrix, _IDENTITY_UV, "6 numbers")


class Sampler(NamedTuple):
    """How a texture is read (glTF's sampler): the wrap of u (``wrap_s``) and of v
    (``wrap_t``) outside [0, 1], and the texel filter when magnified (``mag``) and within a
    mip level when minified (``min``; mipmaps are always blended linearly)."""
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    mag: str = "linear"
    min: str = "linear"


WRAPS = ("repeat", "clamp_to_edge", "mirrored_repeat")
FILTERS = ("linear", "nearest")
_SAMPLER_CHECKS = dict(zip(Sampler._fields, (choice(*WRAPS),) * 2 + (choice(*FILTERS),) * 2))


def _sampler(value: Any) -> Sampler:
    """A Sampler from a dict of some of its fields (or a Sampler)."""
    if isinstance(value, Sampler):
        value = value._asdict()
    if not isinstance(value, dict):
        raise Invalid(f"expected a dict of {', '.join(Sampler._fields)}, got {show_value(value)}")
    unknown = [k for k in value if k not in _SAMPLER_CHECKS]
    if unknown:
        raise Invalid(f"expected keys among {', '.join(Sampler._fields)}, got "
                      f"{show_value(unknown[0])}{suggest(unknown[0], Sampler._fields)}")
    out = {}
    for key, v in value.items():
        try:
            out[key] = _SAMPLER_CHECKS[key](v)
        except Invalid as e:
            raise Invalid(e.what, f"[{key!r}]") from None
    return Sampler(**out)


def _samplers(value: Any) -> tuple | None:
    """None, or {texture field: Sampler} (entries equal to the default Sampler dropped)."""
    return _per_texture(value, _sampler, Sampler(), "sampler")


_FILE_TEXTURE = "Model files and the Python API only (scene files name no such image)."


class Material(Versioned):
    """Surface parameters of the shading model.

    The effective albedo is ``albedo`` × ``texture`` (decoded sRGB → linear, sampled at the
    geometry's texcoords, v = 0 at the image's bottom row) × the geometry's vertex colours.
    ``texture`` is an H×W×4 uint8 RGBA array, sRGB-encoded, row 0 the top row (as files
    store it), read-only and shared between materials loaded from the same file; so are the
    other maps (``*_map``), which hold linear data or sRGB colour as :data:`MAPS` says.

    With ``metallic`` set the material follows glTF's metallic-roughness model: that
    effective albedo is the base colour, and the diffuse albedo, the specular colour and
    the power are :func:`metal_rough` of it, ``metallic`` × the map's blue channel and
    ``roughness`` × its green channel, per texel (``specular`` and ``specular_power`` are
    then unused).
    """

    _fields = {
        "albedo": Field(vector(3, reflectance), "Diffuse reflectance, times the texture "
                        "and the mesh's vertex colours; with `metallic`, the base colour.",
                        "linear RGB"),
        "specular": Field(_specular, "Specular reflectance: one number (grey) or a colour.",
                          "linear RGB"),
        "specular_power": Field(capped(non_negative, 1e6, f"the shader clamps to {HALF_MAX:g}"), "Exponent of the Blinn-Phong highlight: "
                                "larger is smaller and sharper."),
        "kind": Field(choice("opaque", *SCREEN_SPACE_KINDS, "transparent"),
                      "`opaque`; a screen-space kind (`skin`, `marble`): opaque, with its "
                      "subsurface scattering profile applied in screen space (the `sss.*` "
                      "settings); `transparent`: blended over what is behind it with "
                      "`opacity` (the `transparency` setting)."),
        "opacity": Field(number(0.0, 1.0), "Coverage of a `transparent` material (1 hides "
                         "what is behind); with `alpha_cutoff`, the alpha that the "
                         "texture's alpha multiplies; other materials ignore it."),
        "texture": Field(texture, "Image file multiplying `albedo` (decoded from sRGB; "
                         "alpha ignored but by `alpha_cutoff`), relative to the scene file; "
                         "any format Pillow reads.", file={"type": "string"}, default="none"),
        "metallic": Field(_optional(_unit), "glTF's metallic factor: when given, `albedo` is "
                          "the base colour, the diffuse albedo is base × (1 − metallic) and "
                          "the specular colour mix(0.04, base, metallic), and `specular` and "
                          "`specular_power` are unused (see Shading model).",
                          file=_unit.schema, default="none (rawk's specular model)"),
        "roughness": Field(_unit, "glTF's roughness factor, with `metallic`: the specular "
                           "power is 2 / roughness⁴ − 2, at most 4095."),
        "metallic_roughness_map": Field(texture, "glTF's metallicRoughnessTexture: blue "
                                        "multiplies `metallic`, green `roughness` (linear). "
                                        + _FILE_TEXTURE, file=False),
        "specular_map": Field(texture, "Colour image multiplying `specular` (sRGB; MTL "
                              "map_Ks). " + _FILE_TEXTURE, file=False),
        "normal_map": Field(texture, "Tangent-space normal map (glTF normalTexture: linear, "
                            "+y towards increasing v). " + _FILE_TEXTURE, file=False),
        "normal_scale": Field(finite, "Factor on the normal map's x and y."),
        "emissive": Field(vector(3, radiance), "Emitted radiance, times `emissive_map` (opaque "
                          "materials; added to the lit colour).", "linear RGB"),
        "emissive_map": Field(texture, "Colour image multiplying `emissive` (sRGB). "
                              + _FILE_TEXTURE, file=False),
        "occlusion_map": Field(texture, "Ambient occlusion, red channel (linear), on the "
                               "ambient term only. " + _FILE_TEXTURE, file=False),
        "occlusion_strength": Field(_unit, "How much of `occlusion_map` applies: ambient × "
                                    "(1 + strength × (occlusion − 1))."),
        "alpha_cutoff": Field(_optional(_unit), "Cut-out (glTF alphaMode MASK): where "
                              "`opacity` × the texture's alpha is below it, the surface is a "
                              "hole, in the picture and in shadow maps (opaque and skin).",
                              file=_unit.schema, default="none (no cut-out)"),
        "double_sided": Field(boolean, "Whether back faces are never culled (shadow maps "
                              "included); either way they are lit with the flipped normal."),
        "uv_transforms": Field(_uv_transforms, "Per texture field, a 2 × 3 affine matrix "
                               "(row-major) on the texture coordinates (KHR_texture_transform). "
                               "Model files and the Python API only.", file=False),
        "samplers": Field(_samplers, "Per texture field, how it is read (glTF's sampler): a "
                          "dict of `wrap_s`, `wrap_t` (`repeat`, `clamp_to_edge`, "
                          "`mirrored_repeat`), `mag` and `min` (`linear`, `nearest`); "
                          "unnamed textures, and keys, repeat with linear filtering. Model "
                          "files and the Python API only.", file=False),
        # A scene file names a material by its key in "materials".
        "name": Field(string, "The material's name.", file=False),
    }
    albedo: Vec3
    specular: float | Vec3
    specular_power: float
    kind: str
    opacity: float
    texture: np.ndarray | None
    metallic: float | None
    roughness: float
    metallic_roughness_map: np.ndarray | None
    specular_map: np.ndarray | None
    normal_map: np.ndarray | None
    normal_scale: float
    emissive: Vec3
    emissive_map: np.ndarray | None
    occlusion_map: np.ndarray | None
    occlusion_strength: float
    alpha_cutoff: float | None
    double_sided: bool
    uv_transforms: tuple | None
    samplers: tuple | None
    name: str

    def __init__(self, albedo=(0.5, 0.5, 0.5), specular: float | Any = 0.0,
                 specular_power: float = 16.0, kind: str = "opaque", opacity: float = 1.0,
                 texture: Any = None, metallic: float | None = None, roughness: float = 1.0,
                 metallic_roughness_map: Any = None, specular_map: Any = None,
                 normal_map: Any = None, normal_scale: float = 1.0,
                 emissive=(0.0, 0.0, 0.0), emissive_map: Any = None, occlusion_map: Any = None,
                 occlusion_strength: float = 1.0, alpha_cutoff: float | None = None,
                 double_sided: bool = False, uv_transforms: Any = None, samplers: Any = None,
                 name: str = ""):
        super().__init__(albedo=albedo, specular=specular, specular_power=specular_power,
                         kind=kind, opacity=opacity, texture=texture, metallic=metallic,
                         roughness=roughness, metallic_roughness_map=metallic_roughness_map,
                         specular_map=specular_map, normal_map=normal_map,
                         normal_scale=normal_scale, emissive=emissive, emissive_map=emissive_map,
                         occlusion_map=occlusion_map, occlusion_strength=occlusion_strength,
                         alpha_cutoff=alpha_cutoff, double_sided=double_sided,
                         uv_transforms=uv_transforms, samplers=samplers, name=name)

    @property
    def specular_rgb(self) -> Vec3:
        """Specular colour as RGB (a scalar specular is grey)."""
        s = self.specular
        return (s, s, s) if isinstance(s, float) else s

    def constants(self) -> tuple[Vec3, Vec3, float]:
        """(diffuse albedo, specular colour, power) from the factors alone: what the passes
        that sample no map but `texture` use (transparent parts, ``pipeline=forward``), and
        every pass for a material whose maps and vertex colours cannot change them."""
        if self.metallic is None:
            return self.albedo, self.specular_rgb, self.specular_power
        albedo, specular, power = metal_rough(self.albedo, self.metallic, self.roughness)
        return tuple(map(float, albedo)), tuple(map(float, specular)), power

    def uv_transform(self, name: str) -> np.ndarray:
        """The 2 × 3 matrix taking a texcoord (u, v, 1) to texture ``name``'s coordinates."""
        for key, entry in self.uv_transforms or ():
            if key == name:
                return np.array(entry, np.float64).reshape(2, 3)
        return np.array(_IDENTITY_UV).reshape(2, 3)

    def sampler(self, name: str) -> Sampler:
        """How texture ``name`` is read (the default Sampler unless ``samplers`` says)."""
        return dict(self.samplers or ()).get(name, Sampler())

    @property
    def emits(self) -> bool:
        """Whether the material adds emission or occludes ambient light (opaque kinds)."""
        return self.kind == "opaque" and (any(self.emissive) or self.occlusion_map is not None)
