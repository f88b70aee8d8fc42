"""What is tuned and what is minimized: the gains' box (``KEY=LOW:HIGH[:log]``) and the
objective (``METRIC[:STAT]`` over the runs that did not fail)."""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import warnings
from dataclasses import dataclass

import numpy as np

from auvtrack.campaign import aggregate as agg
from auvtrack.config.scenarios import apply_override
from auvtrack.config.spec import METRIC_NAMES, CampaignSpec, from_data
from auvtrack.control.laws import SPRWarning
from auvtrack.model import keys
from auvtrack.schema import ConfigError

SCALES = ("linear", "log")
STATS = "mean, median, max, pNN (a percentile, 0 < NN < 100) or cvarNN (the mean of the " \
        "worst 100 - NN %)"
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


@dataclass(frozen=True)
class Gain:
    """One tuned quantity: a ``--set`` key, its box [low, high] and the scale it is searched
    on (``log``: uniform in log(value), for gains spanning decades)."""

    key: str
    low: float
    high: float
    scale: str = "linear"

    @property
    def log(self) -> bool:
        return self.scale == "log"

    def text(self) -> str:
        tail = ":log" if self.log else ""
        return f"{self.key}={self.low!r}:{self.high!r}{tail}"


def parse_gain(text: str, option: str = "--gain") -> Gain:
    """``KEY=LOW:HIGH`` or ``KEY=LOW:HIGH:log`` (``:linear``, the default, may be written)."""
    where = f"{option} {text!r}"
    if "=" not in text:
        raise ConfigError(f"{where}: expected KEY=LOW:HIGH or KEY=LOW:HIGH:log")
    key, box = text.split("=", 1)
    key = keys.check_key(key, where)
    parts = box.strip().split(":")
    scale = "linear"
    if len(parts) == 3:
        scale = parts.pop().strip()
        if scale not in SCALES:
            raise ConfigError(f"{where}: scale {scale!r} is neither linear nor log")
    if len(parts) != 2 or not all(re.fullmatch(_NUMBER, p.strip()) for p in parts):
        raise ConfigError(f"{where}: expected KEY=LOW:HIGH with two numbers (and :log for a "
                          "log scale)")
    low, high = (float(p) for p in parts)
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ConfigError(f"{where}: LOW and HIGH must be finite")
    if not low < high:
        raise ConfigError(f"{where}: LOW must be below HIGH (got {low:g} >= {high:g})")
    if scale == "log" and low <= 0:
        raise ConfigError(f"{where}: a log scale needs LOW > 0 (got {low:g})")
    return Gain(key, low, high, scale)


@dataclass(frozen=True)
class Objective:
    """A statistic of one metric over the runs that held (did not fail), to minimize."""

    metric: str
    stat: str = "mean"

    @property
    def name(self) -> str:
        """Column name: the metric (with its unit) and the statistic."""
        return f"{self.metric}_{self.stat}"

    def text(self) -> str:
        return f"{self.metric}:{self.stat}"

    def of(self, values: np.ndarray) -> float:
        """The statistic of the finite ``values`` (NaN when there is none)."""
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return math.nan
        if self.stat == "mean":
            return float(v.mean())
        if self.stat == "median":
            return float(np.median(v))
        if self.stat == "max":
            return float(v.max())
        level = float(self.stat[4:] if self.stat.startswith("cvar") else self.stat[1:])
        if self.stat.startswith("cvar"):
            return agg.cvar(v, level / 100.0)
        return float(np.quantile(v, level / 100.0))


def parse_objective(text: str, option: str = "--objective") -> Objective:
    """``METRIC`` (its mean) or ``METRIC:STAT``."""
    metric, _, stat = text.strip().partition(":")
    metric, stat = metric.strip(), (stat.strip() or "mean")
    if metric not in METRIC_NAMES:
        raise ConfigError(f"{option} {text!r}: unknown metric {metric!r} (allowed: "
                          f"{', '.join(METRIC_NAMES)})")
    m = re.fullmatch(r"(p|cvar)(\d+(?:\.\d+)?)", stat)
    if stat not in ("mean", "median", "max") and not (m and 0 < float(m.group(2)) < 100):
        raise ConfigError(f"{option} {text!r}: unknown statistic {stat!r} (allowed: {STATS})")
    return Objective(metric, stat)


