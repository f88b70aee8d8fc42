"""Many scenarios in one call: ``simulate_batch(scenarios)`` over all cores.

Scenarios are grouped by what the compiled kernel is specialised on (controller and
reference kernels) and by the scalar settings it takes (step, steps, control hold, save
interval, noise seed, tail start). Within a group the per-run arrays of
:meth:`Scenario.kernel_inputs` are padded to a common shape and stacked on a leading run
axis for ``core.sim.run_batch``. Padding never changes a result: padded disturbance rows
are active on [0, 0) (never), padded sines have zero amplitude (skipped), padded spline
pieces lie beyond ``npieces``, padded drag nodes have zero weight.
"""
from __future__ import annotations

import contextlib
import dataclasses
import warnings
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np
from numba.core.errors import NumbaExperimentalFeatureWarning

from ..core import sim as core
from ..simulate import KernelInputs, Result, Scenario, allocate_outputs, result_from, metrics_from

# The threading layer hands each thread one contiguous block of runs (OpenMP's static
# schedule; numba's parallel chunk size does not make it dynamic). Runs that fail early are
# short, and neighbours in a sweep tend to fail together, so each group's runs are put in a
# fixed pseudo-random order first: every block then gets a fair share of long and short
# runs. Results do not depend on the order (runs are independent).
SHUFFLE_SEED = 20240601


@dataclass(frozen=True)
class BatchResult:
    """Per-run status, end time, raw metric accumulator and named metrics, in input order;
    saved series when asked for (see :meth:`result`)."""

    scenarios: tuple[Scenario, ...]
    status: np.ndarray        # (n,) core.STATUS_*
    t_end_T: np.ndarray       # (n,) time of failure, or t_final
    accumulators: np.ndarray  # (n, core.N_METRICS)
    metrics: tuple[dict, ...]
    _saved: tuple             # per run: (group outputs, row) or None

    def __len__(self) -> int:
        return len(self.scenarios)

    def result(self, i: int) -> Result:
        """Run ``i`` as a :class:`Result` (needs series: ``save_every`` != 0)."""
        if self._saved[i] is None:
            raise ValueError("no series were saved (simulate_batch with save_every=0)")
        (out_t, out_x, out_extra, out_cs, n_saved), r = self._saved[i]
        return result_from(self.scenarios[i], out_t[r], out_x[r], out_extra[r], out_cs[r],
                       self.accumulators[i], self.status[i], self.t_end_T[i], n_saved[r])


def group_key(scenario: Scenario, save_every: int) -> tuple:
    """What one ``run_batch`` call shares: kernels and the scalar arguments."""
    s = scenario.settings
    return (scenario.kernels(), s.dt, s.n_steps, s.hold_every, save_every, scenario.noise.seed,
            s.t_tail)


