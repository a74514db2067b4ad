"""Anti-aliasing of the display colour, in place on ``color``: FXAA (Lottes 2009), one pass,
or MLAA (Reshetov 2009, in the three-pass GPU form of Jimenez et al. 2011): edges, blend
weights from the edges' shapes, neighbourhood blending. Runs only when ``aa`` is not
``none``; every pixel of ``color`` is drawn (those without an edge are copied as they are).
"""
from __future__ import annotations

from .base import Stage, Target

MLAA_TARGETS = {"aa.edges": Target("rgba8"),      # r left edge, g lower edge
                "aa.weights": Target("rgba8")}    # blend shares in [0, 1/2]: 8 bits suffice


class AntiAliasStage(Stage):
    name = "aa"

    def reads(self, settings):
        return ("color",)

    def writes(self, settings):
        out = {"color": Target("rgba8")}
        if settings.aa == "mlaa":
            out.update(MLAA_TARGETS)
        return out

    def needed(self, scene, settings) -> bool:
        return settings.aa != "none"

    def execute(self, io) -> None:
        if io.settings.aa == "fxaa":
            self._pass(io, "post/fxaa.frag", {"o_color": "color"}, s_color="color")
            return
        self._pass(io, "post/mlaa_edges.frag", {"o_edges": "aa.edges"}, s_color="color")
        self._pass(io, "post/mlaa_weights.frag", {"o_weights": "aa.weights"}, s_edges="aa.edges")
        self._pass(io, "post/mlaa_blend.frag", {"o_color": "color"}, s_color="color", s_weights="aa.weights")

    @staticmethod
    def _pass(io, fragment: str, outputs: dict, **samplers: str) -> None:
        screen = io.screen_pass(fragment, outputs)
        io.bind(screen.program, **samplers)
        screen.draw()
