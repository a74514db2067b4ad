"""Display: exposure, tone map and sRGB from ``hdr`` into the 8-bit ``color`` target."""
from __future__ import annotations

from .base import Stage, Target

TONEMAPS = {"linear": 0, "reinhard": 1, "aces": 2}


class DisplayStage(Stage):
    name = "display"

    def reads(self, settings):
        return ("hdr",)

    def writes(self, settings):
        return {"color": Target("rgba8")}

    def execute(self, io) -> None:
        prog = io.programs.get("fullscreen.vert", "display/tonemap.frag",
                               defines={"TONEMAP": TONEMAPS[io.settings.tonemap]})
        io.bind(prog, s_hdr="hdr")
        io.uniforms(prog, u_exposure=io.settings.exposure)
        io.framebuffer(["color"]).use()
        io.fullscreen(prog)
