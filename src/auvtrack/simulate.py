"""One entry point: ``simulate(scenario)`` (``auvtrack.campaign.simulate_batch`` runs many).

A :class:`Scenario` gathers the orthogonal pieces: what is simulated (vehicle, controller,
reference, disturbances, variations, noise, rudders, initial state) and how (``Settings``:
step, horizon, what is saved). The integrator is the compiled RK4 of ``core.sim``.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .actuators import Rudders
from .config import check, positive
from .controllers import ComputedTorque, Controller
from .core import sim as core
from .disturbances import ParameterVariation, SensorNoise, StepDisturbance, variation_table
from .references import Reference, SumOfSines
from .vehicle import Vehicle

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

    def __post_init__(self):
        positive("dt", self.dt)
        positive("t_final", self.t_final)
        check(self.save_every >= 0, "save_every must be >= 0 (0: save nothing)")
        check(abs(self.n_steps * self.dt - self.t_final) <= 1e-9 * self.t_final,
              f"t_final = {self.t_final} is not a whole number of steps dt = {self.dt}")
        check(self.control_period >= 0, "control_period must be >= 0")
        if self.control_period > 0:
            h = self.control_period / self.dt
            check(abs(h - round(h)) < 1e-9 and round(h) >= 1,
                  "control_period must be a whole number of steps dt")
        positive("max_error_y", self.max_error_y)
        positive("max_error_psi_deg", self.max_error_psi_deg)
        positive("max_rudder_deg", self.max_rudder_deg)
        check(0 < self.tail_fraction <= 1, "tail_fraction must be in (0, 1]")
        check(self.n_steps <= MAX_STEPS, f"t_final/dt = {self.n_steps:.3g} steps; at most "
              f"{MAX_STEPS:.0e} (a larger dt or a shorter run)")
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

    def kernel_inputs(self, run_id: int = 0) -> KernelInputs:
        c = self.vehicle.coefficients
        x0 = self.initial.as_array()
        ydot0 = c.u * math.sin(x0[2]) + x0[3] * math.cos(x0[2])
        rows = [r for d in self.disturbances for r in d.rows(c)]
        xi, w = self.vehicle.drag.quadrature()
        return KernelInputs(
            cp=self.controller.params(),
            cs0=self.controller.initial_state(x0[1], ydot0, x0[2], x0[4]),
            coeff=c.as_array(), var=variation_table(self.variations), drag_xi=xi, drag_w=w,
            dist=np.array(rows, dtype=float).reshape(-1, 4), act=self.rudders.pack(),
            **dict(zip(("sines", "offset", "breaks", "coefs", "npieces"),
                       self.reference.pack())),
            x0=x0, noise_std=self.noise.std(), run_id=run_id, limits=self.settings.limits())

    def kernels(self) -> tuple:
        return (*self.controller.kernels, self.reference.kernel)


class KernelInputs(NamedTuple):
    """Per-run arrays of ``core.sim.run_one``, in its argument order."""

    cp: np.ndarray
    cs0: np.ndarray
    coeff: np.ndarray
    var: np.ndarray
    drag_xi: np.ndarray
    drag_w: np.ndarray
    dist: np.ndarray
    act: np.ndarray
    sines: np.ndarray
    offset: np.ndarray
    breaks: np.ndarray
    coefs: np.ndarray
    npieces: np.ndarray
    x0: np.ndarray
    noise_std: np.ndarray
    run_id: int
    limits: np.ndarray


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


def metrics_from(acc: np.ndarray, status: int, t_fail: float, settings: Settings) -> dict:
    """Named metrics (units in the names) from the kernel's accumulator; a quantity with no
    sample (a run failing at t = 0, or ending before the tail window) is None."""
    deg = 180.0 / math.pi
    n, tn = acc[core.M_N], acc[core.M_TN]

    def rms(k, count, scale=1.0):
        return math.sqrt(acc[k] / count) * scale if count else None

    def val(k, count, scale=1.0):
        return float(acc[k]) * scale if count else None

    extremes = [abs(acc[k]) for k in (core.M_MIN_CS, core.M_MAX_CS, core.M_MIN_CB, core.M_MAX_CB)]
    return {
        "verdict": core.STATUS_NAMES[status],
        "reason": verdict_reason(status, t_fail, settings),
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
    }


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

    @property
    def verdict(self) -> str:
        return self.metrics["verdict"]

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
        return cols


def allocate_outputs(n_runs: int, settings: Settings, n_cs: int):
    ns = settings.n_saved
    return (np.zeros((n_runs, ns)), np.zeros((n_runs, ns, core.N_FIXED)),
            np.zeros((n_runs, ns, core.N_SAVED_EXTRA)), np.zeros((n_runs, ns, n_cs)),
            np.zeros((n_runs, core.N_METRICS)))


def result_from(sc: Scenario, out_t, out_x, out_extra, out_cs, acc, status, t_fail, n_saved):
    k = int(n_saved)
    extra = out_extra[:k]
    return Result(
        scenario=sc, t=out_t[:k].copy(), states=out_x[:k] * _STATE_SCALE,
        references=extra[:, :core.N_REF] * _REF_SCALE, rudders=extra[:, core.N_REF:].copy(),
        controller_states=out_cs[:k].copy(),
        metrics=metrics_from(acc, int(status), float(t_fail), sc.settings))


def simulate(scenario: Scenario, run_id: int = 0) -> Result:
    """Run one scenario with the compiled RK4 kernel; ``run_id`` selects the sensor-noise
    stream (run i of a campaign draws the noise of run_id = i)."""
    s = scenario.settings
    k = scenario.kernel_inputs(run_id)
    out_t, out_x, out_extra, out_cs, acc = allocate_outputs(1, s, k.cs0.size)
    status, t_fail, n_saved = core.run_one(
        *scenario.kernels(), k.cp, k.cs0, k.coeff, k.var, k.drag_xi, k.drag_w, k.dist, k.act,
        k.sines, k.offset, k.breaks, k.coefs, k.npieces, k.x0, s.dt, s.n_steps, s.hold_every,
        s.save_every, k.noise_std, scenario.noise.seed, k.run_id, k.limits,
        s.t_tail, out_t[0], out_x[0], out_extra[0], out_cs[0], acc[0])
    return result_from(scenario, out_t[0], out_x[0], out_extra[0], out_cs[0], acc[0], status,
                   t_fail, n_saved)
