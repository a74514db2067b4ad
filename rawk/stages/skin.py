"""Screen-space subsurface scattering (SSSSS): the pass of each screen-space material kind.

The kinds are rawk/materials.py's registry (skin, marble); :class:`ScatterStage` is the pass
of one of them, named after it, and :func:`rawk.stages.default_stages` has one per kind.
A kind's pixels are those the geometry pass marked with its material id in the stencil
(RawK; Engel, FMX 2011); every pass here runs under the stencil test with that id as the
reference, so it touches only them (``mask="discard"`` tests the id kept in
``gbuffer.albedo.a`` in the shader instead: the internal switch ``benchmarks/skin_post.py``
measures). The kind's diffuse term (light buffer x albedo) goes to its own target
(``<kind>.diffuse``), is blurred with the kind's diffusion profile in screen space, and the
composite adds ambient and specular, which do not scatter, into ``hdr`` over its pixels;
every other pixel of ``hdr`` keeps what the passes before wrote.

``sss.mode=jittered``: one pass of jittered taps laid on the screen as RawK does: for skin
Hable's (Hable, Borshukov, Hejl, "Fast Skin Shading", ShaderX7 ch. 2.4, 2009), for other
kinds a centre tap and rings of taps built from the profile (``rawk.materials.ring_kernel``).
``separable``: the kind's sum of Gaussians (for skin d'Eon & Luebke's six, GPU Gems 3 ch.
14, 2007) as 1-D passes, two per Gaussian, the reference the jittered kernel is measured
against. Both are scaled by depth and its gradient and guarded per tap at depth
discontinuities (Jimenez, Sundstedt, Gutierrez, ACM TAP 2009).

``sss.width`` is the radius, in world units, that skin's profile extent maps to: 3 sigma of
d'Eon's widest Gaussian, 8.17 mm in real skin (99.9 % of red's scattered energy lies
inside), so a life-size head modelled in metres wants about 0.008. Every kind shares that
world scale (sss.width / 8.17 mm per mm), so marble's 30.7 mm profile covers 3.76 times
skin's radius; the per-tap depth guard scales with the kind's radius in the same way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import moderngl
import numpy as np

# The kinds, Hable's table and what sss.width maps to: rawk/materials.py and rawk/model.py,
# shared with the reference (tests and benchmarks import DEON_*, HABLE_*, LUM and
# jittered_kernel from here).
from ..materials import HABLE_MM, HABLE_TAPS, LUM, SCREEN_SPACE_KINDS, ScreenSpaceKind, jittered_kernel
from ..model import DEON_VARIANCES, DEON_WEIGHTS, PROFILE_RADIUS_MM
from .base import OVER, Stage
from .slots import MATERIAL_ID, ambient_defines, ambient_uniforms, gbuffer_defines, radiance_target

SKIN_ID = MATERIAL_ID["skin"]
GL_EQUAL, GL_KEEP = 0x0202, 0x1E00
MASKS = ("stencil", "discard")


def gaussian_taps(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(offsets in sigma, weights) of an n-tap 1-D Gaussian spanning +-3 sigma: the
    standard normal integrated over n equal bins centred on the taps (n = 7 gives d'Eon's
    {0.006, 0.061, 0.242, 0.383, ...})."""
    h = 6.0 / (samples - 1)
    x = np.linspace(-3.0, 3.0, samples)
    cdf = np.vectorize(lambda t: 0.5 * (1.0 + math.erf(t / math.sqrt(2.0))))
    return x, cdf(x + h / 2) - cdf(x - h / 2)


@lru_cache(maxsize=None)
def _uniform_arrays(kind: str, mode: str, samples: int) -> tuple[bytes, ...]:
    """The kernel tables of a kind's mode as the float32 bytes its shader's uniform arrays take."""
    if mode == "jittered":
        arrays = SCREEN_SPACE_KINDS[kind].jittered(samples)
    else:
        arrays = gaussian_taps(samples)
    return tuple(a.astype(np.float32).tobytes() for a in arrays)


def has_kind(scene, kind: str) -> bool:
    return kind in scene.material_kinds()


def has_skin(scene) -> bool:
    return has_kind(scene, "skin")


