"""One entry point: ``simulate(scenario)``; ``simulate_batch(scenarios)``
(:mod:`auvtrack.engine.batch`) runs many.

A :class:`Scenario` gathers the orthogonal pieces: what is simulated (vehicle, controller,
reference, disturbances, variations, noise, rudders, initial state) and how (``Settings``:
step, horizon, what is saved). The integrator is the compiled RK4 of ``core.sim``, driven
step by step through :class:`Simulation` (``simulate`` is a loop of its ``advance`` pieces,
each a fraction of a second of work, so Ctrl-C stops it and progress can be shown).
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np

from auvtrack.engine import interrupt
from auvtrack.model.actuators import Rudders
from auvtrack.schema import check, positive
from auvtrack.control.laws import ComputedTorque, Controller
from auvtrack.model.currents import Current
from auvtrack.core import currents as core_currents
from auvtrack.core import guidance as core_guidance
from auvtrack.core import sim as core
from auvtrack.control.contract import compiled_law
from auvtrack.engine.loops import choose
from auvtrack.model.disturbances import ParameterVariation, SensorNoise, StepDisturbance, variation_table
from auvtrack.model.references import Reference, SumOfSines
from auvtrack.model.sensors import DVL, Compass, Estimator, Gyro, PositionFix
from auvtrack.model.vehicle import Vehicle

STATE_COLUMNS = ("x_L", "y_L", "psi_deg", "v_U", "r_deg_per_T", "delta_s_servo_deg",
                 "delta_b_servo_deg")
REFERENCE_COLUMNS = ("y_d_L", "ydot_d_U", "yddot_d_U_per_T", "psi_d_deg", "psidot_d_deg_per_T",
                     "psiddot_d_deg_per_T2")
RUDDER_COLUMNS = ("delta_s_cmd_deg", "delta_b_cmd_deg", "delta_s_deg", "delta_b_deg")
# Internal to user units, per saved column (x, y, ψ, v, r, servo δs, servo δb) and reference.
_STATE_SCALE = np.array([1, 1, 180 / math.pi, 1, 180 / math.pi, 1, 1])
_REF_SCALE = np.array([1, 1, 1, 180 / math.pi, 180 / math.pi, 180 / math.pi])
MAX_STEPS = 10**10  # a run's steps (about an hour of compute at 300 ns/step)
MAX_SAVED = 10**7   # saved samples of one run (about 1.4 GB of series)


@dataclass(frozen=True)
class Initial:
    """Initial state; the seed's is [y0, ψ0] = [0, 30°] at rest."""

    x: float = 0.0
    y: float = 0.0
    psi_deg: float = 30.0
    v: float = 0.0
    r_deg_per_T: float = 0.0

    def __post_init__(self):
        check(abs(math.cos(math.radians(self.psi_deg))) >= core.COS_PSI_MIN,
              f"psi_deg = {self.psi_deg:g} is at the laws' cos(psi) = 0 singularity")

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, math.radians(self.psi_deg), self.v,
                         math.radians(self.r_deg_per_T)])


