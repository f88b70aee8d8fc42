"""Compile (or load from the disk cache) what many scenarios will run, before their runs.

Every law runs in one compiled loop (``core.sim.GENERIC_LOOP``): a single run's, and the
loop of a block of runs around it (a batch's threads each run one block). On a fresh
machine the first compiles once, about 20-30 s, the second then in about 10 s (it calls
the first), and both load from numba's
disk cache in a fraction of a second afterwards. Each law compiles alone, in a fraction of a
second. :func:`precompile` does all of it up front, so that a long job's progress starts
when its runs do.
"""
from __future__ import annotations

from auvtrack.engine import interrupt
from auvtrack.engine.batch import BatchSimulation
from auvtrack.engine.simulate import Scenario, Simulation


def distinct(scenarios) -> list[Scenario]:
    """The first scenario of each distinct loop key (law class, path or not), in order."""
    seen = {}
    for sc in scenarios:
        seen.setdefault(sc.loop_key(), sc)
    return list(seen.values())


def precompile(scenarios) -> int:
    """Compile (or load) the scenarios' laws, the loop of a run and the loop of a batch;
    returns how many distinct laws there were. Ctrl-C is honoured between the pieces."""
    laws = distinct(scenarios)
    for sc in laws:
        sc.kernels()  # each law alone
        interrupt.check()
    if laws:
        Simulation(laws[0], save_every=0).advance(1)  # the RK4 loop
        interrupt.check()
        BatchSimulation(laws[:1] * 2, save_every=0, loop="generic").advance(1)  # around it
    return len(laws)
