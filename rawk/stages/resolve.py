"""Ambient + resolve: albedo times ambient and diffuse light, plus specular, into ``hdr``
(and the display stage's ``color`` too when display runs right after it). Where the
geometry pass wrote ``gbuffer.emission`` (a scene with emissive or ambient-occluded parts),
the emitted radiance is added and the ambient term scaled by the occlusion. A hemisphere
ambient is evaluated at each pixel's normal, which only then is read."""
from __future__ import annotations

from ..gpu_surface import scene_emits
from .base import Stage
from .slots import HDR, ambient_defines, ambient_uniforms, gbuffer_defines


class ResolveStage(Stage):
    name = "resolve"

    def __init__(self) -> None:
        self._emission = False   # this frame's scene has parts that emit or occlude ambient
        self._hemisphere = False  # this frame's ambient depends on the normal

    def reads(self, settings):
        return ("gbuffer.albedo", "depth") + ("gbuffer.normal",) * self._hemisphere

    def optional_reads(self, settings):
        # No light stage with no lit light: the ambient term alone.
        return ("gbuffer.specular", "light", "light.specular") + ("gbuffer.emission",) * self._emission

    def needed(self, scene, settings) -> bool:
        self._emission = settings.pipeline == "prepass" and scene_emits(scene)
        self._hemisphere = ambient_defines(scene)["AMBIENT_HEMISPHERE"]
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
        emission = io.has("gbuffer.emission")
        defines = {"HAS_LIGHT": has_light, "SPECULAR_RGB": rgb, "DISPLAY": display is not None, "HDR": hdr,
                   "HAS_EMISSION": emission, **gbuffer_defines(io.settings),
                   **ambient_defines(io.scene)}
        if display is not None:
            defines.update(display.defines(io.settings))
        outputs = {"o_color": "hdr"} if hdr else {}
        if display is not None:
            outputs["o_display"] = "color"
        screen = io.screen_pass("resolve/resolve.frag", outputs, defines)
        prog = screen.program
        samplers = {"s_albedo": "gbuffer.albedo", "s_depth": "depth"}
        if has_light:
            samplers.update(s_specular="gbuffer.specular", s_light="light")
        if rgb:
            samplers["s_light_specular"] = "light.specular"
        if emission:
            samplers["s_emission"] = "gbuffer.emission"
        if self._hemisphere:
            samplers["s_normal"] = "gbuffer.normal"
        io.bind(prog, **samplers)
        io.uniforms(prog, **ambient_uniforms(io.scene, io.view.view[:3, :3]),
                    u_background=tuple(io.scene.background))
        if display is not None:
            display.uniforms(io, prog)
        screen.draw()