@dataclass(frozen=True)
class Settings:
    """How to integrate: step ``dt`` and horizon ``t_final`` (T), save every ``save_every``
    steps, control held over ``control_period`` (0: evaluated in every RK4 stage), the
    divergence bounds, and the tail window (last ``tail_fraction`` of the run) for metrics."""

    dt: float = 1e-3
    t_final: float = 20.0
    save_every: int = 10
    control_period: float = 0.0
    max_error_y: float = 50.0
    max_error_psi_deg: float = 360.0
    max_rudder_deg: float = 1e6
    tail_fraction: float = 0.25
    units: Literal["normalized", "si"] = "normalized"  # of the scenario file and outputs

    def __post_init__(self):
        positive("dt", self.dt)
        positive("t_final", self.t_final)
        check(self.save_every >= 0, "save_every must be >= 0 (0: save nothing)")
        steps = self.t_final / self.dt  # may overflow to inf: checked before it is rounded
        check(steps <= MAX_STEPS, f"t_final/dt = {steps:.3g} steps; at most "
              f"{MAX_STEPS:.0e} (a larger dt or a shorter run)")
        check(abs(self.n_steps * self.dt - self.t_final) <= 1e-9 * self.t_final,
              f"t_final = {self.t_final} is not a whole number of steps dt = {self.dt}")
        check(self.control_period >= 0, "control_period must be >= 0")
        if self.control_period > 0:
            h = self.control_period / self.dt
            check(h <= MAX_STEPS and abs(h - round(h)) < 1e-9 and round(h) >= 1,
                  "control_period must be a whole number of steps dt")
        positive("max_error_y", self.max_error_y)
        positive("max_error_psi_deg", self.max_error_psi_deg)
        positive("max_rudder_deg", self.max_rudder_deg)
        check(0 < self.tail_fraction <= 1, "tail_fraction must be in (0, 1]")
        check(self.n_saved <= MAX_SAVED, f"saving every {self.save_every} steps keeps "
              f"{self.n_saved:.3g} samples; at most {MAX_SAVED:.0e} (raise save_every)")

    @property
    def t_tail(self) -> float:
        """Start of the tail window of the metrics (T)."""
        return self.t_final * (1.0 - self.tail_fraction)

    @property
    def n_steps(self) -> int:
        return int(round(self.t_final / self.dt))

    @property
    def hold_every(self) -> int:
        return int(round(self.control_period / self.dt)) if self.control_period > 0 else 0

    @property
    def n_saved(self) -> int:
        return self.n_steps // self.save_every + 1 if self.save_every else 0

    def limits(self) -> np.ndarray:
        return np.array([self.max_error_y, math.radians(self.max_error_psi_deg),
                         self.max_rudder_deg])


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs. Frozen: derive variants with ``dataclasses.replace``."""

    name: str = "custom"
    description: str = ""
    vehicle: Vehicle = field(default_factory=Vehicle)
    controller: Controller = field(default_factory=ComputedTorque)
    reference: Reference = field(default_factory=lambda: SumOfSines.seed(2.0, 1.0, 2.0, "cos"))
    initial: Initial = field(default_factory=Initial)
    rudders: Rudders = field(default_factory=Rudders)
    disturbances: tuple[StepDisturbance, ...] = ()
    variations: tuple[ParameterVariation, ...] = ()
    noise: SensorNoise = field(default_factory=SensorNoise)
    settings: Settings = field(default_factory=Settings)
    current: Current = field(default_factory=Current)
    estimator: Estimator | None = None  # a navigation filter: the law flies on its estimate
    sensors: tuple[Compass | Gyro | DVL | PositionFix, ...] = ()  # what the filter fuses

    def __post_init__(self):
        if getattr(self.controller, "needs_two_rudders", True):
            self.vehicle.check_two_rudders(getattr(self.controller, "kind", "controller"))

    def kernel_inputs(self, run_id: int = 0) -> KernelInputs:
        c = self.vehicle.coefficients
        x0 = self.initial.as_array()
        ydot0 = c.u * math.sin(x0[2]) + x0[3] * math.cos(x0[2]) + self.current.velocity_U()[1]
        rows = [r for d in self.disturbances for r in d.rows(c)]
        xi, w = self.vehicle.drag.quadrature()
        sines, offset, breaks, coefs, npieces = self.reference.pack()
        cs0 = self.controller.initial_state(x0[1], ydot0, x0[2], x0[4])
        gp, path = np.zeros(0), np.zeros((0, core_guidance.N_SEG))
        if self.reference.is_path:  # a path: guidance state after the law's
            gp, path, g0 = self.reference.guidance_inputs(self, cs0.size)
            cs0 = np.concatenate([cs0, g0])
        return KernelInputs(
            cp=self.controller.packed_params(), cs0=cs0,
            coeff=c.as_array(), var=variation_table(self.variations), drag_xi=xi, drag_w=w,
            dist=np.array(rows, dtype=float).reshape(-1, 4),
            act=np.concatenate([self.rudders.pack(), self.current.pack()]),
            sines=sines, offset=offset, breaks=breaks, coefs=coefs,
            npieces=np.asarray(npieces, dtype=np.int64), x0=x0, noise_std=self.noise.std(),
            run_id=int(run_id), limits=self.settings.limits(), gp=gp, path=path)

    def kernels(self):
        """The law's functions as the loop calls them (``auvtrack.control.contract``
        ``compiled_law``: command, state_rate, post_step on the loop's arrays)."""
        return compiled_law(type(self.controller))

    def loop_key(self) -> tuple:
        """What decides the compiled loop and its arguments' layout: the law's class and
        whether a guidance stage runs (a path)."""
        return type(self.controller), self.reference.is_path

    def step_settings(self, save_every: int | None = None) -> core.StepSettings:
        """The integration settings the kernel takes (``save_every`` overrides the scenario's)."""
        s = self.settings
        se = s.save_every if save_every is None else int(save_every)
        return core.StepSettings(dt=float(s.dt), n_steps=int(s.n_steps),
                                 hold_every=int(s.hold_every), save_every=se,
                                 seed=int(self.noise.seed), t_tail=float(s.t_tail))


