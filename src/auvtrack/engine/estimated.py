"""Flying a law on the navigation filter's estimate (a scenario with ``[estimator]``).

The law is sampled every ``settings.control_period`` h (required) and its command held
(zero-order hold). At each sample k (t = k h) the sensors (:mod:`auvtrack.model.sensors`)
measure the true plant, the filter (:mod:`auvtrack.core.estimation`) is predicted from the
previous sample with the command it held and updated by the sensors due, and the law sees
the estimate as its :class:`~auvtrack.control.contract.Measurement`; the truth stays in the
outputs. The plant is the compiled RK4 loop of ``core.sim`` flown with an external held
command (as a plain-Python law is flown, :mod:`auvtrack.engine.python_loop`).

A compiled law (the seed's, the baselines, heading-only, a user's ``Controller``) runs with
the filter in one compiled kernel (``core.estimation.run_estimated``); a plain-Python law
(``law=``) is called from Python at each sample with the same filter kernel, the same
numbers. A law's own state (an adaptive law's estimates) is integrated on the estimate
at the control period: forward Euler, with the accelerations (ÿ, ψ̈) of the filter's
model at the estimate and the held command.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, ClassVar, NamedTuple

import numba
import numpy as np

from auvtrack.control.contract import Controller, Kernels, Measurement, ReferenceSample, kernel
from auvtrack.control.contract import compiled_law
from auvtrack.core import estimation as ce
from auvtrack.core import sim as core
from auvtrack.core.rng import gaussian_pair
from auvtrack.core.vehicle import plant_matrices
from auvtrack.engine import interrupt
from auvtrack.engine.simulate import PieceSizer, Result, Scenario, Simulation
from auvtrack.model import sensors as ms
from auvtrack.schema import ConfigError

DEG = 180.0 / math.pi


class _NoParams(NamedTuple):
    pass


@kernel
def _command_elsewhere(m, r, p, s):
    return 0.0, 0.0  # never used: the law on the estimate gives the held command


@dataclass(frozen=True)
class OnEstimate(Controller):
    """The plant loop's placeholder law while a law flies on the estimate."""

    kind: ClassVar[str] = "on-estimate"
    needs_two_rudders: ClassVar[bool] = False
    Params: ClassVar[type] = _NoParams
    kernels: ClassVar[Kernels] = Kernels(_command_elsewhere)

    def params(self):
        return _NoParams()


def check_estimated(scenario: Scenario) -> None:
    """ConfigError (one line) unless the scenario can fly on its estimator."""
    name = scenario.name
    if scenario.estimator is None:
        raise ConfigError(f"{name}: no [estimator]")
    s = scenario.settings
    if not s.control_period > 0:
        raise ConfigError(f"{name}: [estimator] needs settings.control_period > 0 (the law is "
                          "sampled and held on the estimate)")
    if any(scenario.noise.std()):
        raise ConfigError(f"{name}: [noise] beside [estimator]: the sensors carry their noise "
                          "(only noise.seed may be set)")
    if scenario.reference.is_path:
        raise ConfigError(f"{name}: [estimator] with a path reference is not supported (the "
                          "path's guidance runs on the truth); use a time reference")
    if not scenario.sensors:
        raise ConfigError(f"{name}: [estimator] needs [[sensors]]")


def design_of(scenario: Scenario):
    """The filter's process model: the law's design coefficients when it has them, else
    the vehicle's; the vehicle's cross-flow drag."""
    return getattr(scenario.controller, "design", None) or scenario.vehicle.coefficients


