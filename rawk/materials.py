"""The screen-space material kinds: the material kinds that get their own screen-space pass.

RawK's material system (Engel, FMX 2011): the geometry pass writes each pixel's material id
into the stencil (and into ``gbuffer.albedo.a``), and a material's own pass then touches
only its pixels by the stencil test. Each kind is registered once, in
:data:`SCREEN_SPACE_KINDS`, and everything else derives from that entry:

- its material id: ``rawk.stages.slots.MATERIAL_ID`` (the stencil value and albedo.a), and
  the ``KIND_ID`` define its programs are built with;
- a value of ``Material.kind`` (scene validation's choices: "opaque", the registered kinds,
  "transparent");
- its pass: ``rawk.stages.skin.ScatterStage(name)``, one per kind in ``default_stages()``,
  named after the kind (its timings' key) and drawing into its own slots ``<name>.diffuse``
  (and ``<name>.temp``, ``<name>.blur`` when separable);
- its model in the CPU reference (``rawk.reference_screen.scatter``).

Every kind today is a diffusion profile: a sum of unit 2-D Gaussians (variances in mm^2,
per-channel weights that sum to 1), scattering the diffuse light (light buffer x albedo)
over the kind's pixels while ambient and specular do not scatter. ``sss.width`` sets one
world scale for all of them, sss.width / PROFILE_RADIUS_MM world units per mm (skin's
8.17 mm radius maps to sss.width), so a wider profile covers proportionally more of the
screen. ``sss.mode=separable`` is the profile's exact sum of Gaussians for every kind;
``jittered`` uses the kind's published tap table where it has one (skin: Hable's) and a
kernel built from the profile otherwise (:func:`ring_kernel`).

To add a kind: append a :class:`ScreenSpaceKind` to :data:`SCREEN_SPACE_KINDS` below with
a new name and an unused id (1..255), its profile (the table in rawk/model.py, with its
derivation) and, optionally, a jittered table; then regenerate the scene-format docs
(``python -m rawk.scene_format``). No stage, shader or reference code changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .model import (DEON_VARIANCES, DEON_WEIGHTS, LUMINANCE, MARBLE_VARIANCES, MARBLE_WEIGHTS,
                    PROFILE_RADIUS_MM)

LUM = np.array(LUMINANCE)
Kernel = tuple[np.ndarray, np.ndarray]   # offsets (n, 2), RGB weights (n, 3)

# Hable et al. 2009's 13 jittered taps (NUMERICS A.7, as in the ShaderX7 chapter's slides):
# offset in the chapter's units and RGB weight. Tap 0 is direct light, taps 1-6 the mid
# ring (radius 0.12-1.73), taps 7-12 the wide ring (4.1-6.3) that carries red.
HABLE_TAPS = (
    ((0.0, 0.0), (0.220441, 0.437000, 0.635000)),
    ((1.633992, 0.036795), (0.076356, 0.064487, 0.039097)),
    ((0.177801, 1.717593), (0.116515, 0.103222, 0.064912)),
    ((-0.194906, 0.091094), (0.064844, 0.086388, 0.062272)),
    ((-0.239737, -0.220217), (0.131798, 0.151695, 0.103676)),
    ((-0.003530, -0.118219), (0.025690, 0.042728, 0.033003)),
    ((1.320107, -0.181542), (0.048593, 0.064740, 0.046131)),
    ((5.970690, 0.253378), (0.048092, 0.003042, 0.000400)),
    ((-1.089250, 4.958349), (0.048845, 0.005406, 0.001222)),
    ((-4.015465, 4.156699), (0.051322, 0.006034, 0.001420)),
    ((-4.063099, -4.110150), (0.061428, 0.009152, 0.002511)),
    ((-0.638605, -6.297663), (0.030936, 0.002868, 0.000652)),
    ((2.542348, -3.245901), (0.073580, 0.023239, 0.009703)),
)
# Millimetres of skin per Hable unit (his taps are texels of an irradiance texture of
# unstated size): the least-squares fit of the 13 taps' response to a straight edge to that
# of d'Eon's profile, over all edge orientations, luminance-weighted; tests/test_skin.py
# re-derives it. (Per channel the fit gives 0.45 red, 0.33 green and blue.)
HABLE_MM = 0.378


def jittered_kernel(samples: int) -> Kernel:
    """(offsets (n, 2) in Hable's units, RGB weights (n, 3)) of skin's n-tap jittered kernel.

    13 is Hable's table. 25 adds the point reflection of each ring tap and halves both:
    every ring keeps its per-channel energy and second moment, and the kernel's centroid,
    which Hable's taps leave 0.12 units off centre in red (the image shifts by it), is 0.
    7 keeps the direct tap and collapses each ring into three taps 120 degrees apart at the
    ring's luminance-weighted RMS radius, each with a third of the ring's per-channel
    weight: per-ring energy and (luminance) second moment kept; the mid triad starts at
    Hable's tap 1, the wide one 60 degrees on, so the rings interleave.
    """
    offsets = np.array([t[0] for t in HABLE_TAPS], np.float64)
    weights = np.array([t[1] for t in HABLE_TAPS], np.float64)
    if samples == 13:
        return offsets, weights
    if samples == 25:
        return (np.concatenate([offsets, -offsets[1:]]),
                np.concatenate([weights[:1], weights[1:] / 2, weights[1:] / 2]))
    if samples == 7:
        out_o, out_w = [offsets[0]], [weights[0]]
        start = math.atan2(offsets[1, 1], offsets[1, 0])
        for ring, turn in ((slice(1, 7), 0.0), (slice(7, 13), math.pi / 3)):
            r2, w = np.sum(offsets[ring] ** 2, axis=1), weights[ring]
            radius = math.sqrt(float(np.sum(r2 * (w @ LUM)) / np.sum(w @ LUM)))
            for k in range(3):
                a = start + turn + k * 2 * math.pi / 3
                out_o.append((radius * math.cos(a), radius * math.sin(a)))
                out_w.append(w.sum(axis=0) / 3)
        return np.array(out_o), np.array(out_w)
    raise ValueError(f"sss.samples: no jittered kernel with {samples} taps")


# -- a jittered kernel from any profile ---------------------------------------------------------
def profile_energy(variances, weights, r: float) -> np.ndarray:
    """Each channel's share of the profile's energy within radius ``r`` (mm): a unit 2-D
    Gaussian of variance v holds 1 - exp(-r^2 / 2v) of its energy inside r."""
    if math.isinf(r):
        return np.asarray(weights, np.float64).sum(axis=0)
    inside = 1.0 - np.exp(-r * r / (2.0 * np.asarray(variances, np.float64)))
    return inside @ np.asarray(weights, np.float64)


def _second_moment(variances, weights, a: float, b: float) -> np.ndarray:
    """Per channel, the integral of r^2 dE over the annulus a <= r < b (mm^2 x energy): for
    one Gaussian, 2v [(u + 1) e^-u] from u = b^2/2v to a^2/2v."""
    v = np.asarray(variances, np.float64)
    term = lambda r: np.zeros_like(v) if math.isinf(r) else (r * r / (2 * v) + 1) * np.exp(-r * r / (2 * v))
    return (2 * v * (term(a) - term(b))) @ np.asarray(weights, np.float64)


def _luminance_radius(variances, weights, share: float) -> float:
    """The radius (mm) inside which the profile holds ``share`` of its luminance energy."""
    lo, hi = 0.0, 10.0 * math.sqrt(max(variances))
    for _ in range(100):                       # bisection to well under a nanometre
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if profile_energy(variances, weights, mid) @ LUM < share else (lo, mid)
    return 0.5 * (lo + hi)


def ring_kernel(variances, weights, samples: int) -> Kernel:
    """(offsets (n, 2) in mm, RGB weights (n, 3)) of an n-tap jittered kernel built from a
    profile of Gaussians, laid out as Hable's is: a centre tap and rings around it. n = 7:
    two rings of 3; 13: two rings of 6; 25: four rings of 6 (rings of six taps at most; in
    an edge's response over all orientations, four rings of 6 came out closer to the
    profile than two of 12, and two of 3 closer than one of 6).

    With k rings the profile is cut into k + 1 bands at the radii inside which it holds
    1/(k+1), 2/(k+1), ... of its luminance energy (a unit 2-D Gaussian of variance v holds
    1 - exp(-r^2 / 2v) of its energy inside r). The centre tap carries each channel's
    energy inside the first radius; each ring the energy of its annulus (the last one
    reaching to infinity), split evenly over its taps, at the annulus' luminance-weighted
    RMS radius: every band keeps its per-channel energy and its luminance second moment
    (as ``jittered_kernel(7)`` does with Hable's rings). Ring j is turned j/k of a tap
    spacing so the rings interleave; regular rings put the kernel's centroid at 0. Weights
    sum to 1 per channel.
    """
    if samples < 7 or (samples - 1) % 6:
        raise ValueError(f"sss.samples: no ring kernel with {samples} taps")
    per_ring = min(6, (samples - 1) // 2)
    rings = (samples - 1) // per_ring
    radii = [_luminance_radius(variances, weights, (j + 1) / (rings + 1)) for j in range(rings)]
    offsets, out = [(0.0, 0.0)], [profile_energy(variances, weights, radii[0])]
    for ring, (a, b) in enumerate(zip(radii, radii[1:] + [math.inf])):
        energy = profile_energy(variances, weights, b) - profile_energy(variances, weights, a)
        radius = math.sqrt(float(_second_moment(variances, weights, a, b) @ LUM / (energy @ LUM)))
        for k in range(per_ring):
            angle = (k + ring / rings) * 2.0 * math.pi / per_ring
            offsets.append((radius * math.cos(angle), radius * math.sin(angle)))
            out.append(energy / per_ring)
    return np.array(offsets), np.array(out)


# -- the registry ------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScreenSpaceKind:
    """A material kind with its own screen-space pass: a diffusion profile of Gaussians."""
    name: str                                        # Material.kind, the stage's and slots' name
    id: int                                          # stencil / gbuffer.albedo.a, 1..255
    variances: tuple[float, ...]                     # mm^2, ascending
    weights: tuple[tuple[float, float, float], ...]  # RGB per Gaussian; each channel sums to 1
    source: str                                      # where the profile comes from
    # A published jittered table for ``sss.mode=jittered``: samples -> (offsets in its own
    # units, RGB weights), with ``kernel_mm`` mm per unit; None builds ring_kernel in mm.
    kernel: Callable[[int], Kernel] | None = None
    kernel_mm: float = 1.0

    @property
    def radius_mm(self) -> float:
        """The profile's extent: 3 sigma of its widest Gaussian (mm)."""
        return 3.0 * math.sqrt(self.variances[-1])

    def jittered(self, samples: int) -> Kernel:
        """The ``samples``-tap jittered kernel, offsets in units of ``kernel_mm`` mm."""
        if self.kernel is not None:
            return self.kernel(samples)
        return ring_kernel(self.variances, self.weights, samples)

    def check(self) -> None:
        if not self.name.isidentifier() or self.name in ("opaque", "transparent"):
            raise ValueError(f"screen-space kind {self.name!r}: the name must be a new identifier")
        if not 1 <= self.id <= 255:
            raise ValueError(f"{self.name}: material id {self.id} is not in 1..255 (8-bit stencil)")
        v = np.asarray(self.variances, np.float64)
        w = np.asarray(self.weights, np.float64)
        if v.ndim != 1 or not (v > 0).all() or not (np.diff(v) > 0).all():
            raise ValueError(f"{self.name}: variances must be positive and ascending")
        if w.shape != (len(v), 3) or (w < 0).any() or np.abs(w.sum(axis=0) - 1).max() > 1e-9:
            raise ValueError(f"{self.name}: weights must be one non-negative RGB triple per "
                             "Gaussian, each channel summing to 1")


def _registry(*kinds: ScreenSpaceKind) -> dict[str, ScreenSpaceKind]:
    for kind in kinds:
        kind.check()
    if len({k.name for k in kinds}) != len(kinds) or len({k.id for k in kinds}) != len(kinds):
        raise ValueError("screen-space kinds need distinct names and material ids")
    return {k.name: k for k in kinds}


SCREEN_SPACE_KINDS: dict[str, ScreenSpaceKind] = _registry(
    ScreenSpaceKind("skin", 1, DEON_VARIANCES, DEON_WEIGHTS,
                    "d'Eon & Luebke, GPU Gems 3 ch. 14 (2007): three-layer skin, six Gaussians",
                    kernel=jittered_kernel, kernel_mm=HABLE_MM),
    ScreenSpaceKind("marble", 2, MARBLE_VARIANCES, MARBLE_WEIGHTS,
                    "Jensen et al., SIGGRAPH 2001, Fig. 5 marble: its dipole as seven Gaussians"),
)
"""The screen-space kinds by name: the one place a kind is registered."""

assert SCREEN_SPACE_KINDS["skin"].radius_mm == PROFILE_RADIUS_MM   # sss.width's meaning

__all__ = ["SCREEN_SPACE_KINDS", "ScreenSpaceKind", "HABLE_TAPS", "HABLE_MM", "LUM",
           "jittered_kernel", "ring_kernel", "profile_energy"]