KernelInputs = core.RunInputs  # per-run arrays of the kernel (a named tuple)


def verdict_reason(status: int, t_fail: float, settings: Settings) -> str:
    return {
        core.STATUS_OK: f"completed to t = {t_fail:g} T",
        core.STATUS_DIVERGED: (f"tracking error exceeded |y~| > {settings.max_error_y:g} L or "
                               f"|psi~| > {settings.max_error_psi_deg:g} deg at t = {t_fail:.4g} T"),
        core.STATUS_SINGULAR: (f"heading reached the laws' singularity cos(psi) = 0 "
                               f"(|cos psi| < {core.COS_PSI_MIN:g}) at t = {t_fail:.4g} T"),
        core.STATUS_NONFINITE: f"a state or rudder command became non-finite at t = {t_fail:.4g} T",
        core.STATUS_RUDDER: (f"rudder command exceeded {settings.max_rudder_deg:g} deg "
                             f"at t = {t_fail:.4g} T"),
    }[status]


def metrics_from(acc: np.ndarray, status: int, t_fail: float, settings: Settings,
                 finished: bool = True, reference: Reference | None = None) -> dict:
    """Named metrics (units in the names) from the kernel's accumulator; a quantity with no
    sample (a run failing at t = 0, or ending before the tail window) is None. A run still
    under way (``finished`` False, ``t_fail`` its current time) has the verdict "running".
    The path metrics (``PATH_METRICS``) are None unless ``reference`` is a path; for a path,
    the y errors are the cross-track error and the heading errors are ψ - ψ_d."""
    deg = 180.0 / math.pi
    n, tn = acc[core.M_N], acc[core.M_TN]

    def rms(k, count, scale=1.0):
        return math.sqrt(acc[k] / count) * scale if count else None

    def val(k, count, scale=1.0):
        return float(acc[k]) * scale if count else None

    extremes = [abs(acc[k]) for k in (core.M_MIN_CS, core.M_MAX_CS, core.M_MIN_CB, core.M_MAX_CB)]
    running = not finished and status == core.STATUS_OK
    return {
        "verdict": "running" if running else core.STATUS_NAMES[status],
        "reason": (f"running: at t = {t_fail:g} of {settings.t_final:g} T" if running
                   else verdict_reason(status, t_fail, settings)),
        "t_end_T": float(t_fail),
        "rms_error_y_L": rms(core.M_SSE_Y, n),
        "rms_error_psi_deg": rms(core.M_SSE_PSI, n, deg),
        "max_error_y_L": val(core.M_MAX_EY, n),
        "max_error_psi_deg": val(core.M_MAX_EPSI, n, deg),
        "tail_rms_error_y_L": rms(core.M_TSSE_Y, tn),
        "tail_rms_error_psi_deg": rms(core.M_TSSE_PSI, tn, deg),
        "tail_max_error_y_L": val(core.M_TMAX_EY, tn),
        "tail_max_error_psi_deg": val(core.M_TMAX_EPSI, tn, deg),
        "delta_s_cmd_min_deg": val(core.M_MIN_CS, n),
        "delta_s_cmd_max_deg": val(core.M_MAX_CS, n),
        "delta_b_cmd_min_deg": val(core.M_MIN_CB, n),
        "delta_b_cmd_max_deg": val(core.M_MAX_CB, n),
        "delta_s_min_deg": val(core.M_MIN_AS, n),
        "delta_s_max_deg": val(core.M_MAX_AS, n),
        "delta_b_min_deg": val(core.M_MIN_AB, n),
        "delta_b_max_deg": val(core.M_MAX_AB, n),
        "max_abs_rudder_cmd_deg": float(max(extremes)) if n else None,
        "saturated_fraction": float(acc[core.M_NSAT] / n) if n else None,
        "samples": int(n),
        **path_metrics(acc, reference),
    }


