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
        ctx, s = io.ctx, io.settings
        for slot in LEVEL_TARGETS:
            tex = io.texture(slot)
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
        levels = list(LEVEL_TARGETS)
        prog = io.programs.get("fullscreen.vert", "post/bloom_prefilter.frag")
        io.uniforms(prog, u_threshold=s.get("bloom.threshold"))
        io.bind(prog, s_hdr="hdr")
        io.framebuffer([levels[0]]).use()
        io.fullscreen(prog)
        prog = io.programs.get("fullscreen.vert", "post/bloom_down.frag")
        for src, dst in zip(levels, levels[1:]):
            self._pass(io, prog, src, dst)
        prog = io.programs.get("fullscreen.vert", "post/bloom_up.frag", defines={"COMPOSITE": False})
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.enable(moderngl.BLEND)
        for src, dst in zip(levels[:0:-1], levels[-2::-1]):
            self._pass(io, prog, src, dst)
        ctx.disable(moderngl.BLEND)
        prog = io.programs.get("fullscreen.vert", "post/bloom_up.frag", defines={"COMPOSITE": True})
        io.uniforms(prog, u_gain=s.get("bloom.strength") / LEVELS)
        io.bind(prog, s_source=levels[0], s_hdr="hdr")
        self._draw(io, prog, "post")

    @staticmethod
    def _pass(io, prog, src: str, dst: str) -> None:
        io.bind(prog, s_source=src)
        BloomStage._draw(io, prog, dst)

    @staticmethod
    def _draw(io, prog, dst: str) -> None:
        fbo = io.framebuffer([dst])
        io.uniforms(prog, u_size=tuple(float(v) for v in fbo.size))
        fbo.use()
        io.fullscreen(prog)
