"""Many scenarios at once: ``simulate_batch(scenarios)`` over all cores, and
:class:`BatchSimulation`, the same stepped (``advance``, per-run held commands, ``reset``).

Scenarios are grouped by their law's class and whether a guidance stage runs (a path),
and by the scalar settings the loop takes (step, steps, control hold, save
interval, noise seed, tail start). Within a group the per-run arrays of
:meth:`Scenario.kernel_inputs` are padded to a common shape and stacked on a leading run
axis for ``core.sim.advance_batch``. A group runs in the loop every law runs in, or, with
``loop="inlined"`` (or ``"auto"`` for a group of at least ``INLINE_RUN_STEPS`` run-steps),
in a loop specialised on its law (``auvtrack.engine.loops``), the same numbers. A group is advanced in pieces of about
``PIECE_SECONDS`` of work (Ctrl-C is honoured between pieces). Padding never changes a result: padded disturbance rows
are active on [0, 0) (never), padded sines have zero amplitude (skipped), padded spline
pieces lie beyond ``npieces``, padded drag nodes have zero weight.
"""
from __future__ import annotations

import contextlib
import warnings
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.core.typing.typeof import Purpose

from auvtrack.core import sim as core
from auvtrack.engine.loops import check_loop, choose
from auvtrack.engine.simulate import (KernelInputs, PieceSizer, Result, Scenario, allocate_outputs,
                        allocate_states, metrics_from, refuse_estimator, result_from, row)

# ``core.sim.advance_batch`` hands each thread one contiguous block of runs. Runs that fail early are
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
    _saved: tuple             # per run: (group outputs, group states, row) or None

    def __len__(self) -> int:
        return len(self.scenarios)

    def result(self, i: int) -> Result:
        """Run ``i`` as a :class:`Result` (needs series: ``save_every`` != 0)."""
        if isinstance(self._saved[i], Result):  # a run on the estimate (engine.estimated)
            return self._saved[i]
        if self._saved[i] is None:
            raise ValueError("no series were saved (simulate_batch with save_every=0)")
        out, st, r = self._saved[i]
        return result_from(self.scenarios[i], row(out, r), row(st, r))


def group_key(scenario: Scenario, save_every: int) -> tuple:
    """What one ``advance_batch`` call shares: the loop's key and the scalar arguments."""
    return (scenario.loop_key(), scenario.step_settings(save_every))