def metric_table(acc: np.ndarray, status: np.ndarray, t_end: np.ndarray, settings: Settings,
                 reference: Reference | None = None) -> dict[str, np.ndarray]:
    """:func:`metrics_from` of many finished runs at once, without a dict per run: each
    numeric metric as one float array over the runs (NaN where ``metrics_from`` gives None),
    the same numbers bit for bit. ``acc``: (n, N_METRICS); ``status``, ``t_end``: (n,)."""
    acc = np.asarray(acc, dtype=float)
    if reference is not None and reference.is_path:  # a path: its geometry, run by run
        rows = [metrics_from(a, int(s), float(t), settings, reference=reference)
                for a, s, t in zip(acc, status, t_end)]
        names = [k for k in metrics_from(np.zeros(core.N_METRICS), 0, 1.0, settings,
                                         reference=reference) if k not in ("verdict", "reason")]
        return {k: np.array([np.nan if m[k] is None else float(m[k]) for m in rows],
                            dtype=float).reshape(-1) for k in names}
    deg = 180.0 / math.pi
    n, tn = acc[:, core.M_N], acc[:, core.M_TN]
    has, has_tail = n != 0, tn != 0  # as metrics_from's truth test of the counts

    def rms(k, count, where, scale=1.0):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(where, np.sqrt(acc[:, k] / count) * scale, np.nan)

    def val(k, where, scale=1.0):
        return np.where(where, acc[:, k] * scale, np.nan)

    biggest = np.abs(acc[:, core.M_MIN_CS])  # Python's max: the first of equal values
    for k in (core.M_MAX_CS, core.M_MIN_CB, core.M_MAX_CB):
        e = np.abs(acc[:, k])
        biggest = np.where(e > biggest, e, biggest)
    with np.errstate(divide="ignore", invalid="ignore"):
        saturated = np.where(has, acc[:, core.M_NSAT] / n, np.nan)
    out = {
        "t_end_T": np.asarray(t_end, dtype=float).copy(),
        "rms_error_y_L": rms(core.M_SSE_Y, n, has),
        "rms_error_psi_deg": rms(core.M_SSE_PSI, n, has, deg),
        "max_error_y_L": val(core.M_MAX_EY, has),
        "max_error_psi_deg": val(core.M_MAX_EPSI, has, deg),
        "tail_rms_error_y_L": rms(core.M_TSSE_Y, tn, has_tail),
        "tail_rms_error_psi_deg": rms(core.M_TSSE_PSI, tn, has_tail, deg),
        "tail_max_error_y_L": val(core.M_TMAX_EY, has_tail),
        "tail_max_error_psi_deg": val(core.M_TMAX_EPSI, has_tail, deg),
        "delta_s_cmd_min_deg": val(core.M_MIN_CS, has),
        "delta_s_cmd_max_deg": val(core.M_MAX_CS, has),
        "delta_b_cmd_min_deg": val(core.M_MIN_CB, has),
        "delta_b_cmd_max_deg": val(core.M_MAX_CB, has),
        "delta_s_min_deg": val(core.M_MIN_AS, has),
        "delta_s_max_deg": val(core.M_MAX_AS, has),
        "delta_b_min_deg": val(core.M_MIN_AB, has),
        "delta_b_max_deg": val(core.M_MAX_AB, has),
        "max_abs_rudder_cmd_deg": np.where(has, biggest, np.nan),
        "saturated_fraction": saturated,
        "samples": np.trunc(n),
    }
    out.update({k: np.full(n.shape, np.nan) for k in PATH_METRICS})
    return out


