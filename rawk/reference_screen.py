"""The screen-space part of rawk.reference: each screen-space kind's scattering of its
diffuse light over its own pixels (rawk/materials.py: skin, marble), and the display
transform (exposure, tone map, sRGB) that makes ``frame.color``.
"""
from __future__ import annotations

import numpy as np

from . import model
from .materials import SCREEN_SPACE_KINDS, ScreenSpaceKind
from .model import (ACES, PROFILE_RADIUS_MM, SRGB_ENCODE_KNEE, SRGB_GAMMA, SRGB_OFFSET,
                    SRGB_SCALE, SRGB_SLOPE, TONEMAPS)
from .scene import Camera
from .settings import Settings


# d'Eon & Luebke's skin profile (rawk/model.py): six Gaussians, variances in mm^2 and
# per-channel weights. `sss.width` is the world length that 3 sigma of the widest one
# (PROFILE_RADIUS_MM, 8.17 mm in real skin) maps to, as on the GPU; every kind's profile is
# scaled by the same sss.width / PROFILE_RADIUS_MM world units per mm.
DEON_VARIANCES = np.array(model.DEON_VARIANCES)
DEON_WEIGHTS = np.array(model.DEON_WEIGHTS)
_MAX_SCATTER_PX = 64   # window half-width cap of the reference's scattering sums


def scatter(hdr: np.ndarray, diffuse: np.ndarray, points: np.ndarray, hit: np.ndarray,
            mine: np.ndarray, depth: np.ndarray, camera: Camera, width: int, height: int,
            sss_width: float, kind: ScreenSpaceKind) -> None:
    """Replace the diffuse term of one kind's pixels (``mine``, over the hits) by its
    convolution with the kind's profile over that kind's pixels seen in screen space: for
    each of them, the kind's other pixels within 3 sigma of the widest Gaussian, weighted by
    each Gaussian at their world distance (so depth discontinuities cut the kernel) and
    normalised per Gaussian (pixels of other kinds carry no weight), then summed with the
    profile's per-channel weights (each channel's sum to 1)."""
    variances = np.array(kind.variances) * (sss_width / PROFILE_RADIUS_MM) ** 2
    weights = np.array(kind.weights)
    reach = 3 * np.sqrt(variances[-1])
    size = width * height
    img_d = np.zeros((size, 3))
    img_p = np.full((size, 3), np.nan)
    mask = np.zeros(size, bool)
    img_d[hit[mine]], img_p[hit[mine]], mask[hit[mine]] = diffuse[mine], points[mine], True
    img_d, img_p, mask = (a.reshape(height, width, -1) for a in (img_d, img_p, mask))
    # Pixels per world unit across the view at depth 1 (perspective) or at any depth.
    focal = camera.projection_matrix(width / height, (width, height))[1, 1] * height / 2
    nearest = 1.0 if camera.projection == "orthographic" else \
        depth.reshape(height, width)[mask[..., 0]].min()
    half = int(min(_MAX_SCATTER_PX, np.ceil(reach / nearest * focal)))
    # Each Gaussian is normalised on its own (it carries its weight's share of the light):
    # sampled at pixel spacing, a sub-pixel Gaussian then rightly leaves its pixel as it is.
    num = np.zeros((len(variances), height, width, 3))
    den = np.zeros((len(variances), height, width, 1))
    pad = lambda a, v: np.pad(a, ((half, half), (half, half), (0, 0)), constant_values=v)
    pd, pp, pm = pad(img_d, 0.0), pad(img_p, np.nan), pad(mask, False)
    for dy in range(-half, half + 1):
        for dx in range(-half, half + 1):
            q = (slice(half + dy, half + dy + height), slice(half + dx, half + dx + width))
            with np.errstate(invalid="ignore"):
                r2 = ((pp[q] - img_p) ** 2).sum(axis=2, keepdims=True)
            ok = pm[q] & mask & (r2 <= reach * reach)
            if not ok.any():
                continue
            g = np.where(ok[None], np.exp(-np.nan_to_num(r2)[None] / (2 * variances[:, None, None, None])), 0.0)
            num += g * pd[q][None]
            den += g
    per_gaussian = np.where(den > 0, num / np.where(den > 0, den, 1.0), img_d[None])
    blurred = np.einsum("ic,ihwc->hwc", weights, per_gaussian).reshape(size, 3)
    idx = hit[mine]
    hdr[idx] += blurred[idx] - diffuse[mine]


def scatter_kinds(hdr: np.ndarray, diffuse: np.ndarray, points: np.ndarray, hit: np.ndarray,
                  kinds: np.ndarray, depth: np.ndarray, camera: Camera, width: int, height: int,
                  sss_width: float) -> None:
    """:func:`scatter` each registered screen-space kind over its own pixels; ``kinds`` is
    the material kind (a string) of each hit."""
    for kind in SCREEN_SPACE_KINDS.values():
        mine = kinds == kind.name
        if mine.any():
            scatter(hdr, diffuse, points, hit, mine, depth, camera, width, height, sss_width, kind)


def scatter_skin(hdr: np.ndarray, diffuse: np.ndarray, points: np.ndarray, hit: np.ndarray,
                 skin: np.ndarray, depth: np.ndarray, camera: Camera, width: int, height: int,
                 sss_width: float) -> None:
    """:func:`scatter` with skin's profile, d'Eon's six Gaussians, over the ``skin`` hits."""
    scatter(hdr, diffuse, points, hit, skin, depth, camera, width, height, sss_width,
            SCREEN_SPACE_KINDS["skin"])


def srgb_encode(c: np.ndarray) -> np.ndarray:
    """Linear to sRGB-encoded, clamped to [0, 1], as common.glsl's srgb_encode."""
    c = np.clip(c, 0.0, 1.0)
    return np.where(c < SRGB_ENCODE_KNEE, SRGB_SLOPE * c,
                    SRGB_SCALE * c ** (1.0 / SRGB_GAMMA) - SRGB_OFFSET)


def _aces(x: np.ndarray) -> np.ndarray:
    a, b, c, d, e = ACES           # Narkowicz 2016 fit, the shader's constants
    return np.clip((x * (a * x + b)) / (x * (c * x + d) + e), 0.0, 1.0)


# The tone maps of model.TONEMAPS as display.glsl's tonemap() has them; linear leaves x for
# srgb_encode to clamp.
_TONEMAPS = {"linear": lambda x: x, "reinhard": lambda x: x / (1.0 + x), "aces": _aces}
assert _TONEMAPS.keys() == TONEMAPS.keys(), "a tone map of rawk/model.py the reference lacks"


def display(hdr: np.ndarray, settings: Settings) -> np.ndarray:
    """Exposure, tone map and sRGB as ``glsl/include/display.glsl`` does, to uint8."""
    x = np.maximum(hdr * settings.exposure, 0.0)
    return np.round(srgb_encode(_TONEMAPS[settings.tonemap](x)) * 255.0).astype(np.uint8)