def _pad_stack(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """Stack arrays of equal rank, zero-padding each axis to the largest size."""
    shapes = {a.shape for a in arrays}
    if len(shapes) == 1:  # nothing to pad (the usual case): one copy
        return np.stack(arrays).astype(arrays[0].dtype, copy=False)
    shape = tuple(max(sizes) for sizes in zip(*shapes))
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
    if workers is not None and (isinstance(workers, bool) or not isinstance(
            workers, (int, np.integer))):  # 1.5 is not taken as 1
        raise ValueError(f"workers must be a whole number of threads (or None), got {workers!r}")
    n = limit if workers is None else int(workers)
    if not 1 <= n <= limit:
        raise ValueError(f"workers must be between 1 and {limit} on this machine, got {workers}")
    return n


@contextlib.contextmanager
def numba_threads(workers: int | None):
    """Run the parallel kernel on ``workers`` threads (None: all); restores the setting."""
    n = thread_count(workers)
    old = numba.get_num_threads()
    if n != old:  # setting it costs a few µs: a stepped environment enters here every step
        numba.set_num_threads(n)
    try:
        yield n
    finally:
        if n != old:
            numba.set_num_threads(old)


def compiled(kernel, *args):
    """``kernel``'s machine code for the types of ``args`` (compiled, or loaded from the disk
    cache, as a call would), to be called directly with arguments of exactly those types.
    A dispatcher types every argument of every call (~10 µs a call for the bundles of a
    batch, named tuples of arrays; the env steps call three kernels a step); a group's
    bundles keep their types (they are written in place), so it types them once."""
    with warnings.catch_warnings():  # numba's note on kernel arguments, at compilation
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return kernel.compile(tuple(numba.typeof(a, Purpose.argument) for a in args))


def balanced(members: list[int]) -> list[int]:
    """``members`` in a fixed pseudo-random order (load balance, see SHUFFLE_SEED)."""
    order = np.random.default_rng(SHUFFLE_SEED).permutation(len(members))
    return [members[i] for i in order]


class _Group:
    """Runs sharing kernels and step settings: stacked inputs, states and outputs."""

    def __init__(self, key, members: list[int], inputs: list, loop: str = "auto"):
        self.key = key
        (law_class, _), self.cfg = key
        self.members = members  # batch indices, in row order
        self.rows = np.asarray(members, dtype=np.int64)  # the same, for indexing
        self.inputs = stack_inputs([inputs[i] for i in members])
        n, n_cs = len(members), self.inputs.cs0.shape[1]
        se = self.cfg.save_every
        self.out = allocate_outputs(n, self.cfg.n_steps // se + 1 if se else 0, n_cs)
        self.state = allocate_states(n, n_cs)
        self.scratch = np.empty((n, core.N_SCRATCH))
        self.loop = choose(law_class, loop, n * self.cfg.n_steps)
        self._entries: dict = {}  # kernel → its compiled entry for this group's arguments
        self.init(np.arange(n))

    def _call(self, kernel, *args) -> None:
        """``kernel(*args)`` on the entry typed at the group's first call (every argument
        keeps its type: the bundles are the group's own, the rest are built by the callers
        below with fixed dtypes)."""
        fn = self._entries.get(kernel)
        if fn is None:
            fn = self._entries[kernel] = compiled(kernel, *args)
        fn(*args)

    def init(self, rows: np.ndarray) -> None:
        """Put ``rows`` (int64) at the start of their runs."""
        self._call(core.init_batch, self.inputs, self.state, rows)

    def snapshot(self, meas: np.ndarray, ref: np.ndarray, x: np.ndarray) -> None:
        """Each run's snapshot into its batch row of ``meas``, ``ref``, ``x``."""
        self._call(core.snapshot_batch, self.inputs, self.cfg, self.state, self.rows, meas,
                   ref, x)

    def fits(self, inputs: KernelInputs) -> bool:
        """Stacked ``inputs`` (arrays with a leading run axis) fit this group's padded arrays
        (a reset can write them in place)."""
        return all(new.shape[1:] == have.shape[1:] or (
                   new.ndim == have.ndim
                   and all(a <= b for a, b in zip(new.shape[1:], have.shape[1:])))
                   for new, have in zip(inputs, self.inputs))

    def write(self, rows: np.ndarray, inputs: KernelInputs) -> None:
        """Put stacked ``inputs`` (arrays) in ``rows``, padded as :func:`stack_inputs` pads."""
        for new, have in zip(inputs, self.inputs):
            if new.shape[1:] == have.shape[1:]:
                have[rows] = new
            else:
                have[rows] = 0
                have[(rows, *(slice(0, n) for n in new.shape[1:]))] = new

    def active_rows(self) -> np.ndarray:
        return np.flatnonzero(self.state.counters[:, core.C_DONE] == 0)

    def advance(self, n: int, rows: np.ndarray, external: np.ndarray, cmd: np.ndarray):
        """``n`` steps of ``rows`` (int64), holding ``cmd`` ((m, 2) float) where ``external``
        ((m,) bool)."""
        args = (self.inputs, self.cfg, self.state, self.out, rows, int(n), external, cmd,
                self.scratch, core.NO_TABLE, 0, np.zeros(rows.size, np.bool_))
        run_rows, law = self.loop.entry("rows", *args)
        core.advance_batch(run_rows, law, *args[:-3])


class BatchSimulation:
    """N runs stepped together on all cores: :class:`auvtrack.engine.simulate.Simulation` for a batch.

    ``advance(n, hold_commands_deg)`` continues every unfinished run by ``n`` of its steps,
    optionally holding a per-run command (an (N, 2) array of stern, bow deg; NaN rows keep
    their controller); ``reset(indices, scenarios)`` starts chosen runs afresh on new
    scenarios (the other runs carry on untouched). Each run's result equals
    ``simulate(scenario, run_id)``'s when it is advanced without held commands.
    """

    def __init__(self, scenarios: Sequence[Scenario], save_every: int | None = 0,
                 workers: int | None = None, run_ids: Sequence[int] | None = None,
                 loop: str = "auto"):
        self.scenarios = list(scenarios)
        for sc in self.scenarios:  # stepped together on the true state
            refuse_estimator(sc, "BatchSimulation")
        self.loop = check_loop(loop)
        n = len(self.scenarios)
        self.run_ids = (np.zeros(n, dtype=np.int64) if run_ids is None
                        else np.array(run_ids, dtype=np.int64))
        if self.run_ids.shape != (n,):
            raise ValueError(f"run_ids needs {n} entries, got {self.run_ids.shape}")
        self.save_every = save_every
        self.workers = thread_count(workers)
        self._inputs: list = [None] * n  # per run KernelInputs
        self._groups: list[_Group] = []
        self._where: list[tuple[int, int]] = [(-1, -1)] * n  # run → (group, row)
        self._build(range(n))

    def __len__(self) -> int:
        return len(self.scenarios)

    def _key(self, sc: Scenario):
        se = sc.settings.save_every if self.save_every is None else int(self.save_every)
        return group_key(sc, se)

    def _build(self, fresh):
        """Regroup the runs; runs ``fresh`` start at t = 0, the others keep their state and
        series (copied row by row into their new group)."""
        fresh = set(fresh)
        for i in fresh:
            self._inputs[i] = self.scenarios[i].kernel_inputs(int(self.run_ids[i]))
        keep = {i: (self._groups[g], r) for i, (g, r) in enumerate(self._where)
                if i not in fresh}
        keys: dict = {}
        for i, sc in enumerate(self.scenarios):
            keys.setdefault(self._key(sc), []).append(i)
        self._groups = [_Group(key, balanced(members), self._inputs, self.loop)
                        for key, members in keys.items()]
        for gi, g in enumerate(self._groups):
            for r, i in enumerate(g.members):
                self._where[i] = (gi, r)
                if i in keep:
                    pg, pr = keep[i]
                    for a, b in zip((*g.state, *g.out), (*pg.state, *pg.out)):
                        a[r] = b[pr]

    def reset(self, indices: Sequence[int], scenarios: Sequence[Scenario] | None = None,
              run_ids: Sequence[int] | None = None, inputs: KernelInputs | None = None) -> None:
        """Restart runs ``indices`` at t = 0, on ``scenarios`` (default: their own) and with
        ``run_ids`` (default: their own sensor-noise streams).

        ``inputs``: the new runs' kernel inputs, already packed and stacked on a leading axis
        in the order of ``indices`` (as ``campaign.packing.stacked_inputs`` packs drawn
        values without a scenario per run), used instead of packing ``scenarios``; their
        ``run_id`` field is the runs' ids. The caller vouches that they are the packing of
        ``scenarios`` (default: the runs' own) with its drawn values: the scenario only
        decides the group (kernels, step settings) and the settings :meth:`result` reads.
        """
        indices = [int(i) for i in indices]
        for i in indices:
            if not 0 <= i < len(self):
                raise IndexError(f"run index {i} out of range for a batch of {len(self)}")
        if scenarios is not None:
            scenarios = list(scenarios)
            if len(scenarios) != len(indices):
                raise ValueError(f"{len(indices)} indices but {len(scenarios)} scenarios")
            for i, sc in zip(indices, scenarios):
                refuse_estimator(sc, "BatchSimulation")
                self.scenarios[i] = sc
        if inputs is not None:
            if run_ids is not None:
                raise ValueError("give run_ids or inputs (with their run_id), not both")
            if np.shape(inputs.run_id) != (len(indices),):
                raise ValueError(f"{len(indices)} indices but inputs of "
                                 f"{np.shape(inputs.run_id)} runs")
            run_ids = inputs.run_id
        if run_ids is not None:
            self.run_ids[indices] = np.asarray(run_ids, dtype=np.int64)
        if not indices:
            return
        if inputs is None and scenarios is None and run_ids is None:
            self._restart(indices)  # the same inputs: reset states in place
            return
        packed = inputs is not None
        if packed:
            inputs = KernelInputs(*(np.asarray(a) for a in inputs))
        else:
            inputs = stack_inputs([self.scenarios[i].kernel_inputs(int(self.run_ids[i]))
                                   for i in indices])
        where = np.array([self._where[i] for i in indices])
        groups = set(where[:, 0].tolist())
        moved = scenarios is not None and any(
            self._key(self.scenarios[i]) != self._groups[g].key
            for i, g in zip(indices, where[:, 0]))
        if moved or not all(self._groups[g].fits(inputs) for g in groups):
            self._build(indices)  # another group or a larger shape: regroup, fresh series
            if not packed:
                return
            self._keep_inputs(indices, inputs)  # then the given packing replaces the scenarios'
            self._build(())
        else:
            self._keep_inputs(indices, inputs)
            for g in groups:
                if len(groups) == 1:
                    self._groups[g].write(where[:, 1], inputs)
                    continue
                mine = np.flatnonzero(where[:, 0] == g)
                self._groups[g].write(where[mine, 1], KernelInputs(*(a[mine] for a in inputs)))
        self._restart(indices)

    def _keep_inputs(self, indices, inputs: KernelInputs) -> None:
        """Each run's own (padded) row of stacked ``inputs``, which regrouping stacks again."""
        for i, row in zip(indices, zip(*inputs)):
            self._inputs[i] = KernelInputs._make(row)

    def _restart(self, indices) -> None:
        where = np.array([self._where[i] for i in indices]).reshape(-1, 2)
        for g in set(where[:, 0].tolist()):
            self._groups[g].init(where[where[:, 0] == g, 1])

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: the run reached its end or failed."""
        return self._per_run(lambda g: g.state.counters[:, core.C_DONE] != 0, bool)

    @property
    def step(self) -> np.ndarray:
        return self._per_run(lambda g: g.state.counters[:, core.C_STEP], np.int64)

    @property
    def t_T(self) -> np.ndarray:
        """(N,) current time of each run (T); after a failure, the time it happened."""
        return self._per_run(lambda g: np.where(g.state.counters[:, core.C_DONE] != 0,
                                                g.state.t_end[:, 0],
                                                g.state.counters[:, core.C_STEP] * g.cfg.dt),
                             float)

    @property
    def status(self) -> np.ndarray:
        """(N,) ``core.sim.STATUS_*`` of each run (STATUS_OK while running)."""
        return self._per_run(lambda g: g.state.counters[:, core.C_STATUS], np.int64)

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`Simulation.snapshot` of every run: (N, N_MEAS) measurements, (N, N_REF)
        references, (N, N_FIXED) true states, in batch order, one compiled call a group."""
        n = len(self)
        out = (np.empty((n, core.N_MEAS)), np.empty((n, core.N_REF)), np.empty((n, core.N_FIXED)))
        for g in self._groups:
            g.snapshot(*out)
        return out

    @property
    def verdict(self) -> list[str]:
        done, status = self.done, self.status
        return [core.STATUS_NAMES[s] if d else "running" for d, s in zip(done, status)]

    def _per_run(self, fn, dtype) -> np.ndarray:
        out = np.zeros(len(self), dtype=dtype)
        for g in self._groups:
            out[g.rows] = fn(g)
        return out

    def advance(self, n_steps: int, hold_commands_deg=None) -> None:
        """Continue every unfinished run by ``n_steps`` (fewer at its end); with
        ``hold_commands_deg`` ((N, 2), stern and bow deg) run i applies row i in every stage
        instead of its controller's command (a NaN row: its controller)."""
        n = int(n_steps)
        if n < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        cmds = None
        if hold_commands_deg is not None:
            cmds = np.asarray(hold_commands_deg, dtype=float)
            if cmds.shape != (len(self), 2):
                raise ValueError(f"hold_commands_deg must have shape ({len(self)}, 2), "
                                 f"got {cmds.shape}")
        with numba_threads(self.workers):
            for g in self._groups:
                self._advance_group(g, n, cmds)

    def _advance_group(self, g: _Group, n: int, cmds) -> None:
        rows = g.active_rows()
        if not rows.size:
            return
        m = len(g.members)
        external = np.zeros(m, dtype=np.bool_)
        cmd = np.zeros((m, 2))
        if cmds is not None:
            mine = cmds[g.members]
            external = ~np.isnan(mine).any(axis=1)
            cmd[external] = mine[external]
            if not np.all(np.isfinite(cmd)):
                raise ValueError("hold_commands_deg must be finite (NaN: the controller)")
        g.advance(n, rows, external, cmd)

    def run(self, progress=None) -> BatchResult:
        """Advance every run to its end, group by group, in pieces of about PIECE_SECONDS
        (wall time); ``progress(runs_done, n_runs)`` after each piece. Returns :meth:`result`."""
        with numba_threads(self.workers) as threads:
            for g in self._groups:
                sizer = PieceSizer(work_per_step=len(g.members) / threads)
                no_hold = np.zeros(len(g.members), np.bool_), np.zeros((len(g.members), 2))
                while True:
                    rows = g.active_rows()
                    if not rows.size:
                        break
                    sizer.timed(lambda k: g.advance(k, rows, *no_hold), sizer.steps)
                    if progress is not None:
                        progress(int(np.sum(self.done)), len(self))
        return self.result()

    def result(self) -> BatchResult:
        """Status, metrics (and saved series) of every run, as far as it got."""
        n = len(self)
        status = np.zeros(n, dtype=np.int64)
        t_end = self.t_T
        acc = np.zeros((n, core.N_METRICS))
        saved: list = [None] * n
        done = self.done
        for g in self._groups:
            status[g.members] = g.state.counters[:, core.C_STATUS]
            acc[g.members] = g.state.metrics
            if g.cfg.save_every:
                for r, i in enumerate(g.members):
                    saved[i] = (g.out, g.state, r)
        metrics = tuple(metrics_from(acc[i], int(status[i]), float(t_end[i]), sc.settings,
                                     bool(done[i]), sc.reference)
                        for i, sc in enumerate(self.scenarios))
        return BatchResult(tuple(self.scenarios), status, t_end, acc, metrics, tuple(saved))


def simulate_batch(scenarios: Sequence[Scenario], save_every: int | None = 0,
                   workers: int | None = None,
                   run_ids: Sequence[int] | None = None, progress=None,
                   loop: str = "auto") -> BatchResult:
    """Simulate every scenario; the metrics of each equal ``simulate(scenario)``'s exactly.

    ``save_every``: 0 saves no series (fastest), None each scenario's own setting, k > 0
    every k steps. ``workers``: threads (None: all cores). ``run_ids``: the sensor-noise
    stream of each run (default 0, as ``simulate``); results never depend on ``workers``
    or on how scenarios are grouped. Runs in pieces of about ``PIECE_SECONDS`` (Ctrl-C is
    honoured between them); ``progress(runs_done, n_runs)`` is called after each piece.
    ``loop``: "generic", "inlined" or "auto" (``auvtrack.engine.loops``; never a different
    number). Laws fly on the true state: a scenario with an ``[estimator]`` is refused here
    and flown on its estimate by ``auvtrack.simulate_batch`` (``auvtrack.engine.entry``).
    """
    return BatchSimulation(scenarios, save_every, workers, run_ids, loop).run(progress)
