"""``screen_path=auto``: which way each stage of full-screen passes runs (fragment passes, or
the same code as compute shaders), measured per stage and GPU and remembered in rawk's cache.

A stage that drew its passes with no choice known for it is timed both ways on the first
frame of at least AUTO_MIN_PIXELS pixels: its whole ``execute`` AUTO_RUNS times a way, wall
time with the GPU drained before and after (rawk.timers.best_wall_s), then once more the
faster way. Running a stage again draws the same frame: the slots it
draws over (``OVER``) are put back as they were before each run, a slot it both reads and
writes is double-buffered by the pipeline, and its other outputs it writes afresh. That
frame's GPU times of the stage include the trial runs.
"""
from __future__ import annotations

from typing import Callable

import moderngl

from . import cache
from .context import compute_available
from .errors import ContextError
from .timers import AUTO_MIN_PIXELS, best_wall_s

PATHS = ("fragment", "compute")
CACHE_FILE = "screen_path.json"


class ScreenPaths:
    """The remembered choices of one context, by stage (the step's name: ``resolve+display``
    when display runs inside resolve's pass)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._known: dict[str, str] | None = None
        self._plain: set[str] = set()     # steps seen drawing no full-screen pass

    def known(self) -> dict[str, str]:
        if self._known is None:
            entry = cache.read(CACHE_FILE).get(cache.gpu_key(self.ctx))
            self._known = ({k: v for k, v in entry.items() if v in PATHS}
                           if isinstance(entry, dict) else {})
        return self._known

    def probing(self, step: str, settings, pixels: int) -> bool:
        """Whether ``step`` may be measured on this frame (its way is not known yet)."""
        return (settings.screen_path == "auto" and pixels >= AUTO_MIN_PIXELS and compute_available(self.ctx)
                and step not in self.known() and step not in self._plain)

    def settle(self, step: str, io, execute: Callable, restore: Callable) -> None:
        """After a probed stage ran: measure it if it drew a full-screen pass (then run it
        once more, the way chosen), else note that it draws none. ``restore`` puts back
        what the stage draws over (its ``OVER`` slots) as it was before the stage ran."""
        if not io.screen_unmeasured:
            self._plain.add(step)
            return
        io.stats.setdefault("screen_path_ms", {})[step] = self.measure(step, io, execute, restore)
        restore()
        execute(io)

    def measure(self, step: str, io, execute: Callable, restore: Callable) -> dict[str, float]:
        """Time ``execute(io)`` each way (``io.screen_trial``), ``restore()`` before each
        run, and remember the faster for ``step``; ms a way."""
        timings = {}
        for path in PATHS:
            io.screen_trial = path
            try:
                timings[path] = best_wall_s(self.ctx, lambda: execute(io), before=restore)
            except ContextError:
                # A driver that cannot build a stage's compute shaders: not a candidate
                # (the fragment passes' failure is the frame's).
                if path == "fragment":
                    raise
                for _ in range(8):      # what GL flags belongs to the failed build
                    if self.ctx.error == "GL_NO_ERROR":
                        break
            finally:
                io.screen_trial = None
        self.known()[step] = min(timings, key=timings.get)
        # A failed build is not remembered: it may be the stage's own shader, fixed next run.
        if len(timings) == len(PATHS):
            stored = cache.read(CACHE_FILE)
            entry = stored.get(cache.gpu_key(self.ctx))
            stored[cache.gpu_key(self.ctx)] = {**(entry if isinstance(entry, dict) else {}),
                                               step: self.known()[step]}
            cache.write(CACHE_FILE, stored)
        return {p: round(t * 1e3, 3) for p, t in timings.items()}