@dataclass(frozen=True)
class _Frame:
    """What every pass of one kind's frame shares."""
    discard: bool        # select the kind by the material id in the shader, not by the stencil
    defines: dict
    uniforms: dict
    samplers: dict       # what the composite reads besides the scattered light


class ScatterStage(Stage):
    """The screen-space pass of one registered kind (rawk/materials.py): its pixels only,
    into its own slots ``<kind>.diffuse`` (and ``<kind>.temp``, ``<kind>.blur``), over
    ``hdr``. Named after the kind."""

    def __init__(self, kind: str = "skin", mask: str = "stencil") -> None:
        if kind not in SCREEN_SPACE_KINDS:
            raise ValueError(f"kind: expected one of {tuple(SCREEN_SPACE_KINDS)}, got {kind!r}")
        if mask not in MASKS:
            raise ValueError(f"mask: expected one of {MASKS}, got {mask!r}")
        self.kind: ScreenSpaceKind = SCREEN_SPACE_KINDS[kind]
        self.name = kind
        self.mask = mask
        self.diffuse, self.temp, self.blur = (f"{kind}.{part}" for part in ("diffuse", "temp", "blur"))
        self._hemisphere = False  # this frame's ambient depends on the normal

    @property
    def when(self) -> str:   # README's stage table
        return f"a `{self.name}` material, `sss.mode` ≠ off, `pipeline=prepass`"

    @property
    def does(self) -> str:
        return (f"`hdr` of {self.name} pixels: diffuse scattered in screen space by its profile "
                "(SSSSS) + specular + ambient")

    def reads(self, settings):
        return (("gbuffer.albedo", "gbuffer.specular", "depth", "zbuffer")
                + ("gbuffer.normal",) * self._hemisphere)

    def optional_reads(self, settings):
        return ("light", "light.specular")

    def writes(self, settings):
        radiance = radiance_target(settings)
        out = {self.diffuse: radiance, "hdr": OVER}   # drawn over its own pixels only
        if settings.get("sss.mode") == "separable":
            out.update({self.temp: radiance, self.blur: radiance})
        return out

    def needed(self, scene, settings) -> bool:
        self._hemisphere = ambient_defines(scene)["AMBIENT_HEMISPHERE"]
        return (settings.get("sss.mode") != "off" and settings.pipeline == "prepass"
                and has_kind(scene, self.name))

    def execute(self, io) -> None:
        if not io.has("light"):
            return   # no diffuse light to scatter: resolve's radiance is already exact
        s, view, kind = io.settings, io.view, self.kind
        rgb = io.has("light.specular")
        samplers = {"s_albedo": "gbuffer.albedo", "s_specular": "gbuffer.specular", "s_light": "light"}
        if rgb:
            samplers["s_light_specular"] = "light.specular"
        if self._hemisphere:
            samplers["s_normal"] = "gbuffer.normal"
        # Taps count up to the kind's profile radius off the tangent plane (sss.width for
        # skin: the ratio is exactly 1).
        guard = s.get("sss.width") * (kind.radius_mm / PROFILE_RADIUS_MM)
        # A compute pass has no stencil test: it selects the kind's pixels by their id too.
        discard = self.mask == "discard" or io.compute_screen
        frame = _Frame(
            discard=discard,
            defines={"MASK_DISCARD": discard, "KIND_ID": kind.id, "SPECULAR_RGB": rgb,
                     **gbuffer_defines(s), **ambient_defines(io.scene)},
            uniforms={"u_pixel_size": (2.0 / (view.proj[0, 0] * view.width), 2.0 / (view.proj[1, 1] * view.height)),
                      "u_orthographic": float(view.orthographic),
                      "u_guard": guard, **ambient_uniforms(io.scene, view.view[:3, :3])},
            samplers=samplers)
        # Taps fall between texels: the kind's targets are read bilinearly, clamped at the edge.
        for slot in (self.diffuse, self.temp):
            if slot in self.writes(s):
                tex = io.texture(slot)
                tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
                tex.repeat_x = tex.repeat_y = False
        if not frame.discard:
            io.gl.stencil(True, func=GL_EQUAL, ref=kind.id, op=(GL_KEEP, GL_KEEP, GL_KEEP))
        self._irradiance(io, frame)
        if s.get("sss.mode") == "jittered":
            self._jittered(io, frame)
        else:
            self._separable(io, frame)
        if not frame.discard:
            io.gl.stencil(False)

    @staticmethod
    def _screen(io, frame: _Frame, fragment: str, slot: str, defines: dict | None = None,
                add: bool = False, output: str = "o_color"):
        """A pass of the kind's pixels into ``slot``: under the stencil, unless discarding."""
        return io.screen_pass(fragment, {output: slot}, {**frame.defines, **(defines or {})},
                              add=add, stencil=None if frame.discard else "zbuffer")

    def _irradiance(self, io, frame: _Frame) -> None:
        io.framebuffer([self.diffuse]).clear()   # mask 0 wherever the pass does not draw
        screen = self._screen(io, frame, "skin/irradiance.frag", self.diffuse, output="o_irradiance")
        io.bind(screen.program, s_albedo="gbuffer.albedo", s_light="light")
        screen.draw()

    def _jittered(self, io, frame: _Frame) -> None:
        n = io.settings.get("sss.samples")
        screen = self._screen(io, frame, "skin/jittered.frag", "hdr", {"TAPS": n})
        prog = screen.program
        offsets, weights = _uniform_arrays(self.name, "jittered", n)
        prog["u_offsets"].write(offsets)
        prog["u_weights"].write(weights)
        unit = self.kind.kernel_mm / PROFILE_RADIUS_MM * io.settings.get("sss.width")
        io.uniforms(prog, u_unit=unit, **frame.uniforms)
        io.bind(prog, s_diffuse=self.diffuse, s_depth="depth", **frame.samplers)
        screen.draw()

    def _separable(self, io, frame: _Frame) -> None:
        n = io.settings.get("sss.samples")
        across = self._screen(io, frame, "skin/separable.frag", self.temp, {"TAPS": n})
        down = self._screen(io, frame, "skin/separable.frag", self.blur, {"TAPS": n}, add=True)
        taps, _ = _uniform_arrays(self.name, "separable", n)   # offsets only: weights are per pixel
        for prog in {across.program, down.program}:
            prog["u_taps"].write(taps)
            io.uniforms(prog, **frame.uniforms)
        mm = io.settings.get("sss.width") / PROFILE_RADIUS_MM   # metres per mm of profile
        io.framebuffer([self.blur]).clear()
        # Every horizontal pass draws the same (the kind's) pixels: one clear keeps the rest at 0.
        io.framebuffer([self.temp]).clear()
        for variance, weight in zip(self.kind.variances, self.kind.weights):
            io.uniforms(across.program, u_sigma=math.sqrt(variance) * mm, u_dir=(1.0, 0.0),
                        u_weight=(1.0, 1.0, 1.0), u_alpha=1.0)
            io.bind(across.program, s_input=self.diffuse, s_depth="depth")
            across.draw()
            io.uniforms(down.program, u_sigma=math.sqrt(variance) * mm, u_dir=(0.0, 1.0),
                        u_weight=weight, u_alpha=0.0)
            io.bind(down.program, s_input=self.temp, s_depth="depth")
            down.draw()
        screen = self._screen(io, frame, "skin/composite.frag", "hdr")
        io.uniforms(screen.program, **frame.uniforms)   # those of the ambient light; the rest it lacks
        io.bind(screen.program, s_blur=self.blur, **frame.samplers)
        screen.draw()


class SkinStage(ScatterStage):
    """The skin kind's pass: ``ScatterStage("skin")``."""

    def __init__(self, mask: str = "stencil") -> None:
        super().__init__("skin", mask)


def scatter_stages() -> list[ScatterStage]:
    """One pass per registered screen-space kind, in the registry's order."""
    return [ScatterStage(name) for name in SCREEN_SPACE_KINDS]


__all__ = ["ScatterStage", "SkinStage", "scatter_stages", "gaussian_taps", "has_kind", "has_skin",
           "MASKS", "SKIN_ID", "DEON_VARIANCES", "DEON_WEIGHTS", "HABLE_MM", "HABLE_TAPS", "LUM",
           "jittered_kernel"]
