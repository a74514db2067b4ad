"""rawk batch's local worker processes: each runs a :class:`rawk.batch.Session`, jobs dealt
out to them as they report back, a heartbeat from each so a stopped or hung worker is told
from a long frame; a worker that dies or hangs is replaced and its frames re-dealt."""
from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
import threading
import time
import warnings
from collections import Counter, deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path

from .batch import MAX_ATTEMPTS, WORKER_TIMEOUT, FrameResult, Session
from .batch_jobs import Job
from .errors import RawkError, RawkWarning

__all__ = ["local_workers"]


_HEARTBEAT = "heartbeat"


def _worker_main(conn: Connection, out_dir: Path | None, gpu: int | None,
                 interval: float = 1.0) -> None:
    """A local worker process: jobs come in through ``conn``, results (or the error) go out,
    and a heartbeat every ``interval`` seconds from a thread of its own, so the parent can
    tell a long frame from a stopped or hung process (which sends none)."""
    lock, stop = threading.Lock(), threading.Event()

    def send(message) -> None:
        with lock:
            conn.send(message)

    def beat() -> None:
        while not stop.wait(interval):
            try:
                send(_HEARTBEAT)
            except (OSError, ValueError):
                return

    threading.Thread(target=beat, name="rawk-heartbeat", daemon=True).start()
    try:
        session = Session(out_dir, gpu, f"pid {os.getpid()}")
        while True:
            # Finish the older frame once the next is drawing, or when no job is waiting.
            if len(session.pending) > 1 or (session.pending and not conn.poll()):
                send(session.finish())
                continue
            job = conn.recv()
            if job is None:
                return
            session.submit(job)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):   # the parent went away or was interrupted
        pass
    except Exception as e:   # every failure goes to the parent, which raises it
        send(e if isinstance(e, RawkError)
             else RawkError(f"worker pid {os.getpid()}: {type(e).__name__}: {e}"))
    finally:
        stop.set()


@dataclass(eq=False)   # one worker is equal only to itself
class _Process:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    device: int | None
    held: dict[int, Job]   # sent and not yet reported back, by job index
    seen: float = 0.0      # when it last sent anything (time.monotonic)


_GONE = object()   # a reader's last message: the worker's end of the pipe closed


def _reader(p: _Process, inbox: "queue_module.Queue") -> None:
    """Moves one worker's messages to the parent's inbox. A thread of its own, so a worker
    stopped in the middle of a message blocks only this thread, until the worker is killed."""
    try:
        while True:
            inbox.put((p, p.conn.recv()))
    except (EOFError, OSError, ValueError):
        inbox.put((p, _GONE))


# Jobs a local worker holds: one drawing, one reading back, one waiting in the pipe so the
# worker never idles for the round trip to the parent.
_LOCAL_DEPTH = 3


def local_workers(jobs: list[Job], out_dir: Path | None, workers: int,
           gpus: Sequence[int] | None, timeout: float = WORKER_TIMEOUT) -> Iterator[FrameResult]:
    """Worker processes (spawned: a forked GL driver is not safe), jobs dealt out as each
    reports back; a worker that dies, or sends no heartbeat for ``timeout`` seconds (stopped,
    hung) and is killed, is replaced and its frames go back to the queue."""
    mp = multiprocessing.get_context("spawn")
    interval = min(1.0, timeout / 10)
    inbox: queue_module.Queue = queue_module.Queue()

    def start(device: int | None) -> _Process:
        ours, theirs = mp.Pipe()
        p = mp.Process(target=_worker_main, args=(theirs, out_dir, device, interval), daemon=True)
        p.start()
        theirs.close()
        proc = _Process(p, ours, device, {}, time.monotonic())
        threading.Thread(target=_reader, args=(proc, inbox), name="rawk-worker-reader",
                         daemon=True).start()
        return proc

    def retire(p: _Process) -> None:
        """A worker that is gone: its frames go back to the queue, a new worker takes its place."""
        p.process.join()
        p.conn.close()
        procs.remove(p)
        for job in p.held.values():
            attempts[job.index] += 1
            if attempts[job.index] >= MAX_ATTEMPTS:
                raise RawkError(f"{job.where}: a worker died {MAX_ATTEMPTS} times while "
                                f"rendering this frame (last exit code {p.process.exitcode})")
        queue.extendleft(sorted(p.held.values(), key=lambda j: -j.index))
        if queue:
            procs.append(start(p.device))

    queue, attempts = deque(jobs), Counter()
    procs = [start(gpus[i % len(gpus)] if gpus else None) for i in range(min(workers, len(jobs)))]
    killed: set[int] = set()
    try:
        while queue or any(p.held for p in procs):
            for p in procs:
                while queue and len(p.held) < _LOCAL_DEPTH and p.process.pid not in killed:
                    job = queue.popleft()
                    p.held[job.index] = job
                    try:
                        p.conn.send(job)
                    except OSError:   # it died: its reader says so
                        break
            due = min(p.seen + timeout for p in procs if p.process.pid not in killed) \
                if len(killed) < len(procs) else time.monotonic() + timeout
            try:
                p, msg = inbox.get(timeout=max(0.0, due - time.monotonic()) + 0.05)
            except queue_module.Empty:
                p, msg = None, None
            if p is not None and p in procs:
                p.seen = time.monotonic()
                if msg is _GONE:
                    killed.discard(p.process.pid)
                    retire(p)
                elif isinstance(msg, RawkError):
                    raise msg
                elif not isinstance(msg, str):   # a frame; a str is a heartbeat
                    del p.held[msg.index]
                    yield msg
            now = time.monotonic()
            for q in procs:
                if q.process.pid not in killed and now - q.seen > timeout:
                    warnings.warn(f"worker pid {q.process.pid} sent no heartbeat for "
                                  f"{timeout:g} s (stopped or hung): killed, its "
                                  f"{len(q.held)} frame(s) go to another worker", RawkWarning)
                    killed.add(q.process.pid)
                    q.process.kill()   # its reader then sees the pipe close
    finally:
        for p in procs:
            try:
                p.conn.send(None)
            except OSError:
                pass
        for p in procs:
            p.process.join(timeout=min(10.0, timeout))
            if p.process.is_alive():
                p.process.kill()
                p.process.join()
            p.conn.close()
