"""Distributions of the uncertain quantities, drawn from a counter-based generator.

Draw ``j`` of quantity ``key`` in run ``i`` of a campaign with seed ``s`` is a function of
(s, key, i, j) only (splitmix64, as the kernel's sensor noise): the same numbers whatever
the chunking, the worker count or the machine, computed for a whole chunk at once. Keys
have their own streams, so adding a quantity to a spec leaves the others' draws as they
were, and two specs with the same seed (say, two controllers) see the same plants.

Spec tables (values in the units of the quantity):

* ``{dist = "normal", mean = M, std = S}`` or ``{dist = "normal", rel_std = R}`` (mean: the
  base value, std: R·|base|); optional ``min``/``max`` truncate (by inverse CDF);
* ``{dist = "uniform", low = A, high = B}`` or ``{dist = "uniform", rel_low = a, rel_high = b}``
  (base·(1 + U(a, b)));
* ``{dist = "loguniform", low = A, high = B}`` (0 < A < B);
* ``{dist = "choice", values = [...], weights = [...]}`` (weights optional);
* ``{dist = "mvnormal", keys = [K1, K2, ...], mean = [...], cov = [[...], ...]}``: several
  quantities drawn together, correlated (``mean`` optional: the base values). It is a table
  of its own, ``[uncertain.NAME]``, NAME only a label; each key keeps its own stream of
  uniforms, turned into independent N(0, 1) draws z (inverse CDF) and then into
  mean + C z with C the Cholesky factor of ``cov`` (symmetric positive definite).

Every number must be finite (an infinite bound would draw inf or NaN).
"""
from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from auvtrack.schema import ConfigError
from auvtrack.core.rng import mix64

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1, _M2 = np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


def _mix(z: np.ndarray) -> np.ndarray:
    return mix64(z)  # the sensor noise's mixer (splitmix64 finalizer)


def uniforms(seed: int, key: str, runs: np.ndarray, draw: int = 0) -> np.ndarray:
    """Uniform numbers in (0, 1), one per run, for draw ``draw`` of quantity ``key``."""
    return uniform_table(seed, (key,), runs, draw)[0]


def uniform_table(seed: int, keys, runs: np.ndarray, draw: int = 0) -> np.ndarray:
    """(len(keys), runs) :func:`uniforms` of every quantity of ``keys`` in one pass."""
    with np.errstate(over="ignore"):
        k = np.array([zlib.crc32(key.encode()) for key in keys], np.uint64)[:, None]
        z = _mix(np.full((1, 1), np.uint64(seed), np.uint64) * _GOLDEN + k)
        z = _mix(z ^ (np.asarray(runs, np.uint64).reshape(1, -1) * _M1))
        z = _mix(z + np.uint64(2 * draw + 1))
    return ((z >> np.uint64(11)).astype(np.float64) + 0.5) / 9007199254740992.0


@dataclass(frozen=True)
class Normal:
    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def sample(self, u: np.ndarray) -> np.ndarray:
        if self.std == 0.0:
            return np.full(u.shape, self.mean)
        a, b = ndtr((self.low - self.mean) / self.std), ndtr((self.high - self.mean) / self.std)
        return self.mean + self.std * ndtri(a + u * (b - a))


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def sample(self, u: np.ndarray) -> np.ndarray:
        return self.low + (self.high - self.low) * u


@dataclass(frozen=True)
class LogUniform:
    low: float
    high: float

    def sample(self, u: np.ndarray) -> np.ndarray:
        return np.exp(math.log(self.low) + (math.log(self.high) - math.log(self.low)) * u)


@dataclass(frozen=True)
class Choice:
    values: tuple
    weights: tuple[float, ...]

    def sample(self, u: np.ndarray) -> np.ndarray:
        """Index of the chosen value (the values themselves: ``values[index]``)."""
        edges = np.cumsum(self.weights) / sum(self.weights)
        return np.minimum(np.searchsorted(edges, u, side="right"), len(self.values) - 1)


@dataclass(frozen=True)
class MVNormal:
    """A multivariate normal of the quantities ``keys`` (mean, covariance in their units)."""

    keys: tuple[str, ...]
    mean: tuple[float, ...]
    cov: tuple[tuple[float, ...], ...]

    @property
    def cholesky(self) -> np.ndarray:
        return np.linalg.cholesky(np.array(self.cov))

    def sample(self, u: np.ndarray) -> np.ndarray:
        """(len(keys), runs) draws from (len(keys), runs) uniforms, one row per key:
        mean + C·Φ⁻¹(u), C C^T = cov."""
        z = ndtri(np.asarray(u, float).reshape(len(self.keys), -1))
        return np.array(self.mean)[:, None] + self.cholesky @ z