PATH_METRICS = ("rms_cross_track_error_L", "max_cross_track_error_L",
                "tail_rms_cross_track_error_L", "tail_max_cross_track_error_L",
                "along_track_progress_L", "path_length_L", "path_completed_fraction",
                "time_to_finish_T", "waypoints_reached", "waypoints_total")


def path_metrics(acc: np.ndarray, reference) -> dict:
    """Cross-track error (L), progress along the path: the furthest arc length reached (L),
    the first time it reached the path's end (T), the waypoints passed (an interior one at the
    middle of its fillet), from the accumulator; every entry None for a time reference."""
    out = dict.fromkeys(PATH_METRICS)
    n, tn = acc[core.M_N], acc[core.M_TN]
    if reference is None or not reference.is_path or not n:
        return out
    length = reference.length
    reached = max(0.0, float(acc[core.M_MAX_PROGRESS])) * length
    out.update({
        "rms_cross_track_error_L": math.sqrt(acc[core.M_SSE_Y] / n),
        "max_cross_track_error_L": float(acc[core.M_MAX_EY]),
        "tail_rms_cross_track_error_L": math.sqrt(acc[core.M_TSSE_Y] / tn) if tn else None,
        "tail_max_cross_track_error_L": float(acc[core.M_TMAX_EY]) if tn else None,
        "along_track_progress_L": min(reached, length),
        "path_length_L": length,
        "path_completed_fraction": min(1.0, reached / length),
        "time_to_finish_T": float(acc[core.M_T_FINISH]) if acc[core.M_T_FINISH] >= 0 else None,
        "waypoints_reached": int(np.count_nonzero(
            reference.waypoint_arclengths <= reached * (1 + 1e-12) + 1e-12)),
        "waypoints_total": int(reference.waypoint_arclengths.size),
    })
    return out


@dataclass
class Result:
    """A run: saved time series (user units), controller states, metrics and verdict."""

    scenario: Scenario
    t: np.ndarray
    states: np.ndarray       # (n, 7) in STATE_COLUMNS units
    references: np.ndarray   # (n, 6) in REFERENCE_COLUMNS units
    rudders: np.ndarray      # (n, 4) RUDDER_COLUMNS, deg
    controller_states: np.ndarray  # (n, k), controller.state_names
    metrics: dict
    plant_states: np.ndarray | None = None  # (n, 7) as integrated: the equations' units

    def __post_init__(self):
        if self.plant_states is None:
            self.plant_states = self.states / _STATE_SCALE

    @property
    def verdict(self) -> str:
        return self.metrics["verdict"]

    @property
    def equation_states(self) -> np.ndarray:
        """(n, 5 + k): x, y (L), ψ (rad), v (U), r (rad/T) exactly as the kernel integrated
        them, then the controller states: the units of the seed's equations."""
        return np.hstack([self.plant_states[:, :5], self.controller_states])

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    def column(self, name: str) -> np.ndarray:
        return self._columns[name]

    def table(self) -> dict[str, np.ndarray]:
        """Every saved column by name (a new dict; the arrays are shared)."""
        return dict(self._columns)

    @functools.cached_property
    def _columns(self) -> dict[str, np.ndarray]:
        cols = {"t_T": self.t}
        cols.update(zip(STATE_COLUMNS, self.states.T))
        if self.scenario.rudders.rate_limit_deg_per_T == 0:  # no servo states: not shown
            del cols["delta_s_servo_deg"], cols["delta_b_servo_deg"]
        cols.update(zip(REFERENCE_COLUMNS, self.references.T))
        cols["error_y_L"] = self.states[:, 1] - self.references[:, 0]
        cols["error_psi_deg"] = self.states[:, 2] - self.references[:, 3]
        cols.update(zip(RUDDER_COLUMNS, self.rudders.T))
        cols.update(zip(self.scenario.controller.state_names, self.controller_states.T))
        if self.scenario.reference.is_path:  # a path: its frame's signals
            cols.update(self.scenario.reference.result_columns(self, cols))
        return cols


