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
# they are.
DEON_VARIANCES = (0.0064, 0.0484, 0.187, 0.567, 1.99, 7.41)
DEON_WEIGHTS = ((0.233, 0.455, 0.649), (0.100, 0.336, 0.344), (0.118, 0.198, 0.0),
                (0.113, 0.007, 0.007), (0.358, 0.004, 0.0), (0.078, 0.0, 0.0))
# What `sss.width` maps to: 3 sigma of the widest Gaussian, in mm (8.17 in real skin).
PROFILE_RADIUS_MM = 3.0 * math.sqrt(DEON_VARIANCES[-1])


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