@dataclass(frozen=True)
class Component:
    """Quantity ``index`` of a joint distribution (drawn with the others, never alone)."""

    joint: MVNormal
    index: int

    @property
    def mean(self) -> float:
        return self.joint.mean[self.index]

    @property
    def std(self) -> float:
        return math.sqrt(self.joint.cov[self.index][self.index])


ALLOWED = {
    "normal": {"mean", "std", "rel_std", "min", "max"},
    "uniform": {"low", "high", "rel_low", "rel_high"},
    "loguniform": {"low", "high"},
    "choice": {"values", "weights"},
}
JOINT = {"mvnormal": {"keys", "mean", "cov"}}


def _number(table: dict, name: str, where: str) -> float:
    """A finite number: an infinite bound or mean would draw inf or NaN (a normal without a
    bound: leave ``min``/``max`` out)."""
    v = table[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        hint = " (leave it out for no bound)" if name in ("min", "max") else ""
        raise ConfigError(f"{where}: {name} must be a finite number, got {v!r}{hint}")
    return float(v)


def _finite(values: tuple[float, ...], what: str, where: str) -> None:
    """Bounds computed from finite inputs that still overflow (base · (1 + 1e308))."""
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{where}: {what} must be finite, got "
                          f"{', '.join(repr(v) for v in values)}")


def _need(table: dict, names: tuple[str, ...], where: str, form: str) -> list[float]:
    missing = [n for n in names if n not in table]
    if missing:
        raise ConfigError(f"{where}: missing {missing[0]!r} ({form})")
    return [_number(table, n, where) for n in names]


def _base_number(base, where: str) -> float:
    if isinstance(base, bool) or not isinstance(base, (int, float)) or not math.isfinite(base):
        raise ConfigError(f"{where}: a relative distribution needs a finite number as base "
                          f"value, the base scenario has {base!r}")
    return float(base)


def _normal(t: dict, base, where: str) -> Normal:
    if "rel_std" in t:
        if "mean" in t or "std" in t:
            raise ConfigError(f"{where}: give either rel_std or mean and std")
        b = _base_number(base, where)
        mean, std = b, _number(t, "rel_std", where) * abs(b)
    else:
        mean, std = _need(t, ("mean", "std"), where, "normal needs mean and std, or rel_std")
    low = _number(t, "min", where) if "min" in t else -math.inf
    high = _number(t, "max", where) if "max" in t else math.inf
    if not (std >= 0 and math.isfinite(std)):
        raise ConfigError(f"{where}: the standard deviation must be a finite number >= 0, "
                          f"got {std!r}")
    if not (low < high and low <= mean + 8 * std and high >= mean - 8 * std):
        raise ConfigError(f"{where}: min/max leave (almost) no probability")
    return Normal(mean, std, low, high)


def _uniform(t: dict, base, where: str) -> Uniform:
    if "rel_low" in t or "rel_high" in t:
        if "low" in t or "high" in t:
            raise ConfigError(f"{where}: give either low and high or rel_low and rel_high")
        b = _base_number(base, where)
        lo, hi = _need(t, ("rel_low", "rel_high"), where, "uniform relative form")
        low, high = sorted((b * (1 + lo), b * (1 + hi)))
        if lo > hi:
            raise ConfigError(f"{where}: need rel_low <= rel_high")
    else:
        low, high = _need(t, ("low", "high"), where, "uniform needs low and high")
        if low > high:
            raise ConfigError(f"{where}: need low <= high")
    _finite((low, high, high - low), "low, high and high - low", where)
    return Uniform(low, high)


def _loguniform(t: dict, base, where: str) -> LogUniform:
    low, high = _need(t, ("low", "high"), where, "loguniform needs low and high")
    if not 0 < low <= high:
        raise ConfigError(f"{where}: need 0 < low <= high")
    return LogUniform(low, high)


def _choice(t: dict, base, where: str) -> Choice:
    values = t.get("values")
    if not isinstance(values, list) or not values:
        raise ConfigError(f"{where}: choice needs a non-empty list 'values'")
    weights = t.get("weights", [1.0] * len(values))
    if (not isinstance(weights, list) or len(weights) != len(values)
            or not all(isinstance(w, (int, float)) and not isinstance(w, bool)
                       and math.isfinite(w) and w >= 0 for w in weights)
            or not 0 < sum(weights) < math.inf):
        raise ConfigError(f"{where}: weights must be {len(values)} finite non-negative "
                          "numbers, not all zero")
    return Choice(tuple(values), tuple(float(w) for w in weights))