def allocate_outputs(n_runs: int, n_saved: int, n_cs: int) -> core.Outputs:
    """Saved-series arrays of ``n_runs`` runs (leading run axis)."""
    return core.Outputs(np.zeros((n_runs, n_saved)), np.zeros((n_runs, n_saved, core.N_FIXED)),
                        np.zeros((n_runs, n_saved, core.N_SAVED_EXTRA)),
                        np.zeros((n_runs, n_saved, n_cs)))


def allocate_states(n_runs: int, n_cs: int) -> core.RunState:
    """Run-state arrays of ``n_runs`` runs (leading run axis), to be set by ``init_state``."""
    return core.RunState(np.zeros((n_runs, core.N_WORK, core.N_FIXED)),
                         np.zeros((n_runs, core.N_WORK, n_cs)), np.zeros((n_runs, core.N_MEAS)),
                         np.zeros((n_runs, 2)), np.zeros((n_runs, core.N_METRICS)),
                         np.zeros((n_runs, core.N_COUNTERS), np.int64), np.zeros((n_runs, 1)),
                         np.zeros((n_runs, core_currents.N_CURRENT_STATE)))


def row(bundle, r: int):
    """Run ``r`` of a stacked bundle (views)."""
    return type(bundle)(*(a[r] for a in bundle))


def result_from(sc: Scenario, out: core.Outputs, st: core.RunState) -> Result:
    """The :class:`Result` of one run (unstacked ``out``, ``st``) as far as it got."""
    k = int(st.counters[core.C_SAVED])
    status = int(st.counters[core.C_STATUS])
    finished = bool(st.counters[core.C_DONE])
    t_end = float(st.t_end[0]) if finished else float(st.counters[core.C_STEP] * sc.settings.dt)
    extra = out.extra[:k]
    x = out.x[:k].copy()
    return Result(
        scenario=sc, t=out.t[:k].copy(), states=x * _STATE_SCALE,
        references=extra[:, :core.N_REF] * _REF_SCALE, rudders=extra[:, core.N_REF:].copy(),
        controller_states=out.cs[:k].copy(),
        metrics=metrics_from(st.metrics, status, t_end, sc.settings, finished, sc.reference),
        plant_states=x)


# A compiled call does at most about this much work (s), so that Ctrl-C (KeyboardInterrupt,
# raised between calls) stops a run within about a second and progress can be reported.
PIECE_SECONDS = 0.25
FIRST_PIECE_STEPS = 20_000  # steps of the first call (~5 ms), before its speed is known


class PieceSizer:
    """Steps for the next compiled call: grows from FIRST_PIECE_STEPS to what takes about
    PIECE_SECONDS at the speed measured so far (at most 8x per call, so a slow start, such as
    a first call that compiles, does not make one call too long)."""

    def __init__(self, work_per_step: float = 1.0):
        self.work = max(work_per_step, 1.0)  # e.g. runs advanced together
        self.steps = max(1, int(FIRST_PIECE_STEPS / self.work))

    def timed(self, fn, steps: int):
        interrupt.check()
        t0 = time.perf_counter()
        out = fn(steps)
        elapsed = time.perf_counter() - t0
        if elapsed > 0:
            target = steps * PIECE_SECONDS / elapsed
            self.steps = int(max(1, min(8 * steps, target)))
        return out


