"""What the benchmark scripts share: the commit they measure and the timed-frame loop."""
from __future__ import annotations

import os
import statistics
import subprocess
import time
from dataclasses import dataclass

import rawk


def commit() -> str:
    """The short hash of the checked-out commit ('' outside a git checkout); ``RAWK_COMMIT``
    overrides it for a copy of a working tree whose .git is not its own."""
    return os.environ.get("RAWK_COMMIT") or subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()


@dataclass
class Timed:
    """Medians over the timed frames of :func:`frames`."""
    gpu_ms: dict[str, float]     # per stage
    gpu_total_ms: float          # of each frame's sum over stages
    draw_ms: float               # Renderer.draw: Python and the GL calls, not the GPU's work
    wall_ms: float               # draw + finish
    stats: list[dict]            # draw's stats of every timed frame


def frames(r: rawk.Renderer, scene: rawk.Scene, n: int, warmup: int = 3) -> Timed:
    """Draw ``scene`` ``warmup + n`` times, finishing each frame so its timers are read
    (``Renderer.finish``)."""
    gpu: dict[str, list[float]] = {}
    totals, draw, wall, stats = [], [], [], []
    for i in range(warmup + n):
        t0 = time.perf_counter()
        s = r.draw(scene)
        t1 = time.perf_counter()
        r.ctx.finish()
        if i >= warmup:
            draw.append((t1 - t0) * 1e3)
            wall.append((time.perf_counter() - t0) * 1e3)
            stats.append(s)
            times = r.finish()        # the GPU is done: this frame's own times
            totals.append(sum(times.values()))
            for k, v in times.items():
                gpu.setdefault(k, []).append(v)
    return Timed({k: statistics.median(v) for k, v in gpu.items()}, statistics.median(totals),
                 statistics.median(draw), statistics.median(wall), stats)
