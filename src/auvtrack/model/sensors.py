"""Navigation sensors and the navigation filter's configuration (``[[sensors]]`` and
``[estimator]`` in a scenario file).

Four sensor kinds, each a frozen dataclass built with :func:`auvtrack.schema.build`:

- :class:`Compass`: heading ψ + a constant bias + white noise;
- :class:`Gyro`: yaw rate r + a bias that walks (random walk) + white noise;
- :class:`DVL`: sway velocity, through the water (water-track, the state v) or over ground
  (bottom-track, v + v_c), white noise, lost samples (a dropout probability per sample
  and/or dropout windows);
- :class:`PositionFix`: x, y (a USBL or a GNSS fix) with white noise, a latency (the fix
  is of the position ``latency`` earlier) and outliers (with a probability, displaced by a
  given distance in a random direction).

Every number is in the model's normalized units (lengths L, speeds U, times T, angles
deg) unless the scenario says ``units = "si"`` (then m, m/s, s, deg/s; see
:func:`sensors_from_list`). A sensor names a ``grade``: a set of defaults for a class of
real sensor, given in SI (:data:`GRADES`, converted with the vehicle's L and U); the keys a
scenario gives replace those defaults. Sensors are sampled at the control instants (the
law's sample times): a period is rounded to a whole number of control periods (at least
one), and so is the fix's latency.

The noise comes from the counter-based streams of :mod:`auvtrack.core.rng`, keyed by
(noise seed, run, control sample, channel): bit-identical on any thread or worker.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from auvtrack.schema import ConfigError, build, check

KINDS = ("compass", "gyro", "dvl", "position_fix")


def _nonneg(obj, *names):
    for n in names:
        v = getattr(obj, n)
        check(v >= 0 and math.isfinite(v), f"{n} must be >= 0, got {v!r}")


def _period(obj):
    check(obj.period_T > 0 and math.isfinite(obj.period_T),
          f"period_T must be a positive number, got {obj.period_T!r}")


@dataclass(frozen=True)
class Compass:
    """Heading ψ + ``bias_deg`` (constant, not estimated: the filter adds it to the noise
    variance) + white noise of ``std_deg``, every ``period_T``."""

    kind: Literal["compass"] = "compass"
    grade: str = "fluxgate"
    period_T: float = 0.0283
    std_deg: float = 1.0
    bias_deg: float = 0.0

    def __post_init__(self):
        _period(self)
        _nonneg(self, "std_deg")
        check(math.isfinite(self.bias_deg), "bias_deg must be finite")
        check(self.std_deg > 0 or self.bias_deg != 0, "a compass needs std_deg > 0")


@dataclass(frozen=True)
class Gyro:
    """Yaw rate r + bias + white noise of ``std_deg_per_T``, every ``period_T``. The bias
    starts at ``bias_deg_per_T`` plus a draw of N(0, ``bias_std_deg_per_T``²) per run and
    walks: over a time τ its change has the standard deviation
    ``bias_walk_deg_per_T_per_sqrt_T`` · √τ."""

    kind: Literal["gyro"] = "gyro"
    grade: str = "fog"
    period_T: float = 0.0283
    std_deg_per_T: float = 0.0177
    bias_deg_per_T: float = 0.0
    bias_std_deg_per_T: float = 0.00353
    bias_walk_deg_per_T_per_sqrt_T: float = 6.65e-5

    def __post_init__(self):
        _period(self)
        _nonneg(self, "std_deg_per_T", "bias_std_deg_per_T", "bias_walk_deg_per_T_per_sqrt_T")
        check(math.isfinite(self.bias_deg_per_T), "bias_deg_per_T must be finite")
        check(self.std_deg_per_T > 0, "a gyro needs std_deg_per_T > 0")


@dataclass(frozen=True)
class DVL:
    """Sway velocity every ``period_T`` with white noise of ``std_U``: through the water
    (``reference = "water"``, water-track: the state v) or over ground (``"ground"``,
    bottom-track: v + v_c, v_c = -V_x sin ψ + V_y cos ψ the current's sway component).
    A sample is lost with ``dropout_probability``, and always within a ``dropout_windows``
    entry [t_start, t_end) (T), e.g. a loss of bottom lock."""

    kind: Literal["dvl"] = "dvl"
    grade: str = "600khz"
    period_T: float = 0.0566
    std_U: float = 0.0133
    reference: Literal["water", "ground"] = "ground"
    dropout_probability: float = 0.0
    dropout_windows: tuple[tuple[float, float], ...] = ()

    def __post_init__(self):
        _period(self)
        check(self.std_U > 0 and math.isfinite(self.std_U), "a DVL needs std_U > 0")
        check(0.0 <= self.dropout_probability <= 1.0, "dropout_probability must be in [0, 1]")
        for t0, t1 in self.dropout_windows:
            check(0.0 <= t0 < t1, f"a dropout window needs 0 <= t_start < t_end, got "
                  f"[{t0:g}, {t1:g}]")


@dataclass(frozen=True)
class PositionFix:
    """Position (x, y) every ``period_T``, of the position ``latency_T`` earlier, white
    noise of ``std_L`` on each axis; with ``outlier_probability`` a fix is moved by
    ``outlier_size_L`` in a random direction (an acoustic multipath, a bad GNSS fix)."""

    kind: Literal["position_fix"] = "position_fix"
    grade: str = "usbl"
    period_T: float = 0.283
    std_L: float = 0.189
    latency_T: float = 0.1415
    outlier_probability: float = 0.02
    outlier_size_L: float = 3.77

    def __post_init__(self):
        _period(self)
        check(self.std_L > 0 and math.isfinite(self.std_L), "a position fix needs std_L > 0")
        _nonneg(self, "latency_T", "outlier_size_L")
        check(0.0 <= self.outlier_probability <= 1.0, "outlier_probability must be in [0, 1]")
        check(self.latency_T < self.period_T, f"latency_T = {self.latency_T:g} must be "
              f"shorter than period_T = {self.period_T:g} (one delayed fix at a time)")


SENSOR_CLASSES = {"compass": Compass, "gyro": Gyro, "dvl": DVL, "position_fix": PositionFix}

# Named defaults per sensor class, in SI (m, m/s, s, deg, deg/s; rate_hz = 1/period).
GRADES: dict[str, dict[str, dict]] = {
    "compass": {
        "fluxgate": {"rate_hz": 10.0, "std_deg": 1.0},              # magnetic, 1 deg
        "fog_ahrs": {"rate_hz": 10.0, "std_deg": 0.1},              # north-seeking FOG AHRS
    },
    "gyro": {
        "fog": {"rate_hz": 10.0, "std_deg_per_s": 0.005, "bias_std_deg_per_s": 0.001,
                "bias_walk_deg_per_s_per_sqrt_s": 1e-5},            # fibre-optic gyro
        "mems": {"rate_hz": 10.0, "std_deg_per_s": 0.05, "bias_std_deg_per_s": 0.1,
                 "bias_walk_deg_per_s_per_sqrt_s": 1e-3},           # MEMS rate gyro
    },
    "dvl": {
        "600khz": {"rate_hz": 5.0, "std_m_per_s": 0.02},            # 600 kHz, bottom-track
        "300khz": {"rate_hz": 2.0, "std_m_per_s": 0.04},            # 300 kHz, longer range
    },
    "position_fix": {
        "usbl": {"rate_hz": 1.0, "std_m": 1.0, "latency_s": 0.5,
                 "outlier_probability": 0.02, "outlier_size_m": 20.0},  # USBL at ~200 m range
        "gnss": {"rate_hz": 1.0, "std_m": 2.5, "latency_s": 0.1,
                 "outlier_probability": 0.01, "outlier_size_m": 15.0},  # GNSS at the surface
    },
}

# SI key → (normalized key, power of L, power of T): value_normalized = value_SI / (L^a T^b).
_SI_KEYS = {
    "period_s": ("period_T", 0, 1), "latency_s": ("latency_T", 0, 1),
    "std_m": ("std_L", 1, 0), "outlier_size_m": ("outlier_size_L", 1, 0),
    "std_m_per_s": ("std_U", 1, -1),
    "std_deg_per_s": ("std_deg_per_T", 0, -1), "bias_deg_per_s": ("bias_deg_per_T", 0, -1),
    "bias_std_deg_per_s": ("bias_std_deg_per_T", 0, -1),
    "bias_walk_deg_per_s_per_sqrt_s": ("bias_walk_deg_per_T_per_sqrt_T", 0, -1.5),
}
_NORMALIZED_KEYS = {v[0]: k for k, v in _SI_KEYS.items()}


def _to_normalized(table: dict, L: float, T: float, where: str, si: bool) -> dict:
    """``table`` (SI keys if ``si``, plus ``rate_hz`` and dropout windows in s) in the
    normalized keys the dataclasses take."""
    out = {}
    for key, value in table.items():
        if key == "rate_hz":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ConfigError(f"{where}.rate_hz: expected a positive number, got {value!r}")
            out["period_T"] = 1.0 / value / T
        elif key in _SI_KEYS and si:
            norm, a, b = _SI_KEYS[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}.{key}: expected a number, got {value!r}")
            out[norm] = value / (L ** a * T ** b)
        elif si and key in _NORMALIZED_KEYS:
            raise ConfigError(f"{where}: {key} is in normalized units; with units = \"si\" "
                              f"give {_NORMALIZED_KEYS[key]}")
        elif key in _SI_KEYS:
            raise ConfigError(f"{where}: {key} is an SI key; in a normalized scenario give "
                              f"{_SI_KEYS[key][0]} (or settings.units = \"si\")")
        elif key == "dropout_windows" and si and isinstance(value, list):
            out[key] = [[w / T for w in win] if isinstance(win, list) and all(
                isinstance(w, (int, float)) and not isinstance(w, bool) for w in win) else win
                for win in value]
        else:
            out[key] = value
    return out


def sensor_from_mapping(table: dict, where: str, length_m: float, time_unit_s: float,
                        si: bool = False):
    """One ``[[sensors]]`` table: ``kind``, an optional ``grade`` (:data:`GRADES`) whose
    SI defaults the table's own keys replace."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table")
    kind = table.get("kind")
    if kind not in SENSOR_CLASSES:
        raise ConfigError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
    cls = SENSOR_CLASSES[kind]
    grade = table.get("grade", cls.grade)
    grades = GRADES[kind]
    if grade not in grades:
        raise ConfigError(f"{where}.grade: {grade!r} is not a {kind} grade (allowed: "
                          f"{', '.join(grades)})")
    L, T = length_m, time_unit_s
    base = _to_normalized(grades[grade], L, T, where, si=True)
    own = _to_normalized(table, L, T, where, si)
    return build(cls, {**base, **own, "grade": grade}, where)


def sensors_from_list(items, where: str, vehicle, si: bool = False) -> tuple:
    """The ``[[sensors]]`` array of tables: at most one sensor of each kind."""
    if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
        raise ConfigError(f"{where}: must be an array of tables ([[sensors]])")
    out = tuple(sensor_from_mapping(x, f"{where}[{i}]", vehicle.length_m, vehicle.time_unit_s,
                                    si) for i, x in enumerate(items))
    seen = set()
    for i, s in enumerate(out):
        if s.kind in seen:
            raise ConfigError(f"{where}[{i}]: a second {s.kind}; at most one sensor of each "
                              "kind")
        seen.add(s.kind)
    return out


def sensor_mapping(sensor) -> dict:
    """A sensor written back as its ``[[sensors]]`` table (normalized keys)."""
    return {f.name: (list(map(list, v)) if f.name == "dropout_windows" else v)
            for f in dataclasses.fields(sensor) for v in [getattr(sensor, f.name)]}


@dataclass(frozen=True)
class Estimator:
    """The navigation filter (``[estimator]``): an extended Kalman filter on [x, y, ψ, v, r]
    (``kind = "ekf"``), optionally with the current (c_x, c_y, over ground, U) and the gyro
    bias, the design vehicle as process model; or dead reckoning (``"dead_reckoning"``: the
    same filter without the position fixes). Fixes of a sensor with latency are fused by
    state augmentation (the position at the fix's time is cloned into the state until the
    fix arrives). A measurement whose normalized innovation squared (NIS) exceeds the
    chi-square quantile of ``gate_probability`` is rejected (1: no gate).

    Process noise Q: what differs between the filter's model and the truth (Bar-Shalom,
    Li & Kirubarajan, ch. 5), by default derived from the scenario:

    - ``discretisation_noise`` (default on): the model takes one RK4 step per control
      period where the truth takes steps dt; the local error of that step (step doubling)
      is the variance added at each prediction, for x, y, ψ, v, r;
    - the gyro bias walks as the gyro's ``bias_walk_deg_per_T_per_sqrt_T``;
    - the current (``estimate_current``) as a random walk of ``current_walk_U`` (U per √T);
      left out (None) it is the current's own: 0 for a constant current, for a
      Gauss-Markov one (``[current]`` speed_std_U, direction_std_deg) the diffusion of its
      speed and direction, q² = 2σ_s²/τ_s + 2(s σ_θ)²/τ_θ on each axis;
    - ``accel_noise_v`` on v̇ (U/T per √T) and ``accel_noise_r_deg`` on ṙ (deg/T² per √T),
      white accelerations the model lacks: 0 by default (the design vehicle is the
      truth's; give them for a model error, a rate-limited rudder servo, disturbances).

    The initial estimate is the truth plus a draw of
    N(0, P0), P0 diagonal from the ``initial_std_*`` (the prior is right on average, as a
    consistency test assumes); the gyro bias starts at the gyro's ``bias_deg_per_T``
    (its truth is that plus a draw of N(0, ``bias_std_deg_per_T``²))."""

    kind: Literal["ekf", "dead_reckoning"] = "ekf"
    estimate_current: bool = False
    estimate_gyro_bias: bool = False
    gate_probability: float = 0.9999
    discretisation_noise: bool = True
    accel_noise_v: float = 0.0
    accel_noise_r_deg: float = 0.0
    current_walk_U: float | None = None
    initial_std_L: float = 0.02
    initial_std_psi_deg: float = 1.0
    initial_std_v_U: float = 0.005
    initial_std_r_deg_per_T: float = 0.1
    initial_std_current_U: float = 0.05

    STATE_NAMES: ClassVar[tuple] = ("x", "y", "psi", "v", "r", "current_x", "current_y",
                                    "gyro_bias")

    def __post_init__(self):
        check(0.0 < self.gate_probability <= 1.0, "gate_probability must be in (0, 1]")
        _nonneg(self, "accel_noise_v", "accel_noise_r_deg")
        if self.current_walk_U is not None:
            _nonneg(self, "current_walk_U")
        for n in ("initial_std_L", "initial_std_psi_deg", "initial_std_v_U",
                  "initial_std_r_deg_per_T", "initial_std_current_U"):
            v = getattr(self, n)
            check(v > 0 and math.isfinite(v), f"{n} must be a positive number, got {v!r}")


# SI keys of [estimator] (normalized = SI / (L^a T^b)).
_ESTIMATOR_SI = {
    "accel_noise_v_m_per_s2_per_sqrt_s": ("accel_noise_v", 1, -1.5),
    "accel_noise_r_deg_per_s2_per_sqrt_s": ("accel_noise_r_deg", 0, -1.5),
    "current_walk_m_per_s_per_sqrt_s": ("current_walk_U", 1, -0.5),
    "initial_std_m": ("initial_std_L", 1, 0),
    "initial_std_v_m_per_s": ("initial_std_v_U", 1, -1),
    "initial_std_r_deg_per_s": ("initial_std_r_deg_per_T", 0, -1),
    "initial_std_current_m_per_s": ("initial_std_current_U", 1, -1),
}


def estimator_from_mapping(table, where: str, vehicle, si: bool = False) -> Estimator:
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: must be a table")
    L, T = vehicle.length_m, vehicle.time_unit_s
    data = {}
    normalized = {v[0]: k for k, v in _ESTIMATOR_SI.items()}
    for key, value in table.items():
        if si and key in _ESTIMATOR_SI:
            norm, a, b = _ESTIMATOR_SI[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}.{key}: expected a number, got {value!r}")
            data[norm] = value / (L ** a * T ** b)
        elif si and key in normalized:
            raise ConfigError(f"{where}: {key} is in normalized units; with units = \"si\" "
                              f"give {normalized[key]}")
        else:
            data[key] = value
    return build(Estimator, data, where)


def current_walk(estimator: Estimator, current) -> float:
    """The current's random-walk density (U per √T) in the filter: the estimator's
    ``current_walk_U``, else the diffusion of the scenario's Gauss-Markov current (0 for
    a constant one): q² = 2σ_s²/τ_s + 2(s σ_θ)²/τ_θ."""
    if estimator.current_walk_U is not None:
        return estimator.current_walk_U
    q2 = 0.0
    if current.speed_std_U > 0:
        q2 += 2.0 * current.speed_std_U ** 2 / current.speed_time_constant_T
    if current.direction_std_deg > 0:
        q2 += (2.0 * (current.speed_U * math.radians(current.direction_std_deg)) ** 2
               / current.direction_time_constant_T)
    return math.sqrt(q2)


def state_layout(estimator: Estimator, sensors) -> dict:
    """Index of each filter state (absent states left out), and ``n``, ``clone`` (index of
    the cloned fix position, or -1)."""
    names = ["x", "y", "psi", "v", "r"]
    if estimator.estimate_current:
        names += ["current_x", "current_y"]
    if estimator.estimate_gyro_bias and any(s.kind == "gyro" for s in sensors):
        names.append("gyro_bias")
    n_est = len(names)
    lay = {name: i for i, name in enumerate(names)}
    lay["n_est"] = n_est
    fix = next((s for s in sensors if s.kind == "position_fix"), None)
    lay["clone"] = n_est if fix is not None and fix.latency_T > 0 else -1
    lay["n"] = n_est + (2 if lay["clone"] >= 0 else 0)
    return lay


def chi2_gate(probability: float, dof: int) -> float:
    """The NIS bound of a gate: the chi-square ``probability`` quantile (inf for 1)."""
    if probability >= 1.0:
        return math.inf
    from scipy.stats import chi2

    return float(chi2.ppf(probability, dof))


def whole_periods(value_T: float, control_period_T: float, minimum: int) -> int:
    """``value_T`` in whole control periods (rounded, at least ``minimum``)."""
    return max(minimum, int(round(value_T / control_period_T)))


def pack_sensors(sensors, control_period: float, gate_probability: float,
                 dead_reckoning: bool) -> tuple[np.ndarray, np.ndarray]:
    """Kernel arrays of the sensors (``core.estimation`` SP_* layout) and their dropout
    windows ((k, 3): sensor row, t_start, t_end)."""
    from auvtrack.core import estimation as ce

    rows, windows = [], []
    kinds = {"compass": ce.S_COMPASS, "gyro": ce.S_GYRO, "dvl": ce.S_DVL,
             "position_fix": ce.S_FIX}
    for j, s in enumerate(sensors):
        p = np.zeros(ce.N_SP)
        p[ce.SP_KIND] = kinds[s.kind]
        every = whole_periods(s.period_T, control_period, 1)
        p[ce.SP_EVERY] = every
        p[ce.SP_PAIR] = ce.SENSOR_PAIR0 + ce.PAIRS_PER_SENSOR * j
        dof = 2 if s.kind == "position_fix" else 1
        p[ce.SP_GATE] = chi2_gate(gate_probability, dof)
        if s.kind == "compass":
            p[ce.SP_STD] = math.radians(s.std_deg)
            p[ce.SP_BIAS] = math.radians(s.bias_deg)
            p[ce.SP_R] = p[ce.SP_STD] ** 2 + p[ce.SP_BIAS] ** 2
        elif s.kind == "gyro":
            p[ce.SP_STD] = math.radians(s.std_deg_per_T)
            p[ce.SP_BIAS] = math.radians(s.bias_deg_per_T)
            p[ce.SP_BIAS_STD] = math.radians(s.bias_std_deg_per_T)
            p[ce.SP_WALK] = math.radians(s.bias_walk_deg_per_T_per_sqrt_T)
            p[ce.SP_R] = p[ce.SP_STD] ** 2
        elif s.kind == "dvl":
            p[ce.SP_STD] = s.std_U
            p[ce.SP_GROUND] = 1.0 if s.reference == "ground" else 0.0
            p[ce.SP_DROP_P] = s.dropout_probability
            p[ce.SP_R] = s.std_U ** 2
            windows += [(j, t0, t1) for t0, t1 in s.dropout_windows]
        else:
            p[ce.SP_STD] = s.std_L
            p[ce.SP_LATENCY] = (whole_periods(s.latency_T, control_period, 1)
                                if s.latency_T > 0 else 0)
            if p[ce.SP_LATENCY] >= every:
                raise ConfigError(f"position_fix: latency_T = {s.latency_T:g} T is "
                                  f"{int(p[ce.SP_LATENCY])} control periods, not shorter than "
                                  f"its period ({every})")
            p[ce.SP_OUT_P] = s.outlier_probability
            p[ce.SP_OUT_SIZE] = s.outlier_size_L
            p[ce.SP_R] = s.std_L ** 2
            p[ce.SP_IGNORED] = 1.0 if dead_reckoning else 0.0
        rows.append(p)
    return (np.array(rows, dtype=float).reshape(-1, ce.N_SP),
            np.array(windows, dtype=float).reshape(-1, 3))


ESTIMATE_COLUMNS = (  # (state, column stem, unit suffix, factor from internal units)
    ("x", "x_est", "_L", 1.0), ("y", "y_est", "_L", 1.0),
    ("psi", "psi_est", "_deg", 180 / math.pi), ("v", "v_est", "_U", 1.0),
    ("r", "r_est", "_deg_per_T", 180 / math.pi),
    ("current_x", "current_x_est", "_U", 1.0), ("current_y", "current_y_est", "_U", 1.0),
    ("gyro_bias", "gyro_bias_est", "_deg_per_T", 180 / math.pi),
)
