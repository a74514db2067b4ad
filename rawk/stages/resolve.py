"""Ambient + resolve: albedo times ambient and diffuse light, plus specular, into ``hdr``
(and the display stage's ``color`` too when display runs right after it)."""
from __future__ import annotations

from .base import Stage
from .slots import HDR, gbuffer_defines


class ResolveStage(Stage):
    name = "resolve"

    def reads(self, settings):
        return ("gbuffer.albedo", "depth")

    def optional_reads(self, settings):
        # No light stage with no lit light: the ambient term alone.
        return ("gbuffer.specular", "light", "light.specular")

    def needed(self, scene, settings) -> bool:
        return settings.pipeline == "prepass"

    def writes(self, settings):
        return {"hdr": HDR}

    def absorbs(self, following, settings) -> bool:
        # Right after resolve, display tone-maps exactly what resolve writes: one pass less.
        # (any stage named display that offers defines() and uniforms(), as the built-in does)
        return following.name == "display" and hasattr(following, "defines")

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
