"""Turning circle and zigzag of a vehicle, open loop, on the plant of Eqs. (21)-(25).

They run ``core.vehicle.open_loop`` (classical RK4 of the same plant function the closed
loop integrates) because the closed-loop engine ends a run at cos ψ = 0, the seed laws'
singularity, which every turning circle passes. Headings are measured from the initial
heading ψ0 = 0 in the sense the rudder turns the vehicle, so every number is positive.

Numbers (normalized: L, U, T = L/U; SI with the vehicle's L and U):

* turning circle: ``steady_yaw_rate_deg_per_T`` (the yaw rate at the end, signed as the
  equations give it), ``advance_L`` (distance along the initial heading when the heading
  has changed by 90°), ``transfer_L`` (distance across it at 90°), ``tactical_diameter_L``
  (across it at 180°), ``steady_diameter_L`` = 2 √(u² + v²)/|r| at the end, and the drift
  angle atan(v/u) there;
* zigzag δ/ψ_sw: the rudder is reversed whenever the heading change reaches ±ψ_sw;
  ``first_overshoot_deg`` and ``second_overshoot_deg`` are the heading's excursions
  beyond ψ_sw after the first and second reversals, ``period_T`` the time from the first
  reversal to the third (one full oscillation), ``time_to_first_switch_T``;
* PRBS (an identification trial): each rudder named steps between ±δ, its sign drawn
  anew (equal odds, a seeded generator) every ``hold`` T, each rudder its own sequence.

In a constant current (``Maneuver.current``; ``auvtrack maneuver --set current.speed_U=...``)
the motion through the water is that of still water (the plant is written in relative
velocities) and the track over ground drifts by V_c·t: advance, transfer and tactical
diameter are read off the track over ground, the steady diameter is the circle through the
water, and ``current_drift_per_turn_L`` is how far one full turn carries the vehicle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from auvtrack.schema import ConfigError, check, positive
from auvtrack.core import vehicle as core
from auvtrack.model.currents import Current
from auvtrack.model.vehicle import Vehicle

RUDDER_SETS = ("stern", "bow", "both")
MIN_SETTLING = 25.0  # time constants of the linear model run before "steady" is read
HEADING_STEP_RAD = 1e-3  # largest heading change per step at the linear steady yaw rate
MAX_DT = 1e-3
MAX_STEPS = 5_000_000


def rudder_command(vehicle: Vehicle, rudder_deg: float, rudders: str) -> tuple[float, float]:
    """(stern_deg, bow_deg) deflected by ``rudders``: for ``both``, the bow rudder is given
    the sign that makes its yaw moment add to the stern rudder's (opposite sign when
    N_δs and N_δb differ in sign, as on the seed vehicle)."""
    check(rudders in RUDDER_SETS, f"rudders must be one of {', '.join(RUDDER_SETS)}")
    c = vehicle.coefficients
    if rudders != "stern" and vehicle.rudders != "stern and bow":
        raise ConfigError(f"vehicle {vehicle.name!r} has a single stern rudder: --rudders "
                          f"{rudders} is not possible (use stern)")
    if rudders == "stern":
        return rudder_deg, 0.0
    if rudders == "bow":
        return 0.0, rudder_deg
    same = math.copysign(1.0, c.N_delta_s) == math.copysign(1.0, c.N_delta_b)
    return rudder_deg, rudder_deg if same else -rudder_deg


def steady_state_linear(vehicle: Vehicle, stern_deg: float, bow_deg: float) -> tuple[float, float]:
    """(v, r) of the linear model (drag off) with the rudders held: the steady state of
    Eqs. (21)-(22), 0 = a [v, r]ᵀ u + b [δs, δb]ᵀ u², i.e. [v, r] = -u a⁻¹ b δ."""
    m = vehicle.coefficients.model_matrices()
    u = vehicle.coefficients.u
    v, r = -u * np.linalg.solve(m["a"], m["b"] @ np.array([stern_deg, bow_deg]))
    return float(v), float(r)


def linear_turn(vehicle: Vehicle, stern_deg: float = 10.0) -> dict:
    """The linear model's steady turn at a held stern rudder (Eqs. 21-22 at rest): yaw rate
    ``r_rad_per_T``, sway ``v_U``, the radius of the yaw rate u/|r| (``yaw_radius_L``), the
    radius of the centre of gravity's path √(u²+v²)/|r| (``path_radius_L``) and the drift
    angle atan(|v|/u) (``drift_deg``)."""
    v, r = steady_state_linear(vehicle, stern_deg, 0.0)
    u = vehicle.coefficients.u
    return {"r_rad_per_T": r, "v_U": v, "yaw_radius_L": u / abs(r),
            "path_radius_L": math.hypot(u, v) / abs(r), "drift_deg": math.degrees(math.atan2(abs(v), u))}


def linear_time_constant(vehicle: Vehicle) -> float:
    """Slowest time constant of the linear sway/yaw model, T."""
    eig = np.linalg.eigvals(vehicle.coefficients.model_matrices()["a"] * vehicle.coefficients.u)
    check(bool(np.all(eig.real < 0)), f"vehicle {vehicle.name!r} is not straight-line stable "
          "(the linear model has an eigenvalue with real part >= 0)")
    return float(1.0 / np.min(-eig.real))


@dataclass(frozen=True)
class Maneuver:
    """A maneuver: ``kind``, rudder angle, which rudders, zigzag switch heading, step."""

    kind: Literal["turning-circle", "zigzag", "prbs"] = "turning-circle"
    rudder_deg: float = 10.0
    rudders: Literal["stern", "bow", "both"] = "stern"
    switch_deg: float | None = None  # zigzag: default = rudder_deg (10/10, 20/20)
    dt: float | None = None          # default: a heading step of at most 1e-3 rad
    t_final: float | None = None     # default: long enough for the numbers
    current: Current = field(default_factory=Current)  # constant only
    hold: float | None = None        # prbs: T between draws (default: the slowest time constant)
    seed: int = 1                    # prbs: the sequence

    def __post_init__(self):
        check(self.kind in ("turning-circle", "zigzag", "prbs"),
              "kind must be turning-circle, zigzag or prbs")
        if self.hold is not None:
            positive("hold", self.hold)
        check(math.isfinite(self.rudder_deg) and 0 < abs(self.rudder_deg) <= 90,
              f"rudder_deg must be in (0, 90] in size, got {self.rudder_deg!r}")
        check(self.rudders in RUDDER_SETS, f"rudders must be one of {', '.join(RUDDER_SETS)}")
        if self.switch_deg is not None:
            check(0 < self.switch_deg < 180 and math.isfinite(self.switch_deg),
                  "switch_deg must be in (0, 180)")
        if self.dt is not None:
            positive("dt", self.dt)
        if self.t_final is not None:
            positive("t_final", self.t_final)
        check(not self.current.varying, "a maneuver takes a constant current (speed_U, "
              "direction_deg), not a Gauss-Markov one")


@dataclass
class ManeuverResult:
    vehicle: Vehicle
    maneuver: Maneuver
    command_deg: tuple[float, float]
    t: np.ndarray
    states: np.ndarray  # (n, 5): x [L], y [L], ψ [rad], v [U], r [rad/T]
    sign: np.ndarray    # command sign at each sample
    switch_t: np.ndarray
    metrics: dict = field(default_factory=dict)
    rudders_deg: np.ndarray | None = None  # (n, 2) applied stern, bow [deg] (prbs)

    def applied_rudders_deg(self) -> np.ndarray:
        """(n, 2) stern and bow rudder angles at each sample, deg."""
        if self.rudders_deg is not None:
            return self.rudders_deg
        return self.sign[:, None] * np.asarray(self.command_deg, dtype=float)[None, :]

    @property
    def heading_change_deg(self) -> np.ndarray:
        """ψ - ψ0 in the sense the rudder turns the vehicle, deg."""
        return self.metrics["turn_sense"] * np.degrees(self.states[:, 2] - self.states[0, 2])


def _run(vehicle: Vehicle, man: Maneuver, command: tuple[float, float], switch_rad: float,
         sense: float, current=(0.0, 0.0)):
    _, r_lin = steady_state_linear(vehicle, *command)
    tau = linear_time_constant(vehicle)
    dt = man.dt or min(MAX_DT, HEADING_STEP_RAD / max(abs(r_lin), 1e-12))
    rate = abs(r_lin)
    with np.errstate(all="ignore"):  # a rate of 1e-310 rad/T: the sizes are checked below
        if man.t_final is not None:
            t_final = man.t_final
        elif rate == 0.0:
            t_final = math.inf
        elif man.kind == "zigzag":  # about four reversals, drag slowing the turn included
            t_final = 16.0 * switch_rad / rate + 6.0 * tau
        else:  # settled, and (with drag slowing the turn) two full turns at the linear rate
            t_final = max(MIN_SETTLING * tau, 2.0 * 2 * math.pi / rate * 2.0)
        steps = t_final / dt
    # bounded as a float, before any integer or array is made of it
    check(math.isfinite(steps) and steps <= MAX_STEPS,
          f"the rudder command {command[0]:g}/{command[1]:g} deg turns vehicle "
          f"{vehicle.name!r} at {math.degrees(rate):.3g} deg/T (linear model): the maneuver "
          f"would need {_count(steps)} steps of dt = {dt:g} T, at most {MAX_STEPS} (a larger "
          "rudder angle)")
    n = int(math.ceil(steps))
    xi, w = vehicle.drag.quadrature()
    out_x = np.empty((n + 1, core.N_PLANT))
    out_sign = np.empty(n + 1)
    switch_t = np.full(core.MAX_SWITCHES, np.nan)
    x0 = np.zeros(core.N_PLANT)
    n_sw = core.open_loop(vehicle.coefficients.as_array(), xi, w, np.asarray(current, float),
                          x0, dt, n, command[0], command[1], switch_rad, sense, out_x, out_sign,
                          switch_t)
    return np.arange(n + 1) * dt, out_x, out_sign, switch_t[:min(n_sw, core.MAX_SWITCHES)], dt


def _count(steps: float) -> str:
    """A step count for a message: a few digits, however large."""
    return "infinitely many" if not math.isfinite(steps) else f"{steps:.3g}"


def _crossing(t, h, level):
    """First time the increasing signal h reaches ``level`` (linear interpolation), or None."""
    k = np.flatnonzero(h >= level)
    if not k.size or k[0] == 0:
        return None
    i = k[0]
    return t[i - 1] + (level - h[i - 1]) / (h[i] - h[i - 1]) * (t[i] - t[i - 1])


def _interp(t, t_cross, y):
    return float(np.interp(t_cross, t, y))


def _common(vehicle, man, command, dt, sense):
    T = vehicle.time_unit_s
    return {"maneuver": man.kind, "vehicle": vehicle.name, "rudder_unit": vehicle.rudder_unit,
            "rudders": man.rudders, "stern_rudder_deg": command[0], "bow_rudder_deg": command[1],
            "sign_convention": "positive rudder angles as in Eqs. (19)-(20); the command is "
                               "held from t = 0 (zigzag: reversed at each switch)",
            "turn_sense": sense, "turn_direction": "positive psi (to starboard)" if sense > 0
            else "negative psi (to port)", "dt_T": dt, "length_m": vehicle.length_m,
            "speed_m_per_s": vehicle.speed_m_per_s, "time_unit_s": T,
            "current_speed_U": man.current.speed_U,
            "current_speed_m_per_s": man.current.speed_U * vehicle.speed_m_per_s,
            "current_direction_deg": man.current.direction_deg}


def turning_circle(vehicle: Vehicle, man: Maneuver = Maneuver()) -> ManeuverResult:
    """The turning circle from straight running at ψ = 0 with the rudders stepped at t = 0."""
    command = rudder_command(vehicle, man.rudder_deg, man.rudders)
    v_lin, r_lin = steady_state_linear(vehicle, *command)
    sense = math.copysign(1.0, r_lin)
    t, X, sign, sw, dt = _run(vehicle, man, command, 0.0, sense, man.current.velocity_U())
    res = ManeuverResult(vehicle, man, command, t, X, sign, sw)
    res.metrics = m = _common(vehicle, man, command, dt, sense)
    h = sense * np.degrees(X[:, 2])
    L, T = vehicle.length_m, vehicle.time_unit_s
    u = vehicle.coefficients.u
    v_end, r_end = X[-1, 3], X[-1, 4]
    deg = 180.0 / math.pi
    m.update({
        "steady_yaw_rate_deg_per_T": r_end * deg,
        "steady_yaw_rate_rad_per_T": r_end,
        "steady_yaw_rate_deg_per_s": r_end * deg / T,
        "steady_sway_velocity_U": v_end,
        "steady_drift_angle_deg": math.degrees(math.atan2(v_end, u)),
        "steady_diameter_L": 2 * math.hypot(u, v_end) / abs(r_end),
        "linear_steady_yaw_rate_deg_per_T": r_lin * deg,
        "linear_steady_sway_velocity_U": v_lin,
        "current_drift_per_turn_L": abs(man.current.speed_U) * 2 * math.pi / abs(r_end),
        "t_end_T": float(t[-1]),
    })
    t90, t180 = _crossing(t, h, 90.0), _crossing(t, h, 180.0)
    for name, tc, col in (("advance", t90, 0), ("transfer", t90, 1), ("tactical_diameter", t180, 1)):
        val = None if tc is None else abs(_interp(t, tc, X[:, col]))
        m[f"{name}_L"] = val
        m[f"{name}_m"] = None if val is None else val * L
    m["time_to_90_deg_T"], m["time_to_180_deg_T"] = t90, t180
    m["steady_diameter_m"] = m["steady_diameter_L"] * L
    return res


def zigzag(vehicle: Vehicle, man: Maneuver = Maneuver(kind="zigzag")) -> ManeuverResult:
    """The δ/ψ_sw zigzag: rudder δ at t = 0, reversed whenever the heading change reaches
    ±ψ_sw (ψ_sw = δ unless given: the 10/10 and 20/20 maneuvers)."""
    command = rudder_command(vehicle, man.rudder_deg, man.rudders)
    _, r_lin = steady_state_linear(vehicle, *command)
    sense = math.copysign(1.0, r_lin)
    switch_deg = man.switch_deg if man.switch_deg is not None else abs(man.rudder_deg)
    t, X, sign, sw, dt = _run(vehicle, man, command, math.radians(switch_deg), sense,
                              man.current.velocity_U())
    res = ManeuverResult(vehicle, man, command, t, X, sign, sw)
    res.metrics = m = _common(vehicle, man, command, dt, sense)
    h = sense * np.degrees(X[:, 2])
    T = vehicle.time_unit_s
    m.update({"switch_deg": switch_deg, "name": f"{abs(man.rudder_deg):g}/{switch_deg:g}",
              "switch_times_T": [float(x) for x in sw], "t_end_T": float(t[-1])})

    def window(a, b):
        return (t >= a) & (t <= b)

    first = second = period = None
    if len(sw) >= 2:
        first = float(h[window(sw[0], sw[1])].max() - switch_deg)
    if len(sw) >= 3:
        second = float(-h[window(sw[1], sw[2])].min() - switch_deg)
        period = float(sw[2] - sw[0])
    m.update({"time_to_first_switch_T": float(sw[0]) if len(sw) else None,
              "first_overshoot_deg": first, "second_overshoot_deg": second,
              "period_T": period, "period_s": None if period is None else period * T})
    return res


PRBS_HOLDS = 40  # default length of a PRBS: this many holds


def prbs(vehicle: Vehicle, man: Maneuver = Maneuver(kind="prbs")) -> ManeuverResult:
    """A pseudo-random binary sequence of rudder steps from straight running at ψ = 0: each
    rudder of ``man.rudders`` (``both``: each its own sequence) at ±``rudder_deg``, the sign
    drawn anew every ``hold`` T (default the linear model's slowest time constant), for
    ``t_final`` (default 40 holds). Each hold is one call of ``core.vehicle.open_loop`` (the
    RK4 of the other maneuvers) continued from the previous one's end."""
    check(man.rudders in RUDDER_SETS, f"rudders must be one of {', '.join(RUDDER_SETS)}")
    if man.rudders != "stern" and vehicle.rudders != "stern and bow":
        raise ConfigError(f"vehicle {vehicle.name!r} has a single stern rudder: --rudders "
                          f"{man.rudders} is not possible (use stern)")
    amplitude = abs(man.rudder_deg)
    tau = linear_time_constant(vehicle)
    hold = man.hold if man.hold is not None else tau
    _, r_lin = steady_state_linear(vehicle, amplitude if man.rudders != "bow" else 0.0,
                                   amplitude if man.rudders != "stern" else 0.0)
    dt = man.dt or min(MAX_DT, HEADING_STEP_RAD / max(abs(r_lin), 1e-12))
    t_final = man.t_final if man.t_final is not None else PRBS_HOLDS * hold
    with np.errstate(all="ignore"):  # sizes bounded as floats before any integer is made
        per_hold_f, holds_f = max(1.0, math.ceil(hold / dt - 1e-9)), t_final / hold
    check(math.isfinite(per_hold_f * holds_f) and per_hold_f * max(holds_f, 1.0) <= MAX_STEPS,
          f"a PRBS of {t_final:g} T in holds of {hold:g} T needs {per_hold_f * holds_f:.3g} "
          f"steps, at most {MAX_STEPS} (a longer hold or a shorter maneuver)")
    per_hold = int(per_hold_f)
    dt = hold / per_hold  # the switches on the step grid
    n_holds = max(1, int(math.ceil(holds_f - 1e-9)))
    n = n_holds * per_hold
    rng = np.random.default_rng(man.seed)
    levels = amplitude * np.where(rng.random((2, n_holds)) < 0.5, -1.0, 1.0)
    if man.rudders == "stern":
        levels[1] = 0.0
    elif man.rudders == "bow":
        levels[0] = 0.0
    coeff, (xi, w) = vehicle.coefficients.as_array(), vehicle.drag.quadrature()
    current = np.asarray(man.current.velocity_U(), float)
    X = np.empty((n + 1, core.N_PLANT))
    rudders = np.empty((n + 1, 2))
    seg_x, seg_sign = np.empty((per_hold + 1, core.N_PLANT)), np.empty(per_hold + 1)
    switch_t = np.full(core.MAX_SWITCHES, np.nan)
    x0 = np.zeros(core.N_PLANT)
    for k in range(n_holds):
        core.open_loop(coeff, xi, w, current, x0, dt, per_hold, levels[0, k], levels[1, k],
                       0.0, 1.0, seg_x, seg_sign, switch_t)
        X[k * per_hold:(k + 1) * per_hold + 1] = seg_x
        rudders[k * per_hold:(k + 1) * per_hold] = levels[:, k]
        x0 = seg_x[-1].copy()
    rudders[-1] = levels[:, -1]
    t = np.arange(n + 1) * dt
    res = ManeuverResult(vehicle, man, (amplitude if man.rudders != "bow" else 0.0,
                                        amplitude if man.rudders != "stern" else 0.0),
                         t, X, np.ones(n + 1), t[np.flatnonzero(np.any(np.diff(rudders, axis=0)
                                                                       != 0, axis=1)) + 1],
                         rudders_deg=rudders)
    sense = math.copysign(1.0, r_lin)
    res.metrics = m = _common(vehicle, man, res.command_deg, dt, sense)
    for key in ("turn_sense", "turn_direction"):
        del m[key]
    m["sign_convention"] = ("positive rudder angles as in Eqs. (19)-(20); each rudder at "
                            "+-rudder_deg, its sign drawn anew every hold")
    T = vehicle.time_unit_s
    m.update({"hold_T": hold, "hold_s": hold * T, "seed": man.seed, "holds": n_holds,
              "stern_switches": int(np.count_nonzero(np.diff(levels[0]))),
              "bow_switches": int(np.count_nonzero(np.diff(levels[1]))),
              "t_end_T": float(t[-1]), "t_end_s": float(t[-1]) * T,
              "max_heading_change_deg": float(np.max(np.abs(np.degrees(X[:, 2])))),
              "rms_yaw_rate_deg_per_T": float(np.degrees(np.sqrt(np.mean(X[:, 4] ** 2))))})
    return res