def make_filter(scenario: Scenario, run_id: int = 0) -> ce.Filter:
    """The run's filter and sensors at t = 0: packed, the initial estimate drawn."""
    est, sensors = scenario.estimator, scenario.sensors
    s = scenario.settings
    h = s.control_period
    lay = ms.state_layout(est, sensors)
    n, n_est = lay["n"], lay["n_est"]
    sens, windows = ms.pack_sensors(sensors, h, est.gate_probability,
                                    est.kind == "dead_reckoning")
    fp = np.zeros(ce.N_FP)
    design = design_of(scenario)
    plant_matrices(design.as_array(), fp[:ce.N_PM])
    fp[ce.FP_U] = design.u
    fp[ce.FP_QV] = est.accel_noise_v
    fp[ce.FP_QR] = math.radians(est.accel_noise_r_deg)
    fp[ce.FP_QC] = ms.current_walk(est, scenario.current)
    fp[ce.FP_DISC] = discretisation_coherence(fp, h) if est.discretisation_noise else 0.0
    gyro = next((p for p in sens if p[ce.SP_KIND] == ce.S_GYRO), None)
    fp[ce.FP_QB] = gyro[ce.SP_WALK] if gyro is not None else 0.0
    fp[ce.FP_LIMIT] = scenario.rudders.limit_deg
    fp[ce.FP_GROUND_LAW] = 1.0 if scenario.current.velocity == "ground" else 0.0
    xi, w = scenario.vehicle.drag.quadrature()
    n_samples = s.n_steps // s.hold_every + 1
    capacity = sum(n_samples // int(p[ce.SP_EVERY]) + 2 for p in sens)
    law = scenario.controller
    x0 = scenario.initial.as_array()
    ydot0 = design.u * math.sin(x0[2]) + x0[3] * math.cos(x0[2])
    z0 = np.asarray(law.initial_state(x0[1], ydot0, x0[2], x0[4]), dtype=float)
    f = ce.Filter(
        x=np.zeros(ce.N_MAX), P=np.zeros((ce.N_MAX, ce.N_MAX)),
        lay=np.array([n, n_est, lay.get("current_x", -1), lay.get("gyro_bias", -1),
                      lay["clone"]], dtype=np.int64),
        fp=fp, drag_xi=xi, drag_w=w, sens=sens, windows=windows,
        sst=np.zeros((len(sensors), ce.N_SS)), cmd=np.zeros(2),
        rec=np.zeros((n_samples, ce.N_REC)), log=np.zeros((capacity, ce.N_LOG)),
        counters=np.zeros(ce.N_K, np.int64), wk=np.zeros((4, ce.N_MAX, ce.N_MAX)),
        wv=np.zeros((8, ce.N_MAX)), truth=np.zeros(ce.N_TRUTH), law_z=z0.copy(),
        law_dz=np.zeros(z0.size), law_rec=np.zeros((n_samples, z0.size)),
        meas=np.zeros(8), ref=np.zeros(6))
    seed = int(scenario.noise.seed)
    std = [est.initial_std_L, est.initial_std_L, math.radians(est.initial_std_psi_deg),
           est.initial_std_v_U, math.radians(est.initial_std_r_deg_per_T)]
    draws = [g for p in range(4) for g in gaussian_pair(seed, int(run_id), 0,
                                                        ce.INIT_PAIR0 + p)]
    for i in range(5):  # the truth plus a draw of N(0, P0)
        f.x[i] = x0[i] + std[i] * draws[i]
        f.P[i, i] = std[i] ** 2
    if est.estimate_current:  # the true initial current plus a draw of N(0, P0)
        cx, cy = scenario.current.velocity_U()
        if scenario.current.varying:
            from auvtrack.core.currents import current_at

            cx, cy = current_at(scenario.current.pack(), seed, int(run_id), 0, s.dt,
                                np.full(3, -1.0))
        for a, c in enumerate((cx, cy)):
            i = lay["current_x"] + a
            f.x[i] = c + est.initial_std_current_U * draws[5 + a]
            f.P[i, i] = est.initial_std_current_U ** 2
    for j, p in enumerate(sens):
        f.sst[j, ce.SS_PEND_K] = -1.0
        if p[ce.SP_KIND] == ce.S_GYRO:
            g = gaussian_pair(seed, int(run_id), 0, int(p[ce.SP_PAIR]) + 2)[0]
            f.sst[j, ce.SS_BIAS] = p[ce.SP_BIAS] + p[ce.SP_BIAS_STD] * g
            f.truth[ce.T_BIAS] = f.sst[j, ce.SS_BIAS]
            if "gyro_bias" in lay:
                f.x[lay["gyro_bias"]] = p[ce.SP_BIAS]
                f.P[lay["gyro_bias"], lay["gyro_bias"]] = max(p[ce.SP_BIAS_STD], 1e-12) ** 2
    if lay["clone"] >= 0:  # a copy of the position until the first fix is taken
        c = lay["clone"]
        f.x[c:c + 2] = f.x[:2]
        f.P[c:c + 2, c:c + 2] = f.P[:2, :2]
        f.P[c:c + 2, :2] = f.P[:2, :2]
        f.P[:2, c:c + 2] = f.P[:2, :2]
    return f


def discretisation_coherence(fp: np.ndarray, h: float) -> float:
    """(1 + φ)/(1 - φ), φ = e^(λh), λ the slowest eigenvalue of the design's sway-yaw
    matrix (Eqs. 21-22 without drag): the ratio of the steady variance of a damped state
    driven by a constant error per step to that error squared (``core.estimation.predict``)."""
    u = fp[ce.FP_U]
    a = np.array([[fp[ce.PM_A11], fp[ce.PM_A12]], [fp[ce.PM_A21], fp[ce.PM_A22]]]) * u
    lam = np.linalg.eigvals(a).real
    slow = float(np.max(lam))
    if not slow < 0:
        return 1.0
    phi = math.exp(slow * h)
    return (1.0 + phi) / (1.0 - phi)


def plant_scenario(scenario: Scenario) -> Scenario:
    """The scenario as the plant loop runs it: the placeholder law, no estimator."""
    return dataclasses.replace(scenario, controller=OnEstimate(), estimator=None, sensors=())


_COMPILING = threading.Lock()


@functools.cache
def _run_kernel_for(types: tuple):
    import warnings

    from numba.core.errors import NumbaExperimentalFeatureWarning

    if numba.config.DISABLE_JIT:
        return ce.RUN_ESTIMATED
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
        return ce.RUN_ESTIMATED.compile(core.LAW_TYPES + core.LAW_TYPES + types)


def _run_kernel(types: tuple):
    """``core.estimation.RUN_ESTIMATED`` for these argument types (after the six law
    functions, typed as the loop's first-class function types); one compile at a time
    (runs of a batch start on several threads)."""
    with _COMPILING:
        return _run_kernel_for(types)


def _typeof(a):
    from numba.core.typing.typeof import Purpose

    return numba.typeof(a, Purpose.argument)


@dataclass
class EstimatedResult(Result):
    """A run on the estimate: :class:`Result` (the truth) plus the filter's record."""

    estimates: np.ndarray | None = None  # (k, N_REC) per control sample
    updates: np.ndarray | None = None    # (m, N_LOG)
    sensor_names: tuple = ()
    layout: dict | None = None

    @functools.cached_property
    def _columns(self) -> dict[str, np.ndarray]:
        cols = dict(super()._columns)
        sc = self.scenario
        hold = sc.settings.hold_every
        rec = self.estimates
        if rec is None or len(rec) == 0 or len(self.t) == 0:
            return cols
        steps = np.rint(self.t / sc.settings.dt).astype(np.int64)
        k = np.minimum(steps // hold, len(rec) - 1)  # the estimate held since the sample
        for i, (state, stem, unit, factor) in enumerate(ms.ESTIMATE_COLUMNS):
            if state not in self.layout:
                continue
            cols[f"{stem}{unit}"] = rec[k, ce.REC_EST + i] * factor
            cols[f"{stem}_std{unit}"] = rec[k, ce.REC_STD + i] * factor
        cols["nees"] = rec[k, ce.REC_NEES]
        return cols

    def updates_table(self) -> dict[str, np.ndarray]:
        """updates.csv: one row per measurement offered to the filter."""
        u = self.updates if self.updates is not None else np.zeros((0, ce.N_LOG))
        names = np.array(self.sensor_names + ("",), dtype=object)
        return {"t_T": u[:, 0], "sensor": names[u[:, 1].astype(int)] if len(u) else
                np.array([], dtype=object), "nis": u[:, 2],
                "dof": u[:, 3].astype(np.int64), "accepted": u[:, 4].astype(np.int64)}


def estimate_metrics(f: ce.Filter, lay: dict, sensors) -> dict:
    """est_rms_error_* of each estimated state (over the control samples), anees (the
    time-averaged NEES divided by the state dimension: 1 for a consistent filter), the
    updates accepted and rejected per sensor, DVL dropouts, fix outliers drawn."""
    k = int(f.counters[ce.K_REC])
    rec = f.rec[:k]
    out = {}
    for i, (state, stem, unit, factor) in enumerate(ms.ESTIMATE_COLUMNS):
        if state not in lay:
            continue
        e = rec[:, ce.REC_EST + i] - rec[:, ce.REC_TRUE + i]
        if state == "psi":
            e = (e + math.pi) % (2 * math.pi) - math.pi
        name = f"est_rms_error_{stem[:-4]}{unit}"
        out[name] = float(np.sqrt(np.mean(e ** 2)) * factor) if k else None
    n = lay["n_est"]
    nees = rec[:, ce.REC_NEES]
    out["anees"] = float(np.mean(nees) / n) if k else None
    out["nees_mean"] = float(np.mean(nees)) if k else None
    out["estimated_states"] = n
    log = f.log[:int(f.counters[ce.K_LOG])]
    for j, s in enumerate(sensors):
        rows = log[log[:, 1] == j]
        out[f"{s.kind}_updates"] = int(np.sum(rows[:, 4] == 1))
        out[f"{s.kind}_rejected"] = int(np.sum(rows[:, 4] == 0))
        if len(rows):
            out[f"{s.kind}_nis_mean"] = float(np.mean(rows[:, 2]))
    out["dvl_dropouts"] = int(f.counters[ce.K_DROP])
    out["fix_outliers"] = int(f.counters[ce.K_OUTLIER])
    return out


class EstimatedSimulation:
    """One run of a law on the estimate, stepped a number of control samples at a time."""

    def __init__(self, scenario: Scenario, run_id: int = 0, law: Callable | None = None,
                 save_every: int | None = None):
        check_estimated(scenario)
        self.scenario = scenario
        self.run_id = int(run_id)
        self.law = law
        self.plant = Simulation(plant_scenario(scenario), run_id, save_every)
        self.filter = make_filter(scenario, run_id)
        self.layout = ms.state_layout(scenario.estimator, scenario.sensors)
        self.hold = scenario.settings.hold_every
        self.k = 0
        self._ext = np.zeros(2)
        self._cp = scenario.controller.packed_params()

    @property
    def done(self) -> bool:
        return self.plant.done

    def advance(self, n_samples: int) -> None:
        """Continue by ``n_samples`` control samples (fewer at the run's end)."""
        if self.law is not None:
            return self._advance_python(n_samples)
        p = self.plant
        args = (p._inputs, p._cfg, p._state, p._out, p._scratch, self.filter, self._cp,
                np.int64(self.k), np.int64(n_samples), np.int64(self.hold), self._ext,
                core.NO_TABLE)
        run = _run_kernel(tuple(_typeof(a) for a in args))
        law = compiled_law(type(self.scenario.controller))
        placeholder = compiled_law(OnEstimate)
        self.k = int(run(*law, *placeholder, *args))

    def _advance_python(self, n_samples: int) -> None:
        from auvtrack.control.python_law import Actuators, ReferenceView
        from auvtrack.engine.python_loop import _command

        p, f, sc = self.plant, self.filter, self.scenario
        inp, cfg, st = p._inputs, p._cfg, p._state
        h = self.hold * cfg.dt
        rudders = sc.rudders
        for _ in range(n_samples):
            if p.done:
                return
            interrupt.check()
            step = p.step
            t = step * cfg.dt
            ce.estimator_sample(f, self.k, t, h, inp.act[core.ACT_CURRENT:],
                                st.wx[core.W_STATE, :5], st.current, cfg.seed, inp.run_id,
                                step, cfg.dt)
            ref = sc.reference.evaluate(t)[0]
            m = Measurement(t, *map(float, f.meas))
            now = ReferenceSample(t, *map(float, ref))
            lim = rudders.limit_deg
            x = st.wx[core.W_STATE]
            act = (Actuators(float(x[5]), float(x[6]), lim, rudders.rate_limit_deg_per_T)
                   if rudders.rate_limit_deg_per_T > 0 else
                   Actuators(*(min(lim, max(-lim, c)) for c in f.cmd), lim,
                             rudders.rate_limit_deg_per_T))
            cmd = _command(self.law(t, m, ReferenceView(now, sc.reference), act), t)
            ce.hold_command(f, cmd[0], cmd[1])
            if self.k < f.law_rec.shape[0] and f.law_z.size:
                f.law_rec[self.k] = f.law_z
            self.k += 1
            p.advance(self.hold, hold_command_deg=cmd)

    def run(self, progress: Callable[[int, int], None] | None = None) -> EstimatedResult:
        sizer = PieceSizer(self.hold)
        while not self.done:
            sizer.timed(self.advance, sizer.steps)
            if progress is not None:
                progress(self.plant.step, self.plant.n_steps)
        return self.result()

    def result(self) -> EstimatedResult:
        res = self.plant.result()
        f, sc = self.filter, self.scenario
        k = int(f.counters[ce.K_REC])
        metrics = dict(res.metrics)
        metrics.update(estimate_metrics(f, self.layout, sc.sensors))
        metrics["control_period_T"] = sc.settings.control_period
        metrics["estimator"] = sc.estimator.kind
        steps = np.rint(res.t / sc.settings.dt).astype(np.int64)
        ks = np.minimum(steps // self.hold, max(k - 1, 0))
        law_states = (f.law_rec[ks] if f.law_rec.shape[1] and k else
                      np.zeros((len(res.t), len(sc.controller.state_names))))
        return EstimatedResult(
            scenario=sc, t=res.t, states=res.states, references=res.references,
            rudders=res.rudders, controller_states=law_states, metrics=metrics,
            plant_states=res.plant_states, estimates=f.rec[:k].copy(),
            updates=f.log[:int(f.counters[ce.K_LOG])].copy(),
            sensor_names=tuple(s.kind for s in sc.sensors), layout=self.layout)


def simulate_estimated(scenario: Scenario, run_id: int = 0,
                       progress: Callable[[int, int], None] | None = None,
                       law: Callable | None = None) -> EstimatedResult:
    """Run ``scenario`` (with ``[estimator]``) with its law, or the plain-Python ``law``
    (``auvtrack.control.python_law``'s contract) in its place, on the filter's estimate."""
    return EstimatedSimulation(scenario, run_id, law).run(progress)


def dead_reckoning(scenario: Scenario) -> Scenario:
    """The scenario with its filter as dead reckoning (the position fixes left out)."""
    return dataclasses.replace(scenario, name=f"{scenario.name} (dead reckoning)",
                               estimator=dataclasses.replace(scenario.estimator,
                                                             kind="dead_reckoning"))


def simulate_batch_estimated(scenarios, save_every: int | None = 0,
                             workers: int | None = None, run_ids=None, progress=None,
                             loop: str = "auto"):
    """``engine.batch.simulate_batch`` when some scenarios have an ``[estimator]``: those
    fly on their filter's estimate, one :class:`EstimatedSimulation` per run on ``workers``
    threads (the compiled kernels release the GIL), the others in the batch engine. Each
    run's metrics equal ``simulate(scenario, run_id)``'s (the estimate's metrics included);
    ``BatchResult.result(i)`` of a run on the estimate is its :class:`EstimatedResult`
    (when series are saved)."""
    from concurrent.futures import ThreadPoolExecutor

    from auvtrack.engine.batch import BatchResult, BatchSimulation, thread_count

    scenarios = list(scenarios)
    n = len(scenarios)
    ids = np.zeros(n, np.int64) if run_ids is None else np.asarray(run_ids, np.int64)
    if ids.shape != (n,):
        raise ValueError(f"run_ids needs {n} entries, got {ids.shape}")
    threads = thread_count(workers)
    est = [i for i, sc in enumerate(scenarios) if sc.estimator is not None]
    rest = [i for i in range(n) if scenarios[i].estimator is None]
    for i in est:
        check_estimated(scenarios[i])
    status = np.zeros(n, np.int64)
    t_end = np.zeros(n)
    acc = np.zeros((n, core.N_METRICS))
    metrics: list = [None] * n
    saved: list = [None] * n
    if rest:
        b = BatchSimulation([scenarios[i] for i in rest], save_every, workers, ids[rest],
                            loop).run()
        for j, i in enumerate(rest):
            status[i], t_end[i], acc[i] = b.status[j], b.t_end_T[j], b.accumulators[j]
            metrics[i], saved[i] = b.metrics[j], b._saved[j]
    done = [len(rest)]

    def one(i):
        sim = EstimatedSimulation(scenarios[i], int(ids[i]), save_every=save_every)
        return i, sim, sim.run()

    def keep(i, sim, res):
        st = sim.plant._state
        status[i] = int(st.counters[core.C_STATUS])
        t_end[i] = sim.plant.t_T
        acc[i] = st.metrics
        metrics[i] = res.metrics
        saved[i] = res if len(res.t) else None
        done[0] += 1
        if progress is not None:
            progress(done[0], n)

    if est:
        keep(*one(est[0]))  # compiles (or loads) the kernel once, on this thread
    with ThreadPoolExecutor(max_workers=threads) as pool:
        for i, sim, res in pool.map(one, est[1:]):
            keep(i, sim, res)
    return BatchResult(tuple(scenarios), status, t_end, acc, tuple(metrics), tuple(saved))
