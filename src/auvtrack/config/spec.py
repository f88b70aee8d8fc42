"""Campaign specs (TOML): a base scenario, the uncertain quantities, the failure test.

::

    name = "mc-ct"
    description = "computed torque under 10 % coefficient uncertainty"
    scenario = "seed-ct-dist10"     # built-in name, a scenario file (relative to this
                                    # spec), or an inline [scenario] table
    set = ["settings.t_final=20"]   # overrides of the base scenario, as --set
    runs = 1000
    seed = 1
    chunk_runs = 250                # runs per results chunk (resume granularity)
    series_interval_T = 0.5         # time series saved every 0.5 T (0: none)

    [failure]                       # besides a verdict other than "stable":
    tail_rms_error_y_L = 0.5        # a metric above its bound is a failure

    [uncertain]                     # one distribution per quantity (see distributions)
    coefficients.hydrodynamic = { dist = "normal", rel_std = 0.1 }  # each Y_*, N_* alone
    u = { dist = "uniform", low = 0.8, high = 1.2 }
    disturbance.channel = { dist = "choice", values = ["bow", "stern", "both"] }

    [uncertain.identified]          # correlated: a multivariate normal (NAME: a label)
    dist = "mvnormal"
    keys = ["coefficients.N_r", "coefficients.N_delta_s"]
    mean = [-0.0042, -0.0033]       # optional: the base values
    cov = [[1e-8, 5e-9], [5e-9, 4e-8]]

Keys of [uncertain] are scenario paths (see ``paths``); two keys may not set the same
value (``u`` and ``vehicle.coefficients.u``), except that a key overrides its group. A
choice's values are checked against the quantity's type when the spec is read. The
sensor-noise stream of run i is (seed, i), and every random input of run i depends only
on (seed, key, i).
"""
from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.control.laws import SPRWarning
from auvtrack.core import sim as core
from auvtrack.model.disturbances import HYDRODYNAMIC
from auvtrack.config.scenarios import (apply_override, from_mapping, parse_override, read_source,
                         read_text)
from auvtrack.engine.simulate import Scenario, Settings, metrics_from
from auvtrack.model import distributions

from auvtrack.model import keys as paths
TOP_KEYS = ("name", "description", "scenario", "set", "runs", "seed", "chunk_runs",
            "series_interval_T", "failure", "uncertain")
GROUPS = {"coefficients.hydrodynamic": tuple(f"coefficients.{n}" for n in HYDRODYNAMIC)}
FORBIDDEN = ("settings", "noise.seed", "name", "description")
METRIC_NAMES = tuple(k for k, v in metrics_from(np.zeros(core.N_METRICS), 0, 1.0,
                                                Settings()).items()
                     if k not in ("verdict", "reason"))
DEFAULT_CHUNK_RUNS = 250
MAX_SEED = 2 ** 63 - 1


