"""Facts of the shading model that the GPU programs, the stages and the CPU reference share.

Each is written once, here. Every GLSL program gets those the shaders use as ``#define``s
(:data:`GLSL`); Python imports the values. A float goes to GLSL as Python's shortest
round-trip text of it (:func:`glsl_float`), which is the literal as written below, so a
shader compiles the same float32 it did when the literal stood in its source.
"""
from __future__ import annotations

import math

# A receiver whose distance to a light's centre is at most this fraction of its distance to
# the eye is lit head-on (N·L = 1). At the centre the light has no direction, and a receiver
# rebuilt from depth lands some ulps of its eye distance off it, on any side, where the
# direction of that tiny offset means nothing.
HEAD_ON = 1e-5

# The largest finite fp16 value: what an rgba16f light buffer's sums stop at. NVIDIA's additive
# blending runs past it to inf (llvmpipe stores it); the passes reading the light buffer read
# inf as this (glsl/include/light_buffer.glsl light_texel), so inf / inf never makes a NaN.
HALF_MAX = 65504.0

# Rec. 709 luminance weights of linear RGB (docs/scene-format.md, "Shading model").
LUMINANCE = (0.2126, 0.7152, 0.0722)

# The tone maps of `tonemap` (frame.color only), by name, and the code that selects each in
# glsl/include/display.glsl (TONEMAP): linear clamps, Reinhard is x/(1+x), ACES the fit below.
TONEMAPS = {"linear": 0, "reinhard": 1, "aces": 2}
# K. Narkowicz, "ACES Filmic Tone Mapping Curve", 2016: a, b, c, d, e of
# clamp(x (a x + b) / (x (c x + d) + e), 0, 1).
ACES = (2.51, 0.03, 2.43, 0.59, 0.14)

# The exact sRGB transfer functions (IEC 61966-2-1), not the 2.2 gamma approximation:
# encoded = SLOPE·c below ENCODE_KNEE (linear), else SCALE·c^(1/GAMMA) − OFFSET; decoding
# inverts it, linear at or below DECODE_KNEE (encoded).
SRGB_SLOPE = 12.92
SRGB_SCALE = 1.055
SRGB_OFFSET = 0.055
SRGB_GAMMA = 2.4
SRGB_ENCODE_KNEE = 0.0031308
SRGB_DECODE_KNEE = 0.04045

# d'Eon & Luebke 2007, table of GPU Gems 3 ch. 14 (NUMERICS A.7): the three-layer skin
# diffusion profile as six Gaussians, variance in mm^2 and RGB weight; each channel sums
# to 1. The GPU gets them as uniforms (rawk/stages/skin.py), the reference uses them as
# they are; rawk/materials.py registers them as the kind "skin".
DEON_VARIANCES = (0.0064, 0.0484, 0.187, 0.567, 1.99, 7.41)
DEON_WEIGHTS = ((0.233, 0.455, 0.649), (0.100, 0.336, 0.344), (0.118, 0.198, 0.0),
                (0.113, 0.007, 0.007), (0.358, 0.004, 0.0), (0.078, 0.0, 0.0))
# What `sss.width` maps to: 3 sigma of the widest Gaussian, in mm (8.17 in real skin). It
# sets the world scale of every screen-space kind (rawk/materials.py): sss.width / this
# world units per mm of profile.
PROFILE_RADIUS_MM = 3.0 * math.sqrt(DEON_VARIANCES[-1])

# Marble: Jensen, Marschner, Levoy, Hanrahan, "A Practical Model for Subsurface Light
# Transport" (SIGGRAPH 2001), Fig. 5: reduced scattering and absorption coefficients in
# mm^-1 (RGB) and the relative index of refraction.
MARBLE_SIGMA_S = (2.19, 2.62, 3.00)
MARBLE_SIGMA_A = (0.0021, 0.0041, 0.0071)
MARBLE_ETA = 1.5
# Its dipole diffuse reflectance Rd(r) (the paper's dipole, with its polynomial fit of the
# diffuse Fresnel reflectance Fdr at the boundary), normalised per channel to unit energy
# over the plane, as seven unit 2-D Gaussians of variance 0.0256 * 4^k mm^2 (k = 0..6,
# sigma 0.16 .. 10.2 mm): the weights are the non-negative least-squares fit of the energy
# per annulus (the residual weighted by 2 pi r dr) on r in [0, 80] mm (2000 points to 2 mm,
# 7800 to 80), renormalised to sum to 1 and rounded to four decimals keeping that sum. The
# L1 energy error of the table, the integral of |fit - Rd| 2 pi r dr, is 1.20 %, 1.26 % and
# 1.34 % (R, G, B); a Gaussian of variance 0.0064 added below the first gets weight 0.
# tests/test_materials.py re-derives the fit (a Lawson-Hanson NNLS in numpy). The dipole's
# total diffuse reflectance (0.83, 0.79, 0.75) is not kept: as with d'Eon's profile, the
# material's albedo is the energy that comes back out.
MARBLE_VARIANCES = (0.0256, 0.1024, 0.4096, 1.6384, 6.5536, 26.2144, 104.8576)
MARBLE_WEIGHTS = ((0.0192, 0.0473, 0.0833), (0.1692, 0.2113, 0.2307), (0.1829, 0.1654, 0.1631),
                  (0.1703, 0.2104, 0.2392), (0.2508, 0.2359, 0.2107), (0.1516, 0.1121, 0.0713),
                  (0.0560, 0.0176, 0.0017))


def glsl_float(x: float) -> str:
    """A GLSL float literal of ``x``: the shortest text that reads back as ``x``."""
    text = repr(float(x))
    if not math.isfinite(x) or float(text) != x:
        raise ValueError(f"{x!r} has no exact GLSL literal")
    return text if ("." in text or "e" in text) else text + ".0"


def glsl_vec3(v: tuple[float, float, float]) -> str:
    return f"vec3({', '.join(map(glsl_float, v))})"


GLSL = {
    "HEAD_ON": f"{HEAD_ON:.9e}",
    "HALF_MAX": glsl_float(HALF_MAX),
    "LUM_WEIGHTS": glsl_vec3(LUMINANCE),
    **{f"TONEMAP_{name.upper()}": str(code) for name, code in TONEMAPS.items()},
    **{f"ACES_{k}": glsl_float(v) for k, v in zip("ABCDE", ACES)},
    "SRGB_SLOPE": glsl_float(SRGB_SLOPE),
    "SRGB_SCALE": glsl_float(SRGB_SCALE),
    "SRGB_OFFSET": glsl_float(SRGB_OFFSET),
    "SRGB_GAMMA": glsl_float(SRGB_GAMMA),
    "SRGB_ENCODE_KNEE": glsl_float(SRGB_ENCODE_KNEE),
    "SRGB_DECODE_KNEE": glsl_float(SRGB_DECODE_KNEE),
}
