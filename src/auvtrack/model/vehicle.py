"""The vehicle: hydrodynamic coefficients, the optional cross-flow drag, and the vehicle
library (``vehicles/*.toml``).

Units (seed §4, normalized): lengths in vehicle lengths L, speeds in U, time in T = L/U.
Rudder angles are degrees everywhere outside the coefficients; a coefficient set says in
``rudder_unit`` whether its rudder derivatives are per degree (the seed's reading, docs
"The rudder unit") or per radian, and the kernel always receives them per degree.
A vehicle also has a length ``length_m`` and a cruise speed ``speed_m_per_s`` (U), which
only the SI-units layer uses.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np

from auvtrack.schema import ConfigError, build, check, positive
from auvtrack.core import vehicle as core
from auvtrack.model.actuators import Rudders

COEFFICIENT_NAMES = core.COEFF_NAMES
RUDDER_DERIVATIVES = ("Y_delta_s", "Y_delta_b", "N_delta_s", "N_delta_b")
_RUDDER_INDEX = [COEFFICIENT_NAMES.index(n) for n in RUDDER_DERIVATIVES]
MAX_SPEED = 1e3  # normalized forward speed; far beyond any physical vehicle, keeps u² finite
# (coefficient, +1: must be > 0 | -1: must be <= 0) of a physical body
PHYSICAL_SIGNS = (("m", 1), ("I_z", 1), ("Y_vdot", -1), ("N_rdot", -1))
PHYSICAL_REASON = {"m": "a mass", "I_z": "a moment of inertia",
                   "Y_vdot": "sway added mass adds to the mass",
                   "N_rdot": "yaw added inertia adds to the inertia"}
DEFAULT_VEHICLE = "seed"


@dataclass(frozen=True)
class Coefficients:
    """Normalized coefficients of Eqs. (19)-(20); defaults are the seed's §4 values.

    §4 prints Y_v, Y_r, N_v, N_r twice: the dots of the added-mass derivatives were lost.
    The first of each pair (the smaller in magnitude, as added mass is beside damping in
    the NPS AUV II data) is read as the added mass: Y_v̇ = -0.03430, Y_ṙ = -0.00178,
    N_v̇ = -0.00178, N_ṙ = -0.00047. The values are the seed's (from Haghi et al. 2007),
    not those of the NPS AUV II model of Healey & Lienard (1993) as in MSS ``npsauv.m``
    (Y_v̇ = -0.055, Y_v = -0.10, N_r = -0.016 there).
    """

    m: float = 0.0358
    I_z: float = 0.0022
    x_G: float = 0.0014
    Y_vdot: float = -0.03430
    Y_rdot: float = -0.00178
    N_vdot: float = -0.00178
    N_rdot: float = -0.00047
    Y_v: float = -0.10700
    Y_r: float = 0.01187
    N_v: float = -0.00769
    N_r: float = -0.00390
    Y_delta_s: float = 0.01241
    Y_delta_b: float = 0.01241
    N_delta_s: float = -0.0047
    N_delta_b: float = 0.0035
    u: float = 1.0
    rudder_unit: Literal["deg", "rad"] = "deg"

    def __post_init__(self):
        for name in COEFFICIENT_NAMES:
            check(math.isfinite(getattr(self, name)), f"{name} must be finite")
        positive("u", self.u)
        check(self.u <= MAX_SPEED, f"u = {self.u:g} exceeds {MAX_SPEED:g} (normalized: 1 is the "
              "design speed)")
        # a physical body (Eqs. 19-20): positive mass and inertia, added mass that adds to
        # them; Y_rdot and N_vdot may have either sign (nps-auv-ii has Y_rdot > 0)
        for name, sign in PHYSICAL_SIGNS:
            value = getattr(self, name)
            check(value > 0 if sign > 0 else value <= 0,
                  f"{name} = {value:g} must be {'> 0' if sign > 0 else '<= 0'} (a physical "
                  f"body: {PHYSICAL_REASON[name]})")
        c = self.as_array()  # once: a drawn vehicle is checked for every episode
        m11, m12, m21, m22 = core.mass_matrix(c)
        check(m11 > 0 and m11 * m22 - m12 * m21 > 0,
              "the mass matrix of Eqs. (19)-(20) must be positive definite")
        b11, b12, b21, b22 = core.model_matrices(c)[4:]
        check(all(math.isfinite(x) for x in (b11, b12, b21, b22)),
              "the rudder matrix b of Eqs. (21)-(22) overflows (rudder derivatives too large "
              "for the mass matrix)")
        if self.single_rudder:
            check(b11 != 0 or b21 != 0, "the stern rudder derivatives are both zero: the "
                  "vehicle cannot steer")
        else:
            b = np.array([[b11, b12], [b21, b22]])
            det = np.linalg.det(b)
            check(abs(det) > 1e-12 * np.abs(b).max() ** 2,
                  "the rudder matrix b is singular (the two rudders act alike)")
            with np.errstate(all="ignore"):  # the laws invert b (G = b⁻¹/u²)
                usable = bool(np.all(np.isfinite(np.linalg.inv(b) / self.u ** 2)))
            check(usable, "the rudder matrix b cannot be inverted in floating point (rudder "
                  "derivatives too small)")

    @classmethod
    def refused(cls, base: Coefficients, columns: dict[str, np.ndarray]) -> np.ndarray:
        """(n,) bool: which of n coefficient sets (``base`` with each named field replaced by
        its column of n values) ``__post_init__`` refuses, all at once; the same checks, on
        the same arithmetic (the kernel's own model functions, run on columns)."""
        n = len(next(iter(columns.values()))) if columns else 1
        table = np.empty((len(COEFFICIENT_NAMES), n))
        for i, name in enumerate(COEFFICIENT_NAMES):
            table[i] = np.asarray(columns[name], dtype=float) if name in columns \
                else float(getattr(base, name))
        bad = ~np.isfinite(table).all(axis=0)
        u = table[COEFFICIENT_NAMES.index("u")]
        bad |= ~((u > 0) & (u <= MAX_SPEED))  # positive("u") and the MAX_SPEED bound
        for name, sign in PHYSICAL_SIGNS:
            value = table[COEFFICIENT_NAMES.index(name)]
            bad |= ~(value > 0) if sign > 0 else ~(value <= 0)
        c = table.copy()
        if base.rudder_unit == "rad":
            c[_RUDDER_INDEX] *= math.pi / 180.0
        with np.errstate(all="ignore"):
            m11, m12, m21, m22 = getattr(core.mass_matrix, "py_func", core.mass_matrix)(c)
            bad |= ~((m11 > 0) & (m11 * m22 - m12 * m21 > 0))
            b11, b12, b21, b22 = getattr(core.model_matrices, "py_func",
                                         core.model_matrices)(c)[4:]
            single = (table[COEFFICIENT_NAMES.index("Y_delta_b")] == 0.0) \
                & (table[COEFFICIENT_NAMES.index("N_delta_b")] == 0.0)
            b = np.moveaxis(np.array([[b11, b12], [b21, b22]]), -1, 0)
            finite = np.isfinite(b).all(axis=(1, 2))
            det = np.zeros(n)
            det[finite] = np.linalg.det(b[finite]) if finite.any() else det[finite]
            two = np.abs(det) > 1e-12 * np.abs(b).max(axis=(1, 2)) ** 2
            two &= finite
            inverse = np.full(b.shape, np.nan)
            inverse[two] = np.linalg.inv(b[two]) / (u[two] ** 2)[:, None, None]
            two &= np.isfinite(inverse).all(axis=(1, 2))
            bad |= ~finite
            bad |= np.where(single, ~((b11 != 0) | (b21 != 0)), ~two)
        return bad

    @property
    def single_rudder(self) -> bool:
        """No bow rudder (Y_δb = N_δb = 0): one rudder, the stern one, steers."""
        return self.Y_delta_b == 0.0 and self.N_delta_b == 0.0

    def as_array(self) -> np.ndarray:
        """The kernel's coefficient vector: rudder derivatives per degree whatever
        ``rudder_unit`` says."""
        c = np.array([getattr(self, n) for n in COEFFICIENT_NAMES], dtype=float)
        if self.rudder_unit == "rad":
            c[_RUDDER_INDEX] *= math.pi / 180.0
        return c

    def replace(self, **changes) -> Coefficients:
        return dataclasses.replace(self, **changes)

    def scaled(self, factors: dict[str, float]) -> Coefficients:
        """Coefficients with each named one multiplied by its factor."""
        return self.replace(**{k: getattr(self, k) * f for k, f in factors.items()})

    def model_matrices(self) -> dict[str, np.ndarray]:
        """a (2×2) and b (2×2, per degree of rudder whatever ``rudder_unit``) of Eqs. (21)-(22)."""
        a11, a12, a21, a22, b11, b12, b21, b22 = core.model_matrices(self.as_array())
        return {"a": np.array([[a11, a12], [a21, a22]]), "b": np.array([[b11, b12], [b21, b22]])}


@dataclass(frozen=True)
class CrossflowDrag:
    """Cross-flow drag d1, d2 of Eqs. (19)-(20), neglected by the seed (§3.1).

    d1 = ∫ C_Dy h(ξ) (v+ξr)|v+ξr| dξ over ξ ∈ [xi_tail, xi_nose] (normalized: ρ/2 is absorbed
    by the (ρ/2)L²U² force scale), h the hull height profile in L: an ellipse of maximum
    height ``max_height``, or the piecewise-linear ``profile_height`` at ``profile_xi``.
    ``rule`` = "gauss-legendre": Gauss-Legendre quadrature with ``nodes`` points;
    "stations": the strip sum of MSS ``npsauv.m``, ``nodes`` equally spaced stations from
    xi_tail to xi_nose, both ends included, each weighted by their spacing.
    """

    enabled: bool = False
    drag_coefficient: float = 0.6
    max_height: float = 0.05
    xi_tail: float = -0.5
    xi_nose: float = 0.5
    nodes: int = 24
    profile_xi: tuple[float, ...] = ()
    profile_height: tuple[float, ...] = ()
    rule: Literal["gauss-legendre", "stations"] = "gauss-legendre"

    def __post_init__(self):
        check(self.rule in ("gauss-legendre", "stations"),
              f"rule must be 'gauss-legendre' or 'stations', got {self.rule!r}")
        positive("drag_coefficient", self.drag_coefficient)
        positive("max_height", self.max_height)
        check(self.xi_tail < self.xi_nose, "xi_tail must be below xi_nose")
        check(2 <= self.nodes <= 200, "nodes must be between 2 and 200")
        check(len(self.profile_xi) == len(self.profile_height),
              "profile_xi and profile_height need the same length")
        if self.profile_xi:
            check(len(self.profile_xi) >= 2 and bool(np.all(np.diff(self.profile_xi) > 0)),
                  "profile_xi must hold at least two increasing stations")
            check(min(self.profile_height) >= 0, "profile_height must be non-negative")

    def height(self, xi: np.ndarray) -> np.ndarray:
        if self.profile_xi:
            return np.interp(xi, self.profile_xi, self.profile_height, left=0.0, right=0.0)
        x = (2 * xi - self.xi_tail - self.xi_nose) / (self.xi_nose - self.xi_tail)
        return self.max_height * np.sqrt(np.clip(1.0 - x * x, 0.0, None))

    def quadrature(self) -> tuple[np.ndarray, np.ndarray]:
        """(ξ_q, C_Dy h(ξ_q) w_q); empty when disabled."""
        if not self.enabled:
            return np.zeros(0), np.zeros(0)
        if self.rule == "stations":  # the strip sum: sum_k C h(xi_k) w|w| dxi
            xi = np.linspace(self.xi_tail, self.xi_nose, self.nodes)
            spacing = (self.xi_nose - self.xi_tail) / (self.nodes - 1)
            return xi, self.drag_coefficient * self.height(xi) * spacing
        x, w = np.polynomial.legendre.leggauss(self.nodes)
        half = 0.5 * (self.xi_nose - self.xi_tail)
        xi = self.xi_tail + half * (x + 1.0)
        return xi, self.drag_coefficient * self.height(xi) * w * half


@dataclass(frozen=True)
class ActuatorDefaults:
    """The rudders its source gives a vehicle (``[actuators]`` of a vehicle file, SI):
    saturation at ±``limit_deg`` and a first-order servo of time constant
    ``servo_time_constant_s`` (0: none); :meth:`Vehicle.default_rudders` normalizes them."""

    limit_deg: float = field(default=30.0, metadata={"inf": True})
    servo_time_constant_s: float = 0.0

    def __post_init__(self):
        check(self.limit_deg > 0, f"limit_deg must be positive (inf for none), got "
              f"{self.limit_deg:g}")
        check(self.servo_time_constant_s >= 0, "servo_time_constant_s must be >= 0 s (0 for "
              f"no servo), got {self.servo_time_constant_s:g}")
        check(self.servo_time_constant_s == 0 or math.isfinite(self.limit_deg),
              "a servo (servo_time_constant_s > 0) needs a finite limit_deg")


@dataclass(frozen=True)
class Vehicle:
    """The truth plant: coefficients plus the cross-flow drag option, with the vehicle's
    name, its physical scale (length L in m, cruise speed U in m/s: T = L/U s) and where its
    numbers come from. ``rudders`` names the rudders that steer it; a single-rudder vehicle
    has Y_δb = N_δb = 0."""

    coefficients: Coefficients = field(default_factory=Coefficients)
    drag: CrossflowDrag = field(default_factory=CrossflowDrag)
    name: str = DEFAULT_VEHICLE
    description: str = ""
    source: str = ""
    rudders: Literal["stern and bow", "stern"] = "stern and bow"
    length_m: float = 5.3
    speed_m_per_s: float = 1.5
    actuators: ActuatorDefaults = field(default_factory=ActuatorDefaults)

    def __post_init__(self):
        positive("length_m", self.length_m)
        positive("speed_m_per_s", self.speed_m_per_s)
        check(self.coefficients.single_rudder == (self.rudders == "stern"),
              "rudders = 'stern' (a single rudder) exactly when Y_delta_b = N_delta_b = 0")

    @property
    def rudder_unit(self) -> str:
        return self.coefficients.rudder_unit

    @property
    def time_unit_s(self) -> float:
        """T = L/U in seconds."""
        return self.length_m / self.speed_m_per_s

    def default_rudders(self) -> Rudders:
        """The vehicle's ``[actuators]`` as normalized rudders. A servo without a rate limit
        (MSS's first order) gets the rate limit 2 limit/τ, the largest rate that servo reaches
        from inside ±limit, so the rate limit never binds."""
        a = self.actuators
        if a.servo_time_constant_s == 0:
            return Rudders(limit_deg=a.limit_deg)
        tau = a.servo_time_constant_s / self.time_unit_s
        return Rudders(limit_deg=a.limit_deg, rate_limit_deg_per_T=2 * a.limit_deg / tau,
                       servo_time_constant=tau)

    def check_two_rudders(self, law: str) -> None:
        """One clear line if a law that needs two independent rudders meets this vehicle."""
        if self.rudders != "stern and bow":
            raise ConfigError(f"the {law} law needs two rudders (stern and bow); vehicle "
                              f"{self.name!r} steers with a single {self.rudders} rudder "
                              "(use a heading-only law)")


# --- the vehicle library -------------------------------------------------------------

VEHICLE_KEYS = ("name", "description", "source", "rudder_unit", "rudders", "length_m",
                "speed_m_per_s", "coefficients", "drag", "actuators", "identified_from")


def library_dir():
    return resources.files("auvtrack") / "data" / "vehicles"


def library_names() -> list[str]:
    return sorted(p.name[:-5] for p in library_dir().iterdir() if p.name.endswith(".toml"))


def read_vehicle_mapping(source: str) -> tuple[dict, str]:
    """(raw mapping, label) of a library vehicle name or a vehicle file path."""
    path = Path(source)
    if source in library_names():
        text, label = (library_dir() / f"{source}.toml").read_text(encoding="utf-8"), source
    elif path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"{source}: no such vehicle file")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{source}: cannot read the vehicle file ({e})") from None
        label = str(path)
    else:
        raise ConfigError(f"unknown vehicle {source!r} (library: {', '.join(library_names())};"
                          " or give a .toml file)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: invalid TOML: {e}") from None
    data.setdefault("name", Path(label).stem)  # a file without a name: its file's stem
    return data, label


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def vehicle_from_mapping(data: dict, label: str) -> Vehicle:
    """A vehicle from a file's mapping: ``rudder_unit`` sits at the top of the file and
    applies to the ``[coefficients]`` table."""
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: a vehicle must be a table")
    unknown = [k for k in data if k not in VEHICLE_KEYS]
    if unknown:
        raise ConfigError(f"{label}: unknown vehicle key {unknown[0]!r} "
                          f"(allowed: {', '.join(VEHICLE_KEYS)})")
    data = copy.deepcopy(data)
    if not isinstance(data.pop("identified_from", {}), dict):  # provenance (auvtrack identify)
        raise ConfigError(f"{label}: identified_from must be a table")
    coefficients = data.get("coefficients", {})
    if not isinstance(coefficients, dict):
        raise ConfigError(f"{label}: coefficients must be a table")
    if "rudder_unit" in coefficients:
        raise ConfigError(f"{label}: rudder_unit belongs at the top of the vehicle, not in "
                          "[coefficients]")
    unit = data.pop("rudder_unit", None)
    coefficients["rudder_unit"] = "deg" if unit is None else unit
    data["coefficients"] = coefficients
    vehicle = build(Vehicle, data, label)
    if unit is None:  # required (a per-degree reading is 57 times the per-radian one)
        raise ConfigError(f"{label}: rudder_unit is required: \"deg\" or \"rad\", the unit "
                          "the rudder derivatives are given per")
    return vehicle