@dataclass(frozen=True)
class Uncertain:
    """One uncertain input: its spec key, the scenario paths it sets, its distribution."""

    key: str
    paths: tuple[str, ...]
    dist: Any

    @property
    def categorical(self) -> bool:
        return isinstance(self.dist, distributions.Choice)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign. ``data`` is its canonical content (hashed, and sent to Dask
    workers); ``runs`` and ``chunk_runs`` only say how much and in what pieces."""

    name: str
    description: str
    label: str
    data: dict
    base: Scenario
    uncertain: tuple[Uncertain, ...]
    failure: tuple[tuple[str, float], ...]
    seed: int
    runs: int
    chunk_runs: int
    save_every: int

    @property
    def hash(self) -> str:
        return spec_hash(self.data)

    @property
    def sha256(self) -> str:
        """sha256 of the canonical content (``hash`` is its first 16 digits)."""
        return spec_sha256(self.data)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(u.key for u in self.uncertain)

    def transport(self) -> dict:
        """Plain data from which :func:`from_data` rebuilds this spec (for workers)."""
        return {"data": self.data, "label": self.label, "runs": self.runs,
                "chunk_runs": self.chunk_runs}

    def with_options(self, runs: int | None = None, seed: int | None = None,
                     chunk_runs: int | None = None) -> CampaignSpec:
        """The spec with command-line overrides (a new seed is a new campaign)."""
        data = copy.deepcopy(self.data)
        if seed is not None:
            data["seed"] = seed
        return from_data(data, self.label, runs if runs is not None else self.runs,
                         chunk_runs if chunk_runs is not None else self.chunk_runs)

    def chunks(self) -> list[tuple[int, int]]:
        """[start, stop) run ranges of the results chunks."""
        c = self.chunk_runs
        return [(s, min(s + c, self.runs)) for s in range(0, self.runs, c)]

    def draw(self, runs: np.ndarray) -> dict[str, np.ndarray]:
        """Each input's values for the given run indices (choice: the value's index)."""
        runs = np.asarray(runs, dtype=np.int64)
        table = distributions.uniform_table(self.seed, [u.key for u in self.uncertain], runs)
        rows = {u.key: row for u, row in zip(self.uncertain, table)}
        joint: dict[str, np.ndarray] = {}  # the quantities of multivariate normals, together
        for u in self.uncertain:
            if isinstance(u.dist, distributions.Component) and u.key not in joint:
                keys = u.dist.joint.keys
                joint.update(zip(keys, u.dist.joint.sample(np.array([rows[k] for k in keys]))))
        return {u.key: joint[u.key] if u.key in joint else u.dist.sample(rows[u.key])
                for u in self.uncertain}

    def scenario(self, run: int, values: dict[str, Any]) -> Scenario:
        """The base scenario with run ``run``'s drawn inputs."""
        changes = {}
        for u in self.uncertain:
            v = values[u.key]
            v = u.dist.values[int(v)] if u.categorical else float(v)
            for p in u.paths:
                changes[p] = v
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SPRWarning)  # shown once, for the base
            return paths.apply(self.base, changes, f"{self.label}: run {run}")

    def scenarios(self, runs: np.ndarray, values: dict | None = None) -> list[Scenario]:
        """Each run's scenario (``values``: ``draw(runs)``, drawn here if not given)."""
        values = self.draw(runs) if values is None else values
        return [self.scenario(int(r), {k: v[i] for k, v in values.items()})
                for i, r in enumerate(runs)]

    def is_failure(self, verdicts: np.ndarray, metrics: dict[str, np.ndarray]) -> np.ndarray:
        """Verdict not "stable", or a metric above its bound."""
        failed = np.asarray(verdicts) != "stable"
        for name, bound in self.failure:
            with np.errstate(invalid="ignore"):
                failed |= np.asarray(metrics[name]) > bound
        return failed


def spec_sha256(data: dict) -> str:
    """sha256 of what determines the results (not the name, description, runs or chunks)."""
    content = {k: v for k, v in data.items() if k not in ("name", "description")}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def spec_hash(data: dict) -> str:
    return spec_sha256(data)[:16]


