"""Campaign and sweep outputs in SI units (``--units si``, or ``settings.units = "si"``).

Chunks are computed and stored in the model's normalized units, whatever the outputs; the
final files are converted once, with the vehicle's L [m] and U [m/s] (T = L/U): time in s,
positions in m, speeds in m/s, rates in deg/s, each name with its SI suffix (``t_end_s``,
``rms_error_y_m``, ``y_m``, ``input_current.speed_m_per_s``) and UDUNITS units. Angles stay
in degrees; gains, coefficients and ratios (``u``) are dimensionless and unchanged. The
statistics are taken of the converted values (quantiles, means and CVaR scale; ranks and
correlations do not change).
"""
from __future__ import annotations

import json

import numpy as np
import xarray as xr

from auvtrack.model import units as si
from auvtrack.campaign import aggregate as agg
from auvtrack.campaign.chunks import _long_name, choices_of, input_matrix, input_variable


def _scales(vehicle) -> tuple[float, float]:
    return vehicle.length_m, vehicle.time_unit_s


def metric_name(name: str, vehicle, units: str) -> str:
    """A normalized metric name in ``units``."""
    return si.si_name(name, *_scales(vehicle))[0] if units == "si" else name


def _metric(name: str, values: np.ndarray, vehicle, attrs: dict):
    new, f = si.si_name(name, *_scales(vehicle))
    units = si.udunits(new) if new != name else attrs.get("units", "1")
    return new, np.asarray(values) * f, {**attrs, "units": units,
                                         "long_name": _long_name(name, si.unit_words(units))}


def inputs(spec) -> list[tuple[str, str, float, str]]:
    """(key, SI key, factor, UDUNITS units) of each uncertain input (choices: factor 1)."""
    out = []
    for u in spec.uncertain:
        if u.categorical:
            out.append((u.key, u.key, 1.0, "1"))
        else:
            out.append((u.key, *si.si_input(u.key, u.paths[0], spec.base.vehicle)))
    return out


def failure_bounds(spec) -> dict:
    """The [failure] bounds under their SI names, in SI."""
    v = spec.base.vehicle
    return {si.si_name(n, *_scales(v))[0]: b * si.si_name(n, *_scales(v))[1]
            for n, b in spec.failure}


def results(ds: xr.Dataset, spec) -> xr.Dataset:
    """The combined campaign Dataset (normalized) in SI."""
    vehicle = spec.base.vehicle
    L, T = _scales(vehicle)
    ins = {input_variable(k): (input_variable(k2), f, u) for k, k2, f, u in inputs(spec)}
    data = {}
    for name, var in ds.data_vars.items():
        if name in ins:
            new, f, units = ins[name]
            key = new[len("input_"):]
            long = var.attrs["long_name"].split(", in ")[0]
            attrs = {**var.attrs, "units": units, "long_name": f"{long}, in "
                     f"{si.unit_words(units)}" if units != "1" else var.attrs["long_name"]}
            data[new] = (var.dims, var.values * f, attrs)
        elif var.dtype.kind == "f":
            new, values, attrs = _metric(name, var.values, vehicle, dict(var.attrs))
            data[new] = (var.dims, values, attrs)
        else:
            data[name] = (var.dims, var.values, dict(var.attrs))
    coords = {}
    for name, c in ds.coords.items():
        if name == "time":
            coords[name] = (c.dims, c.values * T, {**c.attrs, "units": "s",
                                                   "long_name": "time t, in seconds"})
        elif name == "input":
            names = {k: k2 for k, k2, _, _ in inputs(spec)}
            coords[name] = (c.dims, np.array([names[str(k)] for k in c.values], dtype=str),
                            dict(c.attrs))
        else:
            coords[name] = (c.dims, c.values, dict(c.attrs))
    attrs = dict(ds.attrs)
    for key in ("dt_T", "t_final_T"):
        if key in attrs:
            attrs[key[:-2] + "_s"] = attrs.pop(key) * T
    attrs["failure"] = json.dumps(failure_bounds(spec))
    attrs["comment"] = (f"SI units: time in s, lengths in m, speeds in m/s, rates in degree/s "
                        f"(the model's normalized L = {L:g} m and U = {vehicle.speed_m_per_s:g} "
                        f"m/s, T = L/U = {T:.6g} s); angles in degrees. Missing values (a "
                        "series after its run ended, a metric without samples) are NaN, the "
                        "variables' _FillValue.")
    attrs.update({"units": "si", "length_m": L, "speed_m_per_s": vehicle.speed_m_per_s})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def rename(value, names: dict):
    """``value`` (JSON-like) with every dict key found in ``names`` renamed."""
    if isinstance(value, dict):
        return {names.get(k, k): rename(v, names) for k, v in value.items()}
    if isinstance(value, list):
        return [rename(v, names) for v in value]
    return value


def aggregate(ds: xr.Dataset, spec, metric_names) -> dict:
    """The aggregate statistics of a normalized campaign Dataset, in SI."""

    vehicle = spec.base.vehicle
    conv = {m: si.si_name(m, *_scales(vehicle)) for m in metric_names}
    metrics = {m: ds[m].values * f for m, (_, f) in conv.items()}
    ins = {k: (k2, f) for k, k2, f, _ in inputs(spec)}
    names = [str(n) for n in ds["input"].values]
    matrix = input_matrix(ds) * np.array([ins[n][1] for n in names])[None, :] if names \
        else input_matrix(ds)
    out = agg.aggregate(ds["failed"].values.astype(bool), ds["verdict"].values.astype(str),
                        metrics, matrix, [ins[n][0] for n in names], choices_of(ds),
                        ds["run"].values)
    return rename(out, {m: n for m, (n, _) in conv.items()})


def sweep(ds: xr.Dataset, axes, base) -> xr.Dataset:
    """A sweep's Dataset (normalized) in SI: metrics and the swept quantities."""
    vehicle = base.vehicle
    data = {}
    for name, var in ds.data_vars.items():
        if var.dtype.kind == "f":
            new, values, attrs = _metric(name, var.values, vehicle, dict(var.attrs))
            data[new] = (var.dims, values, attrs)
        else:
            data[name] = (var.dims, var.values, dict(var.attrs))
    dims = {}
    coords = {}
    for a in axes:
        new, f, units = si.si_input(a.key, a.targets[0], vehicle)
        dims[a.key] = new
        coords[new] = (new, a.values * f, {"units": units})
    data = {n: (tuple(dims.get(d, d) for d in dims_), v, attrs)
            for n, (dims_, v, attrs) in data.items()}
    attrs = {**ds.attrs, "axes": " ".join(dims[a.key] for a in axes), "units": "si",
             "length_m": vehicle.length_m, "speed_m_per_s": vehicle.speed_m_per_s,
             "metrics": " ".join(metric_name(m, vehicle, "si") for m in ds.attrs["metrics"].split())}
    return xr.Dataset(data, coords=coords, attrs=attrs)