_PARSERS = {"normal": _normal, "uniform": _uniform, "loguniform": _loguniform,
            "choice": _choice}


def parse(table, base, where: str):
    """A distribution from its spec table; ``base`` is the base scenario's value."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table like {{dist = \"normal\", rel_std = 0.1}}")
    kind = table.get("dist")
    if isinstance(kind, str) and kind in JOINT:
        raise ConfigError(f"{where}: dist = {kind!r} draws several quantities: give it a "
                          f"table of its own, [uncertain.NAME] with keys = [...]")
    if not isinstance(kind, str) or kind not in ALLOWED:
        raise ConfigError(f"{where}: dist must be one of {', '.join(ALLOWED)}, got {kind!r}")
    unknown = sorted(set(table) - ALLOWED[kind] - {"dist"})
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} for dist = {kind!r} "
                          f"(allowed: {', '.join(sorted(ALLOWED[kind]))})")
    return _PARSERS[kind](table, base, where)


def _numbers(value, size: int, what: str, where: str) -> list[float]:
    if (not isinstance(value, list) or len(value) != size
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                   for x in value)):
        raise ConfigError(f"{where}: {what} must be a list of {size} finite numbers, got "
                          f"{value!r}")
    return [float(x) for x in value]


def joint_keys(table: dict, where: str) -> list[str]:
    """The quantities a joint table names (checked: a non-empty list of distinct strings)."""
    unknown = sorted(set(table) - JOINT["mvnormal"] - {"dist"})
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} for dist = 'mvnormal' "
                          f"(allowed: {', '.join(sorted(JOINT['mvnormal']))})")
    keys = table.get("keys")
    if (not isinstance(keys, list) or not keys
            or not all(isinstance(k, str) and k for k in keys)):
        raise ConfigError(f"{where}: keys must be a non-empty list of quantity names, e.g. "
                          f"[\"coefficients.Y_v\", \"coefficients.N_r\"], got {keys!r}")
    twice = [k for k in keys if keys.count(k) > 1]
    if twice:
        raise ConfigError(f"{where}: keys names {twice[0]!r} twice")
    return list(keys)


def parse_joint(table: dict, bases: list, where: str) -> MVNormal:
    """A multivariate normal from its table; ``bases``: the base values of its keys (the
    mean when none is given)."""
    keys = joint_keys(table, where)
    k = len(keys)
    if "mean" in table:
        mean = _numbers(table["mean"], k, "mean", where)
    else:
        mean = [_base_number(b, f"{where}: {key}") for b, key in zip(bases, keys)]
    rows = table.get("cov")
    if not isinstance(rows, list) or len(rows) != k:
        raise ConfigError(f"{where}: cov must be a {k}×{k} matrix (a list of {k} rows of "
                          f"{k} numbers), got {rows!r}")
    cov = np.array([_numbers(r, k, f"cov row {i + 1}", where) for i, r in enumerate(rows)])
    var = np.diag(cov)
    if not np.all(var > 0):
        i = int(np.argmin(var))
        raise ConfigError(f"{where}: cov is not positive definite (the variance of {keys[i]} "
                          f"is {float(var[i])!r}; a quantity known exactly: leave it out of keys)")
    scale = np.sqrt(np.outer(var, var))
    asym = np.abs(cov - cov.T) / scale
    if np.any(asym > 1e-9):
        i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
        raise ConfigError(f"{where}: cov is not symmetric (row {i + 1} column {j + 1}: "
                          f"{float(cov[i, j])!r}, row {j + 1} column {i + 1}: {float(cov[j, i])!r})")
    cov = 0.5 * (cov + cov.T)
    eig = np.linalg.eigvalsh(cov / scale)  # of the correlation matrix: free of the units
    try:
        np.linalg.cholesky(cov)
        ok = eig.min() > 1e-12
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        raise ConfigError(f"{where}: cov is not positive definite (the smallest eigenvalue of "
                          f"its correlation matrix is {eig.min():.3g}: some quantities are "
                          "exact combinations of the others)")
    return MVNormal(tuple(keys), tuple(mean), tuple(tuple(float(x) for x in r) for r in cov))