class Simulation:
    """One run, stepped: the compiled RK4 loop continued ``advance(n)`` steps at a time.

    The object owns the run's inputs (packed once), its plant and controller state and its
    saved series; each ``advance`` passes them in and out of the compiled loop, so any
    sequence of pieces gives exactly (bit for bit) the result of one piece.
    ``save_every`` overrides the scenario's (0: save nothing). ``loop``: "generic" (the loop
    every law runs in, compiled once per machine) or "inlined" (specialised on this law,
    compiled in each process; ``auvtrack.engine.loops``), the same numbers.
    """

    def __init__(self, scenario: Scenario, run_id: int = 0, save_every: int | None = None,
                 loop: str = "generic"):
        refuse_estimator(scenario, "this loop")  # it would fly the law on the true state
        self.scenario = scenario
        self._loop = choose(type(scenario.controller), "generic" if loop == "auto" else loop, 0)
        self._inputs = scenario.kernel_inputs(run_id)
        self._cfg = scenario.step_settings(save_every)
        se = self._cfg.save_every
        n_saved = self._cfg.n_steps // se + 1 if se else 0
        n_cs = self._inputs.cs0.size
        self._out = row(allocate_outputs(1, n_saved, n_cs), 0)
        self._state = row(allocate_states(1, n_cs), 0)
        self._no_hold = np.zeros(2)
        self._scratch = np.empty(core.N_SCRATCH)
        self._entry = None
        self.reset()

    def reset(self) -> None:
        """Start the run afresh at t = 0 (inputs kept)."""
        core.init_state(self._inputs, self._state)

    @property
    def step(self) -> int:
        """Steps taken (the next sample is at t = step·dt)."""
        return int(self._state.counters[core.C_STEP])

    @property
    def n_steps(self) -> int:
        return self._cfg.n_steps

    @property
    def t_T(self) -> float:
        """Current time (T); after a failure, the time it happened."""
        if self.done:
            return float(self._state.t_end[0])
        return self.step * self._cfg.dt

    @property
    def done(self) -> bool:
        """The run reached t_final or failed (further ``advance`` calls do nothing)."""
        return bool(self._state.counters[core.C_DONE])

    @property
    def verdict(self) -> str:
        """"running", or the final verdict ("stable", "diverged", "singular", ...)."""
        if not self.done:
            return "running"
        return core.STATUS_NAMES[int(self._state.counters[core.C_STATUS])]

    def advance(self, n_steps: int, hold_command_deg=None) -> int:
        """Continue the compiled loop by ``n_steps`` steps (fewer if the run ends or fails);
        returns the steps taken. With ``hold_command_deg`` = (stern_deg, bow_deg) that
        command is applied in every stage (saturated and rate-limited by the rudders as any
        command) instead of the scenario controller's, whose state is still integrated."""
        n = int(n_steps)
        if n < 0:
            raise ValueError(f"n_steps must be >= 0, got {n_steps}")
        external = hold_command_deg is not None
        cmd = self._no_hold
        if external:
            cmd = np.asarray(hold_command_deg, dtype=float).reshape(-1)
            if cmd.shape != (2,) or not np.all(np.isfinite(cmd)):
                raise ValueError(f"hold_command_deg must be two finite angles (stern_deg, "
                                 f"bow_deg), got {hold_command_deg!r}")
        before = self.step
        args = (self._inputs, self._cfg, self._state, self._out, n, external, cmd,
                self._scratch, core.NO_TABLE, 0)
        if self._entry is None:
            self._entry = self._loop.entry("single", *args)
        run, law = self._entry
        run(*law, *args)
        return self.step - before

    def run(self, progress: Callable[[int, int], None] | None = None) -> Result:
        """Advance to the end in pieces of about PIECE_SECONDS of work; ``progress(step,
        n_steps)`` is called after each piece. Returns :meth:`result`."""
        sizer = PieceSizer()
        while not self.done:
            sizer.timed(self.advance, sizer.steps)
            if progress is not None:
                progress(self.step, self.n_steps)
        return self.result()

    def measurement(self) -> dict[str, float]:
        """What a law evaluated now would measure (sensor noise included, as the compiled
        law sees it at this step): named fields, units in the names."""
        meas = np.empty(core.N_MEAS)
        core.measurement(self._inputs, self._cfg, self._state, meas)
        deg = 180.0 / math.pi
        return {"t_T": self.step * self._cfg.dt, "x_L": float(meas[0]), "y_L": float(meas[1]),
                "psi_deg": float(meas[2]) * deg, "v_U": float(meas[3]),
                "r_deg_per_T": float(meas[4]) * deg, "ydot_U": float(meas[5])}

    @property
    def status(self) -> int:
        """``core.sim.STATUS_*`` of the run (STATUS_OK while running or after a clean end)."""
        return int(self._state.counters[core.C_STATUS])

    def snapshot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The run at its next step, in the equations' units: the measurement a law would
        see (``core.controllers`` layout, noise included), the reference there
        (``core.reference`` layout) and the true plant + actuator state
        (x, y, ψ, v, r, δs, δb). Arrays, for callers that step many times (environments).

        On a path both are what the law sees after the guidance stage: the measurement in
        the path frame (y → e, ẏ → ė, ψ → ψ_r) and the guidance's reference (e_d = 0, the
        desired heading relative to the path and its rates), as at the step's first RK4
        stage."""
        meas, ref, x = np.empty(core.N_MEAS), np.empty(core.N_REF), np.empty(core.N_FIXED)
        inp, st = self._inputs, self._state
        core.snapshot(inp, self._cfg, st, meas, ref, x)
        if inp.gp.size:  # a path: the guidance stage rewrites meas and ref
            cur = inp.act[core.ACT_CURRENT:]
            cx = cy = 0.0
            if cur.size and core_currents.current_active(cur):
                cx, cy = core_currents.current_at(cur, self._cfg.seed, inp.run_id, self.step,
                                                  self._cfg.dt, st.current.copy())
            z = st.wz[core.W_STATE]
            core_guidance.guide_path(x, meas, inp.gp, inp.path, z, ref, np.empty(z.size), cx, cy)
        return meas, ref, x

    def result(self) -> Result:
        """The :class:`Result` of everything so far (verdict "running" before the end)."""
        return result_from(self.scenario, self._out, self._state)


def refuse_estimator(scenario: Scenario, what: str) -> None:
    """ConfigError (one line) if ``scenario`` has an ``[estimator]``: ``what`` flies its law
    on the true state, which would silently ignore the navigation filter."""
    if scenario.estimator is not None:
        from auvtrack.schema import ConfigError

        raise ConfigError(f"{scenario.name}: [estimator]: {what} flies the law on the true "
                          "state, not on the filter's estimate (not supported); run the "
                          "scenario with `auvtrack run`, simulate or simulate_batch, or "
                          "remove [estimator] and [[sensors]]")


def simulate(scenario: Scenario, run_id: int = 0,
             progress: Callable[[int, int], None] | None = None) -> Result:
    """Run one scenario with the compiled RK4 kernel; ``run_id`` selects the sensor-noise
    stream (run i of a campaign draws the noise of run_id = i). ``progress(step, n_steps)``
    is called between pieces of the run (each about PIECE_SECONDS of work). The law flies
    on the true state: a scenario with an ``[estimator]`` is refused here and flown on its
    estimate by ``auvtrack.simulate`` (``auvtrack.engine.entry``)."""
    return Simulation(scenario, run_id).run(progress)
