"""Stability and performance maps: one scenario over a grid of one or two quantities.

An axis is ``KEY=START:STOP:N`` (N points, ends included) or ``KEY=V1,V2,...``; KEY is a
scenario path as in ``--set`` (``controller.lambda``, ``disturbances.0.fraction``) or
``omega`` (every reference frequency). On a scenario with ``settings.units = "si"`` an axis
is in SI, as its ``--set`` would be (``current.speed_m_per_s=0:0.3:4``, ``omega`` in rad/s). Each grid point is simulated exactly as
``auvtrack run --scenario ... --set KEY=VALUE`` would (same noise stream).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import xarray as xr

from auvtrack.model import units
from auvtrack.schema import ConfigError
from auvtrack.control.laws import SPRWarning
from auvtrack.core import sim as core
from auvtrack.engine.simulate import Scenario
from auvtrack.model import keys as paths
from auvtrack.engine.batch import thread_count
from auvtrack.engine.entry import simulate_batch
from auvtrack.campaign.chunks import metric_columns
from auvtrack.engine.progress import Progress
from auvtrack.config.spec import METRIC_NAMES

MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """A swept quantity: its key, the scenario paths it sets, and its values."""

    key: str
    targets: tuple[str, ...]
    values: np.ndarray


def _numbers(text: str, where: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")] if "," in text or ":" not in text \
            else None
    except ValueError:
        raise ConfigError(f"{where}: expected numbers, got {text!r}") from None


def parse_axis(text: str, base: Scenario, option: str) -> Axis:
    """``KEY=START:STOP:N`` or ``KEY=V1,V2,...`` for the base scenario."""
    where = f"{option} {text}"
    if "=" not in text:
        raise ConfigError(f"{where}: expected KEY=START:STOP:N or KEY=V1,V2,...")
    key, spec = (s.strip() for s in text.split("=", 1))
    values = _numbers(spec, where)
    if values is None:
        parts = spec.split(":")
        try:
            start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
        except (ValueError, IndexError):
            raise ConfigError(f"{where}: expected START:STOP:N with N a whole number") from None
        if len(parts) != 3 or not 1 <= n <= 10_000:
            raise ConfigError(f"{where}: expected START:STOP:N with 1 <= N <= 10000")
        values = np.linspace(start, stop, n)
    values = np.asarray(values, float)
    if base.settings.units == "si":  # an SI scenario: the axis in SI, as its --set
        norm = units.normalized_input(key)
        if norm is None:
            targets = paths.targets(base, key, option)
            si_key = units.si_input(key, targets[0], base.vehicle)[0]
            if si_key != key:
                raise ConfigError(f"{where}: {key} is in normalized units; the scenario has "
                                  f"units = \"si\": give {si_key}")
        else:
            key = norm[0]
        targets = paths.targets(base, key, option)
        return Axis(key, targets, values / units.si_input(key, targets[0], base.vehicle)[1])
    targets = paths.targets(base, key, option)
    return Axis(key, targets, values)


def check_disjoint(x: Axis, y: Axis, names: tuple[str, str] = ("--x", "--y")) -> None:
    """Refuse two axes that set the same scenario value (``u`` and
    ``vehicle.coefficients.u``, ``omega`` and ``reference.y.0.omega``, ``controller.lambda``
    and ``controller.lambda.0``): one would silently overwrite the other."""
    overlap = paths.overlap(x.targets, y.targets)
    if overlap:
        raise ConfigError(f"{names[0]} {x.key} and {names[1]} {y.key} both set {overlap}")


def grid_scenarios(base: Scenario, axes: list[Axis]) -> list[Scenario]:
    """One scenario per grid point, the last axis varying fastest."""
    grids = np.meshgrid(*[a.values for a in axes], indexing="ij")
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)  # one per grid point otherwise
        for point in zip(*(g.ravel() for g in grids)):
            changes = {p: float(v) for a, v in zip(axes, point) for p in a.targets}
            label = ", ".join(f"{a.key}={v:g}" for a, v in zip(axes, point))
            out.append(paths.apply(base, changes, f"sweep point {label}"))
    return out


def sweep(base: Scenario, axes: list[Axis], workers: int | None = None,
          progress: bool | None = None, stream=None, block: int = 64) -> xr.Dataset:
    """Simulate the grid; a Dataset with one dimension per axis (named by its key)."""
    if not 1 <= len(axes) <= 2:
        raise ConfigError("a sweep needs one or two axes (--x, --y)")
    if len(axes) == 2:
        check_disjoint(axes[0], axes[1])
    shape = tuple(a.values.size for a in axes)
    if int(np.prod(shape)) > MAX_POINTS:
        raise ConfigError(f"the grid has {int(np.prod(shape)):,} points (at most {MAX_POINTS:,})")
    scenarios = grid_scenarios(base, axes)
    metrics, status = [], []
    thread_count(workers)
    if progress is False and stream is None:  # --no-progress: no bar and no line at all
        import io

        stream = io.StringIO()
    with Progress(len(scenarios), "sweep", unit="runs", stream=stream, live=progress) as bar:
        for s in range(0, len(scenarios), block):
            batch = simulate_batch(scenarios[s:s + block], workers=workers)
            metrics.extend(batch.metrics)
            status.extend(batch.status)
            bar.advance(len(batch))
    dims = tuple(a.key for a in axes)
    verdict = np.array([m["verdict"] for m in metrics], dtype=str).reshape(shape)
    data = {"verdict": (dims, verdict),
            "stable": (dims, verdict == "stable"),
            "status": (dims, np.asarray(status, np.int8).reshape(shape),
                       {"flag_meanings": " ".join(s.replace("-", "_") for s in core.STATUS_NAMES)})}
    for name, col in metric_columns(tuple(metrics)).items():
        data[name] = (dims, col.reshape(shape))
    coords = {a.key: a.values for a in axes}
    return xr.Dataset(data, coords=coords, attrs={
        "scenario": base.name, "axes": " ".join(dims), "metrics": " ".join(METRIC_NAMES)})


def netcdf_bytes(ds: xr.Dataset) -> bytes:
    """The NetCDF file of ``ds`` as bytes (written to a temporary file by the store's
    engine, read back), for a result set swapped in whole."""
    import tempfile
    from pathlib import Path

    from auvtrack.campaign.store import ENGINE

    with tempfile.TemporaryDirectory(prefix="auvtrack-sweep-") as folder:
        path = Path(folder) / "sweep.nc"
        ds.to_netcdf(path, engine=ENGINE)
        return path.read_bytes()


def sweep_columns(ds: xr.Dataset) -> dict[str, np.ndarray]:
    """Flat table: one row per grid point."""
    dims = list(ds["stable"].dims)
    grids = np.meshgrid(*[ds[d].values for d in dims], indexing="ij")
    cols = {d: g.ravel() for d, g in zip(dims, grids)}
    cols["verdict"] = ds["verdict"].values.ravel()
    for name in ds.attrs["metrics"].split():
        cols[name] = ds[name].values.ravel()
    return cols