def check_gains(spec: CampaignSpec, gains: list[Gain] | tuple[Gain, ...]) -> tuple[Gain, ...]:
    """The gains, checked against the spec: each key resolves in its base scenario, LOW and
    HIGH are values it accepts, no two gains and no gain and uncertain input set the same
    value. One line otherwise."""
    gains = tuple(gains)
    if not gains:
        raise ConfigError("--gain: give at least one gain to tune (KEY=LOW:HIGH)")
    taken = [(f"[uncertain] {u.key}", u.paths) for u in spec.uncertain]
    for g in gains:
        where = f"--gain {g.text()}"
        targets = keys.targets(spec.base, g.key, where)
        for other, other_paths in taken:
            both = keys.overlap(other_paths, targets)
            if both:
                raise ConfigError(f"{where}: {both} is also set by {other}")
        value_of(spec.base, g.key, where)
        for value in (g.low, g.high):
            candidate_spec(spec, {g.key: value}, where)
        taken.append((f"--gain {g.key}", targets))
    corner = candidate_spec(spec, {g.key: g.low for g in gains})
    try:  # the tuned spec, written out, loads as any spec file does
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SPRWarning)
            from_data(copy.deepcopy(corner.data), spec.label, spec.runs, spec.chunk_runs)
    except ConfigError as e:
        raise ConfigError(f"--gain: the spec with the gains set does not load: {e}") from None
    return gains


def value_of(base, key: str, where: str):
    """The base scenario's value of a gain key (its untuned value): a number, or the list
    of numbers a key of several values (``controller.lambda``, both channels) holds."""
    values = []
    for p in keys.targets(base, key, where):
        v = keys.get_value(base, p, where)
        values.extend(v if isinstance(v, tuple) else [v])
    if not values or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                             for v in values):
        raise ConfigError(f"{where}: {key} is not a number in the scenario (it is "
                          f"{keys.get_value(base, keys.targets(base, key, where)[0])!r})")
    return float(values[0]) if len(set(values)) == 1 else [float(v) for v in values]


def candidate_spec(spec: CampaignSpec, gains: dict[str, float], where: str = "") -> CampaignSpec:
    """``spec`` with each gain key set to its value in the base scenario (as ``--set``
    would), validated: the same drawn runs (seed, runs) as ``spec``. The base scenario is
    changed in place of being rebuilt (``keys.apply``, validated as a scenario file is) and
    the spec's data beside it, so its hash is the hash of the spec written out with these
    values (what :func:`~auvtrack.config.spec.load_spec` of the tuned spec gives)."""
    if not gains:
        return spec
    try:
        data = copy.deepcopy(_written_out(spec, tuple(gains)))
        changes = {}
        for key, value in gains.items():
            for path in keys.mapping_targets(data["scenario"], key, key):
                raw = keys.raw_at(data["scenario"], path.split("."))  # a list: every entry, its form kept
                keys.set_path(data["scenario"], path, [float(value)] * len(raw)
                              if isinstance(raw, list) else float(value), key)
            for path in keys.targets(spec.base, key, key):
                current = keys.get_value(spec.base, path, key)  # a list: every entry
                changes[path] = (float(value),) * len(current) if isinstance(current, tuple) \
                    else float(value)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SPRWarning)
            base = keys.apply(spec.base, changes, spec.label)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}" if where else str(e)) from None
    return dataclasses.replace(spec, data=data, base=base)


_WRITTEN_OUT: dict = {}


def _written_out(spec: CampaignSpec, gain_keys: tuple[str, ...]) -> dict:
    """The spec's data with the lists the keys index written out in full (``lambda = 5``
    becomes ``[5.0, 5.0]``, as ``--set controller.lambda.0=...`` does), once per spec."""
    cache_key = (spec.sha256, gain_keys)
    if cache_key not in _WRITTEN_OUT:
        data = copy.deepcopy(spec.data)
        for key in gain_keys:
            path = keys.targets(spec.base, key, key)[0]
            value = keys.get_value(spec.base, path, key)
            apply_override(data["scenario"], key, value, key)
        if len(_WRITTEN_OUT) > 32:
            _WRITTEN_OUT.clear()
        _WRITTEN_OUT[cache_key] = data
    return _WRITTEN_OUT[cache_key]


def with_overrides(spec: CampaignSpec, overrides: list[str] | tuple[str, ...]) -> CampaignSpec:
    """``spec`` with ``KEY=VALUE`` overrides of its base scenario (``--set``), e.g. a
    shorter ``settings.t_final`` for a quicker study; the tuned spec keeps them."""
    if not overrides:
        return spec
    from auvtrack.config.scenarios import parse_override

    data = copy.deepcopy(spec.data)
    for text in overrides:
        key, value = parse_override(text)
        apply_override(data["scenario"], key, value, text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        return from_data(data, spec.label, spec.runs, spec.chunk_runs)