def _pad_stack(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """Stack arrays of equal rank, zero-padding each axis to the largest size."""
    shape = tuple(max(sizes) for sizes in zip(*(a.shape for a in arrays)))
    out = np.zeros((len(arrays), *shape), dtype=arrays[0].dtype)
    for r, a in enumerate(arrays):
        out[(r, *(slice(0, n) for n in a.shape))] = a
    return out


def stack_inputs(inputs: Sequence[KernelInputs]) -> KernelInputs:
    """One :class:`KernelInputs` whose arrays have a leading run axis."""
    fields = {}
    for name in KernelInputs._fields:
        column = [getattr(k, name) for k in inputs]
        if name == "run_id":
            fields[name] = np.asarray(column, dtype=np.int64)
        else:
            fields[name] = _pad_stack([np.asarray(a) for a in column])
    fields["npieces"] = fields["npieces"].astype(np.int64)
    return KernelInputs(**fields)


def thread_count(workers: int | None) -> int:
    """Threads for ``workers`` (None: all the machine allows); ValueError if impossible."""
    limit = numba.config.NUMBA_NUM_THREADS
    n = limit if workers is None else int(workers)
    if not 1 <= n <= limit:
        raise ValueError(f"workers must be between 1 and {limit} on this machine, got {workers}")
    return n


@contextlib.contextmanager
def numba_threads(workers: int | None):
    """Run the parallel kernel on ``workers`` threads (None: all); restores the setting."""
    n = thread_count(workers)
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(old)


def balanced(members: list[int]) -> list[int]:
    """``members`` in a fixed pseudo-random order (load balance, see SHUFFLE_SEED)."""
    order = np.random.default_rng(SHUFFLE_SEED).permutation(len(members))
    return [members[i] for i in order]


def _run_group(scenarios: Sequence[Scenario], run_ids: Sequence[int], save_every: int):
    """``core.sim.run_batch`` over one group; returns (status, t_fail, acc, outputs)."""
    first = scenarios[0]
    s = first.settings
    k = stack_inputs([sc.kernel_inputs(int(rid)) for sc, rid in zip(scenarios, run_ids)])
    n = len(scenarios)
    saving = s if save_every == s.save_every else _with_save(s, save_every)
    out_t, out_x, out_extra, out_cs, acc = allocate_outputs(n, saving, k.cs0.shape[1])
    status, t_fail, n_saved = np.zeros(n, np.int64), np.zeros(n), np.zeros(n, np.int64)
    with warnings.catch_warnings():  # numba's note on kernel arguments, at compilation
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        core.run_batch(
            *first.kernels(), k.cp, k.cs0, k.coeff, k.var, k.drag_xi, k.drag_w, k.dist, k.act,
            k.sines, k.offset, k.breaks, k.coefs, k.npieces, k.x0, s.dt, s.n_steps,
            s.hold_every, save_every, k.noise_std, first.noise.seed, k.run_id, k.limits,
            s.t_tail, out_t, out_x, out_extra, out_cs, acc,
            status, t_fail, n_saved)
    return status, t_fail, acc, (out_t, out_x, out_extra, out_cs, n_saved)


def _with_save(settings, save_every: int):
    return dataclasses.replace(settings, save_every=save_every)


def simulate_batch(scenarios: Sequence[Scenario], save_every: int | None = 0,
                   workers: int | None = None,
                   run_ids: Sequence[int] | None = None) -> BatchResult:
    """Simulate every scenario; the metrics of each equal ``simulate(scenario)``'s exactly.

    ``save_every``: 0 saves no series (fastest), None each scenario's own setting, k > 0
    every k steps. ``workers``: threads (None: all cores). ``run_ids``: the sensor-noise
    stream of each run (default 0, as ``simulate``); results never depend on ``workers``
    or on how scenarios are grouped.
    """
    scenarios = tuple(scenarios)
    n = len(scenarios)
    ids = np.zeros(n, dtype=np.int64) if run_ids is None else np.asarray(run_ids, np.int64)
    if ids.shape != (n,):
        raise ValueError(f"run_ids needs {n} entries, got {ids.shape}")
    groups: dict[tuple, list[int]] = {}
    for i, sc in enumerate(scenarios):
        se = sc.settings.save_every if save_every is None else int(save_every)
        groups.setdefault(group_key(sc, se), []).append(i)
    status = np.zeros(n, dtype=np.int64)
    t_end = np.zeros(n)
    acc = np.zeros((n, core.N_METRICS))
    saved: list = [None] * n
    with numba_threads(workers):
        for key, members in groups.items():
            members = balanced(members)
            se = key[4]
            st, tf, ac, outs = _run_group([scenarios[i] for i in members], ids[members], se)
            status[members], t_end[members], acc[members] = st, tf, ac
            if se:
                for row, i in enumerate(members):
                    saved[i] = (outs, row)
    metrics = tuple(metrics_from(acc[i], int(status[i]), float(t_end[i]), sc.settings)
                    for i, sc in enumerate(scenarios))
    return BatchResult(scenarios, status, t_end, acc, metrics, tuple(saved))
