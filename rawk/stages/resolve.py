"""Ambient + resolve: albedo times ambient and diffuse light, plus specular, into ``hdr``
(and the display stage's ``color`` too when display runs right after it)."""
from __future__ import annotations

from .base import Stage, Target
from .display import DisplayStage
from .geometry import gbuffer_defines


# ``hdr`` is fp32 whatever the light buffer: frame.hdr reads it back as float32, and an
# fp16 target's conversion cost more than the rest of a 1080p readback (NVIDIA H100: 13 ms
# for numpy's fp16 -> fp32, against 1.6 ms to read; BENCHMARKS.md).
HDR = Target("rgba32f")


def radiance_target(settings) -> Target:
    """Format of the radiance targets the skin and bloom stages derive from ``hdr``: the
    light buffer's precision, fp32 when the user asked for fp32."""
    return Target("rgba32f" if settings.light_buffer == "rgba32f" else "rgba16f")


class ResolveStage(Stage):
    name = "resolve"

    def reads(self, settings):
        return ("gbuffer.albedo", "gbuffer.specular", "depth", "light", "light.specular")

    def needed(self, scene, settings) -> bool:
        return settings.pipeline == "prepass"

    def writes(self, settings):
        return {"hdr": HDR}

    def absorbs(self, following, settings) -> bool:
        # Right after resolve, display tone-maps exactly what resolve writes: one pass less.
        return isinstance(following, DisplayStage)

    def execute(self, io) -> None:
        has_light = io.has("light")
        rgb = io.has("light.specular")
        display = io.absorbed
        # With display inside the pass and nothing reading hdr afterwards (the caller did
        # not ask for it), only the colour is written: hdr is the pass's widest write.
        hdr = display is None or "hdr" in io.live
        defines = {"HAS_LIGHT": has_light, "SPECULAR_RGB": rgb, "DISPLAY": display is not None, "HDR": hdr,
                   **gbuffer_defines(io.settings)}
        if display is not None:
            defines.update(display.defines(io.settings))
        prog = io.programs.get("fullscreen.vert", "resolve/resolve.frag", defines=defines)
        samplers = {"s_albedo": "gbuffer.albedo", "s_depth": "depth"}
        if has_light:
            samplers.update(s_specular="gbuffer.specular", s_light="light")
        if rgb:
            samplers["s_light_specular"] = "light.specular"
        io.bind(prog, **samplers)
        io.uniforms(prog, u_ambient=tuple(io.scene.ambient), u_background=tuple(io.scene.background))
        if display is not None:
            display.uniforms(io, prog)
        io.framebuffer(["hdr"] * hdr + ["color"] * (display is not None)).use()
        io.fullscreen(prog)
