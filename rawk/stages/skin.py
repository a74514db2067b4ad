"""Screen-space subsurface scattering of skin (SSSSS), the RawK material system's skin pass.

Skin pixels are those the geometry pass marked with the skin material id in the stencil
(RawK; Engel, FMX 2011); every pass here runs under the stencil test, so it touches only
them (``mask="discard"`` tests the id kept in ``gbuffer.albedo.a`` in the shader instead:
the internal switch ``benchmarks/skin_post.py`` measures). The diffuse term of skin (light
buffer x albedo) goes to its own target, is blurred with a skin diffusion profile in screen
space, and the composite adds ambient and specular, which do not scatter, into ``hdr``
over the skin pixels; every other pixel of ``hdr`` keeps what the resolve pass wrote.

``sss.mode=jittered``: one pass of Hable's jittered taps (Hable, Borshukov, Hejl, "Fast Skin
Shading", ShaderX7 ch. 2.4, 2009) laid on the screen as RawK does. ``separable``: d'Eon &
Luebke's six-Gaussian profile (GPU Gems 3 ch. 14, 2007) as twelve 1-D passes, the reference
the jittered kernel is measured against. Both are scaled by depth and its gradient and
guarded per tap at depth discontinuities (Jimenez, Sundstedt, Gutierrez, ACM TAP 2009).

``sss.width`` is the radius, in world units, that the profile's extent maps to: 3 sigma of
d'Eon's widest Gaussian, 8.17 mm in real skin (99.9 % of red's scattered energy lies
inside), so a life-size head modelled in metres wants about 0.008.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import moderngl
import numpy as np

# d'Eon's profile (DEON_*) and what sss.width maps to: rawk/model.py, shared with the reference.
from ..model import DEON_VARIANCES, DEON_WEIGHTS, LUMINANCE, PROFILE_RADIUS_MM
from .base import OVER, Stage
from .slots import MATERIAL_ID, gbuffer_defines, radiance_target

SKIN_ID = MATERIAL_ID["skin"]
GL_EQUAL, GL_KEEP = 0x0202, 0x1E00
MASKS = ("stencil", "discard")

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

LUM = np.array(LUMINANCE)


def jittered_kernel(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (n, 2) in Hable's units, RGB weights (n, 3)) of the n-tap jittered kernel.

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


def gaussian_taps(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(offsets in sigma, weights) of an n-tap 1-D Gaussian spanning +-3 sigma: the
    standard normal integrated over n equal bins centred on the taps (n = 7 gives d'Eon's
    {0.006, 0.061, 0.242, 0.383, ...})."""
    h = 6.0 / (samples - 1)
    x = np.linspace(-3.0, 3.0, samples)
    cdf = np.vectorize(lambda t: 0.5 * (1.0 + math.erf(t / math.sqrt(2.0))))
    return x, cdf(x + h / 2) - cdf(x - h / 2)


@lru_cache(maxsize=None)
def _uniform_arrays(mode: str, samples: int) -> tuple[bytes, bytes]:
    """The kernel tables of a mode as the float32 bytes its shader's uniform arrays take."""
    arrays = jittered_kernel(samples) if mode == "jittered" else gaussian_taps(samples)
    return tuple(a.astype(np.float32).tobytes() for a in arrays)


def has_skin(scene) -> bool:
    return "skin" in scene.material_kinds()


@dataclass(frozen=True)
class _Frame:
    """What every skin pass of one frame shares."""
    discard: bool        # select skin by the material id in the shader, not by the stencil
    defines: dict
    uniforms: dict
    samplers: dict       # what the composite reads besides the scattered light


