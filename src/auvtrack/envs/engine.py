"""The envs' view of the stepping API: runs as arrays with a leading run axis.

Everything the environments read from the engine goes through these two classes, on the
public stepping API only: ``advance`` with held commands, ``reset``, ``snapshot()`` (the
measurement in the kernel layout, the reference and the true plant + actuator state at
each run's current step), ``status``, ``done``, ``t_T``.
"""
from __future__ import annotations

import numpy as np

from auvtrack.engine.batch import BatchSimulation, thread_count
from auvtrack.engine.simulate import Simulation


class SingleEngine:
    """One run (a :class:`Simulation`), as a batch of one."""

    def __init__(self, scenario, run_id: int):
        self.reset(scenario, run_id)

    def reset(self, scenario, run_id: int) -> None:
        self._sim = Simulation(scenario, run_id=int(run_id), save_every=0)

    def advance(self, n: int, commands_deg: np.ndarray) -> None:
        self._sim.advance(n, hold_command_deg=commands_deg[0])

    def snapshot(self):
        """(meas (1, 8), reference (1, 6), state (1, 7))."""
        return tuple(a[None] for a in self._sim.snapshot())

    @property
    def status(self) -> np.ndarray:
        return np.array([self._sim.status])

    @property
    def done(self) -> np.ndarray:
        return np.array([self._sim.done])

    @property
    def t_T(self) -> np.ndarray:
        return np.array([self._sim.t_T])


class BatchEngine:
    """N runs in one multi-threaded compiled call a step (a :class:`BatchSimulation`), their
    inputs packed by the caller (``task.EpisodeInputs``). Threads: ``workers`` (None: all
    cores), never more than there are runs (a thread without a run would only wait)."""

    def __init__(self, base, n: int, workers: int | None = None):
        workers = min(thread_count(workers), n)
        self._bs = BatchSimulation([base] * n, save_every=0, workers=workers)

    def reset(self, rows, inputs) -> None:
        """Start runs ``rows`` afresh on the stacked kernel ``inputs`` (their run ids too)."""
        self._bs.reset(rows, inputs=inputs)

    def advance(self, n: int, commands_deg: np.ndarray) -> None:
        self._bs.advance(n, hold_commands_deg=commands_deg)

    def snapshot(self):
        """(meas (N, 8), reference (N, 6), state (N, 7))."""
        return self._bs.snapshot()

    @property
    def status(self) -> np.ndarray:
        return self._bs.status

    @property
    def done(self) -> np.ndarray:
        return self._bs.done

    @property
    def t_T(self) -> np.ndarray:
        return self._bs.t_T
