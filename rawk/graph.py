"""The order of a frame's stages, from the slots each declares it reads and writes."""
from __future__ import annotations

from typing import Sequence

from .errors import PipelineError
from .settings import Settings
from .stages.base import OVER, Stage


def order(stages: Sequence[Stage], settings: Settings) -> list[Stage]:
    """The stages in an order their declarations allow: a slot's writer first, then the
    stages that draw over it or rewrite it (those that read it and write it, or write it
    OVER) in the order given, then the stages that only read it. Among stages free to run,
    the one given first runs first. A required read that no stage writes, two stages that
    each make a slot, or a cycle raise PipelineError naming the stages and the slot."""
    index = {id(st): i for i, st in enumerate(stages)}
    makers: dict[str, Stage] = {}
    editors: dict[str, list[Stage]] = {}
    readers: dict[str, list[Stage]] = {}
    for st in stages:
        reads = set(st.reads(settings))
        for slot, target in st.writes(settings).items():
            if target is OVER or slot in reads:
                editors.setdefault(slot, []).append(st)
            elif slot in makers:
                raise PipelineError(f"slot {slot!r} is written by both the {makers[slot].name!r} "
                                    f"and the {st.name!r} stage: one stage makes a slot (others "
                                    "may draw over it, declared OVER, or read and rewrite it)")
            else:
                makers[slot] = st
        for slot in reads | set(st.optional_reads(settings)):
            if slot not in st.writes(settings):
                readers.setdefault(slot, []).append(st)
    for st in stages:
        for slot in st.reads(settings):
            if slot not in makers:
                raise PipelineError(f"the {st.name!r} stage reads slot {slot!r}, which no stage "
                                    f"of this pipeline makes ({', '.join(s.name for s in stages)})")
    after: dict[int, set[int]] = {id(st): set() for st in stages}   # stage -> stages before it
    for slot, maker in makers.items():
        chain = [maker] + editors.get(slot, [])
        for first, then in zip(chain, chain[1:]):
            after[id(then)].add(id(first))
        for reader in readers.get(slot, []):
            after[id(reader)].add(id(chain[-1]))
    for slot, chain in editors.items():   # drawn over with no maker: the caller's, in order
        if slot not in makers:
            for first, then in zip(chain, chain[1:]):
                after[id(then)].add(id(first))
    done: list[Stage] = []
    left = list(stages)
    while left:
        ready = [st for st in left if after[id(st)] <= {id(d) for d in done}]
        if not ready:
            names = ", ".join(sorted((st.name for st in left), key=lambda n: n))
            raise PipelineError(f"the stages {names} wait on each other's slots (a cycle): "
                                "no order runs each after the slots it reads")
        first = min(ready, key=lambda st: index[id(st)])
        done.append(first)
        left.remove(first)
    return done
