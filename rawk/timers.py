"""GPU time per stage, from GL time-elapsed queries read without stalling."""
from __future__ import annotations

import time
from collections import deque
from contextlib import contextmanager
from typing import Callable

import moderngl

from .context import RawGL

# The measured choices (light_bounds=auto, screen_path=auto): a frame smaller than this says
# little about the ways, and each way runs this often, its first run building its programs.
AUTO_MIN_PIXELS = 256 * 256
AUTO_RUNS = 3


def best_wall_s(ctx: moderngl.Context, run: Callable[[], None], before: Callable[[], None] | None = None) -> float:
    """The least wall time of ``run()`` over AUTO_RUNS runs but the first, the GPU drained
    before and after each, which counts CPU and driver work and the compute dispatches
    llvmpipe's time queries miss. ``before()`` (untimed) comes before each run."""
    samples = []
    for _ in range(AUTO_RUNS):
        if before is not None:
            before()
        ctx.finish()
        t0 = time.perf_counter()
        run()
        ctx.finish()
        samples.append(time.perf_counter() - t0)
    return min(samples[1:])


class GpuTimers:
    """GL time queries per stage, read only once the GPU reports them available, so reading
    never stalls; ``collect_now`` waits, for callers that have synchronised anyway (a frame
    read back to the CPU). ``last`` holds the newest complete frame's ``{stage: ms}``: a
    name timed more than once in a frame (``time_as``) has the sum of its parts."""

    def __init__(self, gl: RawGL) -> None:
        self.gl = gl
        self._free: list[int] = []
        self._pending: deque[list[tuple[str, int]]] = deque()
        self._current: list[tuple[str, int]] = []
        self._running: list[str] = []   # the names whose query is open, innermost last
        self.last: dict[str, float] = {}

    def _begin(self, name: str) -> None:
        q = self._free.pop() if self._free else self.gl.gen_query()
        self._current.append((name, q))
        self.gl.begin_timer(q)

    @contextmanager
    def time(self, name: str):
        """Time the work inside under ``name``. Inside another name's query (a stage charging
        work to another, FrameIO.timed) the open one is ended and resumed after: GL queries
        do not nest, and a name timed in parts has their sum."""
        outer = self._running[-1] if self._running else None
        if outer is not None:
            self.gl.end_timer()
        self._begin(name)
        self._running.append(name)
        try:
            yield
        finally:
            self._running.pop()
            self.gl.end_timer()
            if outer is not None:
                self._begin(outer)

    time_as = time   # the name FrameIO.timed uses: the same mechanism

    def end_frame(self) -> None:
        self._pending.append(self._current)
        self._current = []
        # Results arrive in order: read every frame whose last query is done.
        while self._pending and (not self._pending[0] or self.gl.query_ready(self._pending[0][-1][1])):
            self._read(self._pending.popleft())

    def collect_now(self) -> dict[str, float]:
        while self._pending:
            self._read(self._pending.popleft())
        return dict(self.last)

    def _read(self, frame: list[tuple[str, int]]) -> None:
        if frame:
            last: dict[str, float] = {}
            for name, q in frame:
                last[name] = last.get(name, 0.0) + self.gl.query_ns(q) / 1e6
            self.last = last
        self._free.extend(q for _, q in frame)

    def release(self) -> None:
        for frame in list(self._pending) + [self._current]:
            self._free.extend(q for _, q in frame)
        for q in self._free:
            self.gl.delete_query(q)
        self._free.clear()
        self._pending.clear()
        self._current = []
        self._running = []
