"""§4.4's condition "derived from the desired trajectory".

The trajectory alone fixes the rudders needed to stay on it (:mod:`inverse`), hence a
steady-state saturation frequency that no gain can move. The closed loop started at the
§4 initial state needs more: the transient from x0 adds the servo terms of Eqs. (30)-(31)
while the errors decay. At t = 0 (at rest, ỹ = 0) these are
    μ(0) = ÿ_d(0) - 2λ (u sin ψ0 - ẏ_d(0)),   ν(0) = ψ̈_d(0) - λ² (ψ0 - ψ_d(0)),
so the initial command grows like λ²: for λ ≥ 2 the run's largest rudder is at t = 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvtrack.model.vehicle import Coefficients
from auvtrack.reproduce import runs
from auvtrack.reproduce.inverse import SteadyState, table2_reference, trajectory_rudders_deg
from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.seed import RUDDER_LIMIT_DEG
from auvtrack.reproduce.table2 import SEED_SETUP, run_scenario


def initial_rudders_deg(lam: float, omega: float) -> tuple[float, float]:
    """Computed-torque rudders (δs, δb) at t = 0 from §4's x0 for y_d = 2 sin ωt,
    ψ_d = cos ωt: the first command of the compiled law (one step of the run)."""
    dt = 1e-3
    res = runs.run(run_scenario(lam, omega, SEED_SETUP, dt, dt, save_every=1))
    return float(res.column("delta_s_cmd_deg")[0]), float(res.column("delta_b_cmd_deg")[0])


@dataclass(frozen=True)
class CurveOptions:
    omegas: tuple[float, ...] = tuple(np.round(np.arange(0.1, 2.0001, 0.05), 10))
    lambdas: tuple[float, ...] = (1.0, 2.0, 3.0)
    transient_T: float = 10.0   # run = this + one period of the trajectory
    dt_T: float = 0.004
    save_every: int = 5
    limit_deg: float = RUDDER_LIMIT_DEG


@dataclass(frozen=True)
class SaturationOptions:
    curve: CurveOptions = CurveOptions()
    check_omega: float = 1.2          # the on-trajectory check of the inverse dynamics
    check_horizon_T: float = 10.0
    check_dt_T: float = 0.001


@dataclass(frozen=True)
class CurvePoint:
    omega: float
    steady_max_deg: float                 # inverse dynamics, one period
    closed_loop_max_deg: dict             # λ -> max |δ| of the run from x0
    late_max_deg: dict                    # λ -> max |δ| over the run's last period
    steady_late_max_deg: float            # inverse dynamics over that same window
    peak_time_T: dict                     # λ -> when the run's max occurs


def horizon_for(omega: float, opts: CurveOptions) -> float:
    """transient + one period, rounded up to a whole number of steps."""
    t = opts.transient_T + 2 * math.pi / omega
    return math.ceil(t / opts.dt_T) * opts.dt_T


def late_window(res, period: float) -> tuple[np.ndarray, np.ndarray]:
    a = runs.max_rudder_cmd_deg(res)
    keep = res.t >= res.t[-1] - period
    return res.t[keep], a[keep]


def curve_point(omega: float, opts: CurveOptions, steady: SteadyState,
                progress: Parts = QUIET) -> CurvePoint:
    c = Coefficients()
    horizon, period = horizon_for(omega, opts), 2 * math.pi / omega
    cl, late, peak, t_late = {}, {}, {}, None
    for lam in opts.lambdas:
        res = runs.run(run_scenario(lam, omega, SEED_SETUP, horizon, opts.dt_T,
                                    save_every=opts.save_every), progress)
        cl[lam] = SEED_SETUP.measure(res.metrics)
        t_late, a_late = late_window(res, period)
        late[lam] = float(a_late.max())
        peak[lam] = float(res.t[int(np.argmax(runs.max_rudder_cmd_deg(res)))])
    ds, db = trajectory_rudders_deg(table2_reference(omega), c, t_late)
    steady_late = float(max(np.abs(ds).max(), np.abs(db).max()))
    return CurvePoint(omega, steady.max_rudder_deg(omega, c), cl, late, steady_late, peak)


def run_curve(opts: CurveOptions, progress: Parts = QUIET) -> tuple[CurvePoint, ...]:
    steady = SteadyState()
    return tuple(curve_point(w, opts, steady, progress) for w in opts.omegas)


@dataclass(frozen=True)
class OnTrajectoryCheck:
    """Closed loop started exactly on the trajectory vs the inverse-dynamics rudders."""

    lam: float
    omega: float
    max_abs_diff_deg: float
    max_rudder_deg: float


def on_trajectory_check(lam: float, omega: float, horizon_T: float, dt_T: float,
                        progress: Parts = QUIET) -> OnTrajectoryCheck:
    from dataclasses import replace

    setup = replace(SEED_SETUP, start="trajectory")
    res = runs.run(run_scenario(lam, omega, setup, horizon_T, dt_T, save_every=1), progress)
    tab = res.table()
    ds, db = trajectory_rudders_deg(table2_reference(omega), Coefficients(), res.t)
    diff = max(np.abs(tab["delta_s_cmd_deg"] - ds).max(), np.abs(tab["delta_b_cmd_deg"] - db).max())
    peak = max(np.abs(ds).max(), np.abs(db).max())
    return OnTrajectoryCheck(lam, omega, float(diff), float(peak))