def load_vehicle(source: str = DEFAULT_VEHICLE, overrides: dict | None = None) -> Vehicle:
    """A library vehicle (``auvtrack vehicles``) or a vehicle file, with a mapping of
    overrides (e.g. ``{"coefficients": {"Y_v": -0.12}}``, values in the file's units)."""
    data, label = read_vehicle_mapping(source)
    if overrides:
        data = _merge(data, overrides)
    return vehicle_from_mapping(data, label)


def vehicle_mapping_for_scenario(value, label: str) -> tuple[dict, dict]:
    """(library mapping, mapping with the scenario's changes) of a scenario's ``vehicle``:
    a name or path (string), or a table with an optional ``base`` (name or path, default
    the seed vehicle) and changes of its keys."""
    if isinstance(value, str):
        base = read_vehicle_mapping(value)[0]
        return base, base
    if not isinstance(value, dict):
        raise ConfigError(f"{label}: vehicle must be a library name, a file, or a table")
    table = dict(value)
    base = table.pop("base", DEFAULT_VEHICLE)
    if not isinstance(base, str):
        raise ConfigError(f"{label}: vehicle.base must be a library name or a file")
    base_map = read_vehicle_mapping(base)[0]
    return base_map, _merge(base_map, table)


def describe_library() -> list[tuple[str, str]]:
    out = []
    for name in library_names():
        v = load_vehicle(name)
        out.append((name, f"{v.description} [rudders: {v.rudders}; rudder derivatives per "
                          f"{v.rudder_unit}; L = {v.length_m:g} m, U = {v.speed_m_per_s:g} m/s]"))
    return out
