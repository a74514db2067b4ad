"""Bloom: the bright part of the radiance, blurred by a chain of halvings and doublings
(Jimenez, "Next Generation Post Processing in Call of Duty: Advanced Warfare", SIGGRAPH
2014), added to the radiance in a new slot ``post``; ``hdr`` is left as it is. The stage
runs only when ``bloom.strength`` > 0.
"""
from __future__ import annotations

import moderngl

from .base import Stage, Target
from .slots import radiance_target

# Halvings: the smallest level is 1/64 of the viewport (17 px of 1080), whose blur reaches
# about a tenth of the screen, wide enough for a glow and cheap (each level a quarter of
# the one above).
LEVELS = 6
# A glow is low-frequency and small next to the radiance it is added to: fp16's three
# significant digits are finer than anything bloom changes.
LEVEL_TARGETS = {f"bloom.{k}": Target("rgba16f", 0.5 ** (k + 1)) for k in range(LEVELS)}


class BloomStage(Stage):
    name = "bloom"

    def reads(self, settings):
        return ("hdr",)

    def writes(self, settings):
        return {"post": radiance_target(settings), **LEVEL_TARGETS}

    def needed(self, scene, settings) -> bool:
        return settings.get("bloom.strength") > 0

    def execute(self, io) -> None:
        s = io.settings
        for slot in LEVEL_TARGETS:
            tex = io.texture(slot)
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
        levels = list(LEVEL_TARGETS)
        screen = io.screen_pass("post/bloom_prefilter.frag", {"o_color": levels[0]})
        io.uniforms(screen.program, u_threshold=s.get("bloom.threshold"))
        io.bind(screen.program, s_hdr="hdr")
        screen.draw()
        for src, dst in zip(levels, levels[1:]):
            self._pass(io, io.screen_pass("post/bloom_down.frag", {"o_color": dst}), src)
        for src, dst in zip(levels[:0:-1], levels[-2::-1]):   # each level added onto the one above
            self._pass(io, io.screen_pass("post/bloom_up.frag", {"o_color": dst}, {"COMPOSITE": False},
                                          add=True), src)
        screen = io.screen_pass("post/bloom_up.frag", {"o_color": "post"}, {"COMPOSITE": True})
        io.uniforms(screen.program, u_gain=s.get("bloom.strength") / LEVELS)
        io.bind(screen.program, s_hdr="hdr")
        self._pass(io, screen, levels[0])

    @staticmethod
    def _pass(io, screen, src: str) -> None:
        io.bind(screen.program, s_source=src)
        io.uniforms(screen.program, u_size=tuple(float(v) for v in screen.size))
        screen.draw()
