"""The feasibility analysis of one scenario (built on ``simulate`` and ``shaping``)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from auvtrack.model import shaping
from auvtrack.schema import ConfigError
from auvtrack.model.actuators import Rudders
from auvtrack.model.references import ShapedReference
from auvtrack.model.disturbances import SensorNoise
from auvtrack.engine.entry import simulate
from auvtrack.engine.simulate import Result, Scenario
from auvtrack.model.vehicle import Vehicle

SEED_LIMIT_DEG = 30.0          # §4.4's "conventional value" for an unlimited scenario
TRANSIENT_WINDOW_T = 5.0
SLOW_DOWN_SPEEDS = (1.0, 0.75, 0.5, 0.25)


def design_model(scenario: Scenario):
    """The controller's design coefficients (the truth vehicle's if it has none)."""
    return getattr(scenario.controller, "design", scenario.vehicle.coefficients)


def transient_scenario(scenario: Scenario, window_T: float) -> Scenario:
    """The scenario's start under its controller on the design model: no disturbances,
    variations, noise or drag, rudders unlimited, run over ``window_T`` (whole steps)."""
    s = scenario.settings
    n = max(1, int(round(min(window_T, s.t_final) / s.dt)))
    settings = dataclasses.replace(s, t_final=n * s.dt, save_every=1, max_rudder_deg=1e9)
    return dataclasses.replace(
        scenario, vehicle=Vehicle(coefficients=design_model(scenario)), disturbances=(),
        variations=(), noise=SensorNoise(), rudders=Rudders(limit_deg=math.inf),
        settings=settings)


@dataclass(frozen=True)
class Transient(shaping.Demand):
    """The closed loop's largest |δ| per rudder over the window, and the run it came from."""

    result: Result


def transient_demand(scenario: Scenario, window_T: float = TRANSIENT_WINDOW_T) -> Transient:
    """Closed-loop rudder commands from the scenario's initial state (see
    :func:`transient_scenario`), their maxima per rudder and when."""
    res = simulate(transient_scenario(scenario, window_T))
    tab = res.table()
    out = []
    for col in ("delta_s_cmd_deg", "delta_b_cmd_deg"):
        a = np.abs(tab[col])
        k = int(np.argmax(a)) if a.size else 0
        out += [float(a[k]) if a.size else math.nan, float(res.t[k]) if a.size else 0.0]
    return Transient(*out, result=res)


def slow_down(scenario: Scenario, speeds=SLOW_DOWN_SPEEDS) -> list[dict]:
    """The seed's driver slowing down, literally: the same spatial path flown at forward
    speed k·u takes 1/k times as long (the reference stretched by 1/k) with the vehicle's
    u replaced by k·u; the trajectory-only demand at each speed (deg)."""
    c = scenario.vehicle.coefficients
    t_end = scenario.settings.t_final
    rows = []
    for k in speeds:
        ref = ShapedReference(base=scenario.reference, time_scale=1.0 / k) if k != 1.0 \
            else scenario.reference
        d = shaping.demand(ref, c.replace(u=c.u * k), t_end / k)
        rows.append({"forward_speed_U": k * c.u, "trajectory_max_stern_deg": d.stern_max_deg,
                     "trajectory_max_bow_deg": d.bow_max_deg,
                     "trajectory_max_rudder_deg": d.max_deg})
    return rows


@dataclass(frozen=True)
class Feasibility:
    scenario: Scenario
    limit_deg: float
    limit_source: str
    t: np.ndarray                 # trajectory-demand samples (T)
    stern_deg: np.ndarray
    bow_deg: np.ndarray
    trajectory: shaping.Demand
    time_scale: float | None
    transient: Transient
    window_T: float
    slow_down: list

    @property
    def diagnosis(self) -> str:
        traj = self.trajectory.max_deg <= self.limit_deg
        start = self.transient.max_deg <= self.limit_deg
        if traj and start:
            return "feasible: the reference and the start are within the rudder limit"
        if traj:
            return ("the start is the problem: the reference is within the limit but the "
                    "transient from the initial state is not (shaping = \"join\")")
        scale = (f"slowing it {self.time_scale:.4g}x makes it feasible (shaping = "
                 f"\"time_scale\")" if self.time_scale else "no time stretch makes it feasible")
        return f"the reference is the problem: {scale}"

    def summary(self) -> dict:
        """JSON-ready numbers, units in the key names."""
        d, tr = self.trajectory, self.transient
        slow = self.slow_down
        return {
            "scenario": self.scenario.name,
            "rudder_limit_deg": self.limit_deg,
            "rudder_limit_source": self.limit_source,
            "window_T": self.scenario.settings.t_final,
            "trajectory_max_rudder_deg": d.max_deg,
            "trajectory_max_stern_deg": d.stern_max_deg,
            "trajectory_max_stern_t_T": d.stern_t_T,
            "trajectory_max_bow_deg": d.bow_max_deg,
            "trajectory_max_bow_t_T": d.bow_t_T,
            "trajectory_within_limit": d.max_deg <= self.limit_deg,
            "time_scale": self.time_scale,
            "transient_window_T": self.window_T,
            "transient_max_rudder_deg": tr.max_deg,
            "transient_max_stern_deg": tr.stern_max_deg,
            "transient_max_stern_t_T": tr.stern_t_T,
            "transient_max_bow_deg": tr.bow_max_deg,
            "transient_max_bow_t_T": tr.bow_t_T,
            "transient_verdict": tr.result.verdict,
            "transient_within_limit": tr.max_deg <= self.limit_deg,
            "diagnosis": self.diagnosis,
            "slow_down": slow,
            "slow_down_helps": bool(min(r["trajectory_max_rudder_deg"] for r in slow)
                                    < slow[0]["trajectory_max_rudder_deg"] * (1 - 1e-6)),
        }


def rudder_limit(scenario: Scenario, limit_deg: float | None) -> tuple[float, str]:
    if limit_deg is not None:
        return limit_deg, "given"
    if math.isfinite(scenario.rudders.limit_deg):
        return scenario.rudders.limit_deg, "scenario"
    return SEED_LIMIT_DEG, "seed §4.4 (the scenario's rudders are unlimited)"


def analyse(scenario: Scenario, limit_deg: float | None = None,
            window_T: float = TRANSIENT_WINDOW_T) -> Feasibility:
    """Trajectory demand over the run [0, t_final], time_scale, transient over
    ``window_T`` from the initial state, and the slow-down check."""
    limit, source = rudder_limit(scenario, limit_deg)
    c = scenario.vehicle.coefficients
    t_end = scenario.settings.t_final
    packed = scenario.reference.pack()
    h = shaping.sample_step(packed, t_end)
    t = np.linspace(0.0, t_end, int(math.ceil(t_end / h)) + 1)
    ds, db = shaping.inverse_rudders_deg(shaping.evaluate_packed(packed, t), c)
    try:
        stretch = shaping.time_scale(scenario.reference, c, limit, t_end)
    except ConfigError as e:  # a search too large to run
        raise ConfigError(f"{scenario.name}: feasibility: {e}") from None
    return Feasibility(
        scenario, limit, source, t, ds, db, shaping.demand_packed(packed, c, t_end), stretch,
        transient_demand(scenario, window_T), used_window_T(scenario, window_T),
        slow_down(scenario))


def used_window_T(scenario: Scenario, window_T: float) -> float:
    """The transient window the run covers: ``window_T`` capped at t_final."""
    return min(window_T, scenario.settings.t_final)