class SkinStage(Stage):
    name = "skin"

    def __init__(self, mask: str = "stencil") -> None:
        if mask not in MASKS:
            raise ValueError(f"mask: expected one of {MASKS}, got {mask!r}")
        self.mask = mask

    def reads(self, settings):
        return ("gbuffer.albedo", "gbuffer.specular", "depth", "zbuffer")

    def optional_reads(self, settings):
        return ("light", "light.specular")

    def writes(self, settings):
        radiance = radiance_target(settings)
        out = {"skin.diffuse": radiance, "hdr": OVER}   # drawn over its skin pixels only
        if settings.get("sss.mode") == "separable":
            out.update({"skin.temp": radiance, "skin.blur": radiance})
        return out

    def needed(self, scene, settings) -> bool:
        return settings.get("sss.mode") != "off" and settings.pipeline == "prepass" and has_skin(scene)

    def execute(self, io) -> None:
        if not io.has("light"):
            return   # no diffuse light to scatter: resolve's radiance is already exact
        s, view = io.settings, io.view
        rgb = io.has("light.specular")
        samplers = {"s_albedo": "gbuffer.albedo", "s_specular": "gbuffer.specular", "s_light": "light"}
        if rgb:
            samplers["s_light_specular"] = "light.specular"
        frame = _Frame(
            discard=self.mask == "discard",
            defines={"MASK_DISCARD": self.mask == "discard", "SKIN_ID": SKIN_ID, "SPECULAR_RGB": rgb,
                     **gbuffer_defines(s)},
            uniforms={"u_pixel_size": (2.0 / (view.proj[0, 0] * view.width), 2.0 / (view.proj[1, 1] * view.height)),
                      "u_orthographic": float(view.orthographic),
                      "u_guard": s.get("sss.width"), "u_ambient": tuple(io.scene.ambient)},
            samplers=samplers)
        # Taps fall between texels: the skin targets are read bilinearly, clamped at the edge.
        for slot in ("skin.diffuse", "skin.temp"):
            if slot in self.writes(s):
                tex = io.texture(slot)
                tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                tex.repeat_x = tex.repeat_y = False
        if not frame.discard:
            io.gl.stencil(True, func=GL_EQUAL, ref=SKIN_ID, op=(GL_KEEP, GL_KEEP, GL_KEEP))
        self._irradiance(io, frame)
        if s.get("sss.mode") == "jittered":
            self._jittered(io, frame)
        else:
            self._separable(io, frame)
        if not frame.discard:
            io.gl.stencil(False)

    @staticmethod
    def _target(io, frame: _Frame, slot: str) -> moderngl.Framebuffer:
        """The framebuffer a skin pass draws into: with the stencil, unless discarding."""
        return io.framebuffer([slot], None if frame.discard else "zbuffer")

    def _irradiance(self, io, frame: _Frame) -> None:
        prog = io.programs.get("fullscreen.vert", "skin/irradiance.frag", defines=frame.defines)
        io.framebuffer(["skin.diffuse"]).clear()   # mask 0 wherever the pass does not draw
        self._target(io, frame, "skin.diffuse").use()
        io.bind(prog, s_albedo="gbuffer.albedo", s_light="light")
        io.fullscreen(prog)

    def _jittered(self, io, frame: _Frame) -> None:
        n = io.settings.get("sss.samples")
        prog = io.programs.get("fullscreen.vert", "skin/jittered.frag", defines={**frame.defines, "TAPS": n})
        offsets, weights = _uniform_arrays("jittered", n)
        prog["u_offsets"].write(offsets)
        prog["u_weights"].write(weights)
        unit = HABLE_MM / PROFILE_RADIUS_MM * io.settings.get("sss.width")
        io.uniforms(prog, u_unit=unit, **frame.uniforms)
        self._target(io, frame, "hdr").use()
        io.bind(prog, s_diffuse="skin.diffuse", s_depth="depth", **frame.samplers)
        io.fullscreen(prog)

    def _separable(self, io, frame: _Frame) -> None:
        ctx, n = io.ctx, io.settings.get("sss.samples")
        prog = io.programs.get("fullscreen.vert", "skin/separable.frag", defines={**frame.defines, "TAPS": n})
        taps, _ = _uniform_arrays("separable", n)   # offsets only: weights are per pixel
        prog["u_taps"].write(taps)
        io.uniforms(prog, **frame.uniforms)
        mm = io.settings.get("sss.width") / PROFILE_RADIUS_MM   # metres per mm of profile
        io.framebuffer(["skin.blur"]).clear()
        # Every horizontal pass draws the same (skin) pixels: one clear keeps the rest at 0.
        io.framebuffer(["skin.temp"]).clear()
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        for variance, weight in zip(DEON_VARIANCES, DEON_WEIGHTS):
            io.uniforms(prog, u_sigma=math.sqrt(variance) * mm)
            self._target(io, frame, "skin.temp").use()
            io.uniforms(prog, u_dir=(1.0, 0.0), u_weight=(1.0, 1.0, 1.0), u_alpha=1.0)
            io.bind(prog, s_input="skin.diffuse", s_depth="depth")
            io.fullscreen(prog)
            self._target(io, frame, "skin.blur").use()
            io.uniforms(prog, u_dir=(0.0, 1.0), u_weight=weight, u_alpha=0.0)
            io.bind(prog, s_input="skin.temp", s_depth="depth")
            ctx.enable(moderngl.BLEND)
            io.fullscreen(prog)
            ctx.disable(moderngl.BLEND)
        prog = io.programs.get("fullscreen.vert", "skin/composite.frag", defines=frame.defines)
        io.uniforms(prog, u_ambient=frame.uniforms["u_ambient"])
        self._target(io, frame, "hdr").use()
        io.bind(prog, s_blur="skin.blur", **frame.samplers)
        io.fullscreen(prog)