def _flatten(table: dict, prefix: str = "") -> dict[str, Any]:
    """Nested [uncertain] tables to dotted keys, stopping at a table with ``dist``."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and "dist" not in v:
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _integer(data: dict, key: str, default: int, low: int, label: str) -> int:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= MAX_SEED:
        raise ConfigError(f"{label}: {key} must be an integer >= {low}, got {v!r}")
    return v


def _base_mapping(data: dict, label: str, folder: Path | None) -> dict:
    """The base scenario as a raw mapping, overrides applied."""
    src = data.get("scenario")
    if isinstance(src, dict):
        mapping = copy.deepcopy(src)
    elif isinstance(src, str):
        path = Path(src)
        if folder is not None and not path.is_absolute() and (folder / path).exists():
            src = str(folder / path)
        mapping, _ = read_source(src)
        mapping = copy.deepcopy(mapping)
    else:
        raise ConfigError(f"{label}: scenario must be a built-in name, a scenario file or a "
                          "[scenario] table")
    overrides = data.get("set", [])
    if not isinstance(overrides, list) or not all(isinstance(s, str) for s in overrides):
        raise ConfigError(f"{label}: set must be a list of \"KEY=VALUE\" strings")
    for text in overrides:
        path, value = parse_override(text)
        apply_override(mapping, path, value, text)
    return mapping


def _uncertain(table, base: Scenario, label: str) -> tuple[Uncertain, ...]:
    if not isinstance(table, dict):
        raise ConfigError(f"{label}: [uncertain] must be a table of distributions")
    flat = _flatten(table)
    joints = {k: v for k, v in flat.items()
              if isinstance(v, dict) and isinstance(v.get("dist"), str)
              and v["dist"] in distributions.JOINT}
    flat = {k: v for k, v in flat.items() if k not in joints}
    components: dict[str, str] = {}  # quantity of a joint distribution: the joint's name
    for name, joint in joints.items():
        where = f"{label}: [uncertain.{name}]"
        for key in distributions.joint_keys(joint, where):
            if key in GROUPS:
                raise ConfigError(f"{where}: keys: {key} is a group; name its quantities one "
                                  "by one")
            if key in components or key in flat:
                other = f"[uncertain.{components[key]}]" if key in components else "[uncertain]"
                raise ConfigError(f"{where}: {key} is drawn twice (also in {other})")
            components[key] = name
    explicit = {paths.canonical(k) for k in [*flat, *components] if k not in GROUPS}
    expanded: dict[str, Any] = {}
    for key, dist in flat.items():  # groups first: an explicit key overrides its group
        for k in GROUPS.get(key, ()):
            if paths.canonical(k) not in explicit:
                expanded[k] = dist
    expanded.update({k: v for k, v in flat.items() if k not in GROUPS})
    out: list[Uncertain] = []
    for key, table in sorted(expanded.items()):  # one order, however the spec is written
        where = f"{label}: [uncertain] {key}"
        targets = _targets(base, key, where, [(u.key, u.paths) for u in out], label)
        base_value = paths.get_value(base, targets[0], where)
        dist = distributions.parse(table, base_value, where)
        _check_values(base, targets, dist, where)
        out.append(Uncertain(key, targets, dist))
    for name, joint in sorted(joints.items()):
        where = f"{label}: [uncertain.{name}]"
        keys = distributions.joint_keys(joint, where)
        targets: list[tuple[str, ...]] = []
        for key in keys:
            taken = [(u.key, u.paths) for u in out] + list(zip(keys, targets))
            targets.append(_targets(base, key, f"{where}: {key}", taken, label))
        dist = distributions.parse_joint(
            joint, [paths.get_value(base, t[0], where) for t in targets], where)
        for i, (key, t) in enumerate(zip(keys, targets)):
            component = distributions.Component(dist, i)
            _check_values(base, t, component, f"{where}: {key}")
            out.append(Uncertain(key, t, component))
    return tuple(sorted(out, key=lambda u: u.key))


def _targets(base: Scenario, key: str, where: str, taken: list, label: str) -> tuple[str, ...]:
    """The scenario paths an uncertain key sets, checked against those of the keys before
    it (``taken``: (key, paths) pairs)."""
    full = paths.canonical(key)
    if any(full == f or full.startswith(f + ".") for f in FORBIDDEN):
        raise ConfigError(f"{where}: cannot be uncertain (it is not a physical quantity)")
    if full.startswith("disturbances.") and not base.disturbances:
        raise ConfigError(f"{where}: the base scenario has no disturbance to vary (give "
                          "it one, e.g. scenario = \"seed-ct-dist10\")")
    targets = paths.targets(base, key, where)
    for other, other_paths in taken:
        both = paths.overlap(other_paths, targets)
        if both:
            raise ConfigError(f"{label}: [uncertain] {other} and {key} both set {both}")
    return targets


def _check_values(base: Scenario, targets: tuple[str, ...], dist, where: str) -> None:
    """Every value a choice lists (a number for the other distributions) is of the type of
    the quantity: refused when the spec is read, not when some run draws it."""
    if isinstance(dist, distributions.Choice):
        values = [(v, f"{where}: values[{i}]") for i, v in enumerate(dist.values)]
    elif isinstance(dist, distributions.Component):
        values = [(dist.mean, f"{where}: mean")]
    else:
        values = [(float(dist.sample(np.array([0.5]))[0]), f"{where}: drawn value")]
    for value, here in values:
        for p in targets:
            paths.check_value(base, p, value, here)


def _failure(table, label: str) -> tuple[tuple[str, float], ...]:
    if not isinstance(table, dict):
        raise ConfigError(f"{label}: [failure] must be a table of metric bounds")
    out = []
    for name, bound in table.items():
        if name not in METRIC_NAMES:
            raise ConfigError(f"{label}: [failure] unknown metric {name!r} "
                              f"(allowed: {', '.join(METRIC_NAMES)})")
        if isinstance(bound, bool) or not isinstance(bound, (int, float)) or math.isnan(bound):
            raise ConfigError(f"{label}: [failure] {name} must be a number")
        out.append((name, float(bound)))
    return tuple(out)


MAX_SAVE_EVERY = 2.0 ** 62  # steps between saved samples (the kernel's 64-bit integers)


def _save_every(interval: float, settings: Settings, label: str) -> int:
    if interval == 0:
        return 0
    steps = interval / settings.dt
    if not steps < MAX_SAVE_EVERY:  # also inf
        raise ConfigError(f"{label}: series_interval_T = {interval:g} is out of range "
                          f"({steps:.3g} steps dt = {settings.dt:g}; at most {MAX_SAVE_EVERY:.3g})")
    if not (interval > 0 and abs(steps - round(steps)) < 1e-9 * max(1.0, steps)
            and round(steps) >= 1):
        raise ConfigError(f"{label}: series_interval_T = {interval:g} is not a whole number "
                          f"of steps dt = {settings.dt:g}")
    return int(round(steps))


def from_data(data: dict, label: str, runs: int | None = None,
              chunk_runs: int | None = None, folder: Path | None = None) -> CampaignSpec:
    """Validate spec data (a TOML mapping) into a :class:`CampaignSpec`."""
    if not isinstance(data, dict):
        raise ConfigError(f"{label}: expected a table")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise ConfigError(f"{label}: unknown key {unknown[0]!r} (allowed: {', '.join(TOP_KEYS)})")
    for key in ("name", "description"):
        if not isinstance(data.get(key, ""), str):
            raise ConfigError(f"{label}: {key} must be a string")
    mapping = _base_mapping(data, label, folder)
    seed = _integer(data, "seed", 0, 0, label)
    runs = _integer({"runs": runs} if runs is not None else data, "runs", 100, 1, label)
    chunk = _integer({"chunk_runs": chunk_runs} if chunk_runs is not None else data,
                     "chunk_runs", DEFAULT_CHUNK_RUNS, 1, label)
    interval = data.get("series_interval_T", 0.0)
    if isinstance(interval, bool) or not isinstance(interval, (int, float)) \
            or not math.isfinite(interval) or interval < 0:
        raise ConfigError(f"{label}: series_interval_T must be a finite number >= 0 (T; 0: "
                          f"no time series), got {interval!r}")
    base = from_mapping(copy.deepcopy(mapping), f"{label}: scenario")
    base = paths.apply(base, {"noise.seed": seed}, label)
    uncertain = _uncertain(data.get("uncertain", {}), base, label)
    if base.reference.is_path:  # a path: one geometry for every run
        if interval > 0:
            raise ConfigError(f"{label}: campaigns on a path keep metrics only: set "
                              "series_interval_T = 0")
        moved = [t for u in uncertain for t in u.paths if t.startswith("reference.")]
        if moved:
            raise ConfigError(f"{label}: [uncertain] {moved[0]}: a campaign's path is fixed")
    failure = _failure(data.get("failure", {}), label)
    canonical = {"name": data.get("name", "campaign"),
                 "description": data.get("description", ""), "scenario": mapping,
                 "uncertain": data.get("uncertain", {}), "failure": data.get("failure", {}),
                 "seed": seed, "series_interval_T": float(interval)}
    return CampaignSpec(
        name=canonical["name"], description=canonical["description"], label=label,
        data=canonical, base=base, uncertain=uncertain, failure=failure, seed=seed,
        runs=runs, chunk_runs=chunk,
        save_every=_save_every(float(interval), base.settings, label))


def load_spec(source: str, runs: int | None = None, seed: int | None = None,
              chunk_runs: int | None = None) -> CampaignSpec:
    """A spec file, or the name of a shipped spec (``auvtrack/specs/NAME.toml``)."""
    path = Path(source)
    if not path.exists() and source in shipped_names():
        path = Path(str(shipped_dir() / f"{source}.toml"))
    if not path.is_file():
        raise ConfigError(f"{source}: no such campaign spec (shipped: "
                          f"{', '.join(shipped_names())})")
    try:
        data = tomllib.loads(read_text(path))
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from None
    if seed is not None:
        data["seed"] = seed
    return from_data(data, str(path), runs, chunk_runs, folder=path.parent)


@functools.lru_cache(maxsize=8)
def _from_json(text: str) -> CampaignSpec:
    t = json.loads(text)
    return from_data(t["data"], t["label"], t["runs"], t["chunk_runs"])


def from_transport(transport: dict) -> CampaignSpec:
    """Rebuild (and cache, per process) a spec sent by :meth:`CampaignSpec.transport`."""
    return _from_json(json.dumps(transport, sort_keys=True))


def shipped_dir():
    from importlib import resources

    return resources.files("auvtrack") / "data" / "specs"


def shipped_names() -> list[str]:
    return sorted(p.name[:-5] for p in shipped_dir().iterdir() if p.name.endswith(".toml"))
