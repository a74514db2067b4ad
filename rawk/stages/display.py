"""Display: exposure, tone map and sRGB into the 8-bit ``color`` target, from ``post`` (the
radiance after post effects) when a post effect wrote it, else from ``hdr``."""
from __future__ import annotations

from ..model import TONEMAPS
from .base import Stage, Target


class DisplayStage(Stage):
    name = "display"

    def reads(self, settings):
        return ("hdr",)

    def optional_reads(self, settings):
        return ("post",)   # a post effect's radiance, when one ran

    def writes(self, settings):
        return {"color": Target("rgba8")}

    def execute(self, io) -> None:
        screen = io.screen_pass("display/tonemap.frag", {"o_color": "color"}, self.defines(io.settings))
        io.bind(screen.program, s_hdr="post" if io.has("post") else "hdr")
        self.uniforms(io, screen.program)
        screen.draw()

    # For a stage that absorbs this one (include/display.glsl in its own shader).
    @staticmethod
    def defines(settings) -> dict:
        return {"TONEMAP": TONEMAPS[settings.tonemap]}

    @staticmethod
    def uniforms(io, prog) -> None:
        io.uniforms(prog, u_exposure=io.settings.exposure)
