"""SI units at the user-facing edges: scenario input, result columns, metrics.

Inside, everything is the seed's normalized system (lengths in L, speeds in U, time in
T = L/U). With ``[settings] units = "si"`` (or ``auvtrack run --units si``) the vehicle's
length L [m] and cruise speed U [m/s] convert: time in s, positions in m, speeds in m/s,
accelerations in m/s², rates in deg/s; column and metric names carry the SI suffix
(``t_s``, ``y_m``, ``v_m_per_s``, ``r_deg_per_s``). Angles stay in degrees. Controller gains
(λ, k, φ, γ, boundary layers) and the normalized coefficients stay in the model's units:
the laws are designed on the normalized model.
"""
from __future__ import annotations

import copy

from auvtrack.schema import ConfigError

UNITS = ("normalized", "si")

# Name suffix (normalized) → (SI suffix, power of L, power of T): value_SI = value · L^a · T^b.
_SUFFIXES = (
    ("_U_per_T", "_m_per_s2", 1, -2),
    ("_deg_per_T2", "_deg_per_s2", 0, -2),
    ("_deg_per_T", "_deg_per_s", 0, -1),
    ("_rad_per_T", "_rad_per_s", 0, -1),
    ("_per_T", "_per_s", 0, -1),
    ("_L", "_m", 1, 0),
    ("_U", "_m_per_s", 1, -1),
    ("_T", "_s", 0, 1),
)


def si_name(name: str, length_m: float, time_s: float) -> tuple[str, float]:
    """(SI name, factor) of a normalized name with a unit suffix; (name, 1) without one."""
    for suffix, si, a, b in _SUFFIXES:
        if name.endswith(suffix):
            return name[: -len(suffix)] + si, length_m ** a * time_s ** b
    return name, 1.0


def _scales(vehicle) -> tuple[float, float]:
    return vehicle.length_m, vehicle.time_unit_s


def columns(table: dict, vehicle, units: str = "si") -> dict:
    """Result columns (``Result.table()``) in ``units``."""
    if units == "normalized":
        return dict(table)
    L, T = _scales(vehicle)
    out = {}
    for name, values in table.items():
        new, f = si_name(name, L, T)
        out[new] = values * f if f != 1.0 else values
    return out


def metrics(values: dict, vehicle, units: str = "si") -> dict:
    """Metrics (numbers or None; other entries copied) in ``units``."""
    if units == "normalized":
        return dict(values)
    L, T = _scales(vehicle)
    out = {}
    for name, v in values.items():
        new, f = si_name(name, L, T)
        out[new] = v * f if isinstance(v, (int, float)) and not isinstance(v, bool) else v
    return out


# Scenario keys read in SI: table → {key: (SI key, power of L, power of T)} with
# value_normalized = value_SI / (L^a T^b).
_LENGTH, _SPEED, _TIME, _RATE, _FREQ = (1, 0), (1, -1), (0, 1), (0, -1), (0, -1)
_INPUT = {
    "settings": {"dt": ("dt", *_TIME), "t_final": ("t_final", *_TIME),
                 "control_period": ("control_period", *_TIME),
                 "max_error_y": ("max_error_y", *_LENGTH)},
    "initial": {"x": ("x", *_LENGTH), "y": ("y", *_LENGTH), "v": ("v", *_SPEED),
                "r_deg_per_T": ("r_deg_per_s", *_RATE)},
    "rudders": {"rate_limit_deg_per_T": ("rate_limit_deg_per_s", *_RATE),
                "servo_time_constant": ("servo_time_constant", *_TIME)},
    "noise": {"x": ("x", *_LENGTH), "y": ("y", *_LENGTH), "v": ("v", *_SPEED),
              "r_deg_per_T": ("r_deg_per_s", *_RATE), "ydot": ("ydot", *_SPEED)},
    "disturbances": {"t_start": ("t_start", *_TIME), "t_end": ("t_end", *_TIME)},
    "variations": {"omega": ("omega", *_FREQ)},
    "current": {"speed_U": ("speed_m_per_s", *_SPEED),
                "speed_std_U": ("speed_std_m_per_s", *_SPEED),
                "speed_time_constant_T": ("speed_time_constant_s", *_TIME),
                "direction_time_constant_T": ("direction_time_constant_s", *_TIME)},
}
_SINE = {"amplitude": _LENGTH, "omega": _FREQ}  # reference.y entries; psi: omega only
_WAYPOINTS = {"t": _TIME, "y": _LENGTH}
_PATH = {"fillet_radius": _LENGTH, "lookahead": _LENGTH, "integral_gain": _SPEED}
_PATTERN = {"start": _LENGTH, "leg_length": _LENGTH, "spacing": _LENGTH}


def _number(value, where):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {value!r}")
    return value


def _convert_table(table, spec, L, T, where):
    if not isinstance(table, dict):
        return table
    out = dict(table)
    for norm_key, (si_key, a, b) in spec.items():
        if si_key != norm_key and norm_key in out:
            raise ConfigError(f"{where}: {norm_key} is in normalized units; with units = \"si\" "
                              f"give {si_key}")
        if si_key in out:
            value = out.pop(si_key)
            scale = L ** a * T ** b
            if isinstance(value, list):
                out[norm_key] = [_number(x, f"{where}.{si_key}") / scale for x in value]
            else:
                out[norm_key] = _number(value, f"{where}.{si_key}") / scale
    return out


