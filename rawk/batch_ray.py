"""rawk batch on Ray: actors that each run a :class:`rawk.batch.Session`, on the GPU Ray
assigns them where the cluster has GPUs."""
from __future__ import annotations

import os
from collections import Counter, deque
from collections.abc import Iterator
from pathlib import Path

from .batch import MAX_ATTEMPTS, FrameResult, Session
from .batch_jobs import Job
from .errors import RawkError, install_hint

__all__ = ["ray_actors"]


class _RayWorker:
    """A Ray actor owning one Renderer, on the GPU Ray assigned it when it has one."""

    def __init__(self, out_dir: Path | None, use_gpu: bool) -> None:
        # Ray sets the actor's CUDA_VISIBLE_DEVICES to the GPU it assigned, so that GPU is
        # the actor's CUDA device 0, matched to its EGL device like any CUDA index.
        self.session = Session(out_dir, 0 if use_gpu else None, f"ray actor pid {os.getpid()}")

    def render(self, job: Job) -> FrameResult:
        return self.session.render(job)


def ray_actors(jobs: list[Job], out_dir: Path | None, workers: int | None,
         address: bool | str) -> Iterator[FrameResult]:
    """Ray actors, one Renderer each; Ray restarts an actor that dies and retries its tasks."""
    if not jobs:
        return
    try:
        import ray
    except ImportError:
        raise RawkError(f"the Ray back end needs Ray: {install_hint('ray')}") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=None if address is True else address, log_to_driver=False)
    actors = []
    try:
        resources = ray.cluster_resources()
        gpus = int(resources.get("GPU", 0))
        # No more actors than the cluster can place, or the extra ones would wait forever.
        capacity = max(1, gpus or int(resources.get("CPU", 1)))
        count = min(workers or capacity, capacity, len(jobs))
        cls = ray.remote(_RayWorker).options(num_cpus=1, num_gpus=1 if gpus else 0,
                                             max_restarts=MAX_ATTEMPTS,
                                             max_task_retries=MAX_ATTEMPTS)
        actors = [cls.remote(out_dir, bool(gpus)) for _ in range(count)]
        queue, running, held = deque(jobs), {}, Counter()
        while queue or running:
            for a, actor in enumerate(actors):
                # Two per actor: the next one is already in its mailbox when one ends.
                while queue and held[a] < 2:
                    job = queue.popleft()
                    running[actor.render.remote(job)] = (a, job)
                    held[a] += 1
            done, _ = ray.wait(list(running), num_returns=1)
            a, job = running.pop(done[0])
            held[a] -= 1
            try:
                yield ray.get(done[0])
            except ray.exceptions.RayTaskError as e:
                raise (e.cause if isinstance(e.cause, Exception) else e) from None
            except ray.exceptions.RayActorError:
                raise RawkError(f"{job.where}: the Ray actor rendering this frame died "
                                f"{MAX_ATTEMPTS + 1} times") from None
    finally:
        for actor in actors:
            ray.kill(actor)
        if started:
            ray.shutdown()