def scenario_to_normalized(data: dict, vehicle, label: str) -> dict:
    """A raw scenario mapping written in SI, in the normalized units the model uses."""
    L, T = _scales(vehicle)
    data = copy.deepcopy(data)
    for key, spec in _INPUT.items():
        where = f"{label}: {key}"
        if isinstance(data.get(key), list):
            data[key] = [_convert_table(x, spec, L, T, f"{where}[{i}]")
                         for i, x in enumerate(data[key])]
        elif key in data:
            data[key] = _convert_table(data[key], spec, L, T, where)
    ref = data.get("reference")
    if isinstance(ref, dict):
        for channel, spec in (("y", _SINE), ("psi", {"omega": _FREQ})):
            if isinstance(ref.get(channel), list):
                ref[channel] = [_convert_table(x, {k: (k, *v) for k, v in spec.items()}, L, T,
                                               f"{label}: reference.{channel}[{i}]")
                                for i, x in enumerate(ref[channel])]
        if ref.get("kind") == "waypoints":
            data["reference"] = _convert_table(ref, {k: (k, *v) for k, v in _WAYPOINTS.items()},
                                               L, T, f"{label}: reference")
        if ref.get("kind") == "path":  # x-y waypoints and the pattern's lengths in m
            out = _convert_table(ref, {k: (k, *v) for k, v in _PATH.items()}, L, T,
                                 f"{label}: reference")
            if isinstance(out.get("waypoints"), list):
                out["waypoints"] = [
                    [_number(c, f"{label}: reference.waypoints[{i}]") / L for c in p]
                    if isinstance(p, list) else p for i, p in enumerate(out["waypoints"])]
            out["pattern"] = _convert_table(out.get("pattern"), {k: (k, *v) for k, v in
                                                                 _PATTERN.items()},
                                            L, T, f"{label}: reference.pattern")
            if out["pattern"] is None:
                del out["pattern"]
            data["reference"] = out
    return data


def check_units(value, where: str) -> str:
    if value not in UNITS:
        raise ConfigError(f"{where}: units must be one of {', '.join(UNITS)}, got {value!r}")
    return value



# UDUNITS spelling of each SI name suffix (longest suffixes first).
_UDUNITS = (("_m_per_s2", "m s-2"), ("_m_per_s", "m s-1"), ("_deg_per_s2", "degree s-2"),
            ("_deg_per_s", "degree s-1"), ("_rad_per_s", "rad s-1"), ("_per_s", "s-1"),
            ("_deg", "degree"), ("_m", "m"), ("_s", "s"))
_WORDS = {"m": "metres", "m s-1": "metres per second", "m s-2": "metres per second squared",
          "degree s-1": "degrees per second", "degree s-2": "degrees per second squared",
          "rad s-1": "radians per second", "s-1": "per second", "degree": "degrees",
          "s": "seconds", "1": "dimensionless"}


def udunits(si: str) -> str:
    """UDUNITS units of an SI name (``"1"`` for a name without a unit suffix)."""
    return next((u for suffix, u in _UDUNITS if si.endswith(suffix)), "1")


def unit_words(units: str) -> str:
    return _WORDS.get(units, units)


def _input_spec(path: str):
    """(SI field name, power of L, power of T) of a full scenario path, or None."""
    parts = path.split(".")
    table, name = parts[0], parts[-1]
    if table == "reference":
        spec = {**_SINE, **_WAYPOINTS}.get(name)
        return (name, *spec) if spec else None
    return _INPUT.get(table, {}).get(name)


def si_input(key: str, path: str, vehicle) -> tuple[str, float, str]:
    """(SI key, factor, UDUNITS units) of an input ``key`` (campaign or sweep) setting the
    full scenario path ``path``: value_SI = value · factor. A key whose quantity has no SI
    form (a gain, a coefficient, an angle) is returned with factor 1."""
    spec = _input_spec(path)
    if spec is None:
        return key, 1.0, "degree" if key.endswith("_deg") else "1"
    si, a, b = spec
    L, T = _scales(vehicle)
    head, _, last = key.rpartition(".")
    name = key if last != path.rsplit(".", 1)[-1] else (f"{head}." if head else "") + si
    units = udunits(si)
    if units == "1":  # an unsuffixed field: its unit from the powers of L and T
        units = {(1, 0): "m", (1, -1): "m s-1", (0, 1): "s", (0, -1): "rad s-1"}[(a, b)]
    return name, L ** a * T ** b, units


def normalized_input(key: str) -> tuple[str, str] | None:
    """(normalized key, its SI field) of a key written with an SI field name
    (``current.speed_m_per_s`` → ``current.speed_U``), or None."""
    head, _, last = key.rpartition(".")
    table = key.split(".")[0]
    for norm, (si, _a, _b) in _INPUT.get(table, {}).items():
        if si == last and si != norm:
            return (f"{head}." if head else "") + norm, si
    return None
