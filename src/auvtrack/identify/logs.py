"""Trial logs: CSV files whose column names carry their units.

A log holds a time column, at least the heading or the yaw rate, any other of the model's
outputs, and the applied rudder angles (held between samples). Recognized names, in SI or
in the normalized units of the ``timeseries.csv`` that ``auvtrack run`` writes:

=========  ==========================  ==============================================
quantity   SI                          normalized (L, U, T = L/U)
=========  ==========================  ==============================================
time       ``t_s``                     ``t_T``
x, y       ``x_m``, ``y_m``            ``x_L``, ``y_L``       (x north, y east)
heading    ``psi_deg``, ``psi_rad``    (same; may wrap at ±180 deg)
yaw rate   ``r_deg_per_s``,            ``r_deg_per_T``, ``r_rad_per_T``
           ``r_rad_per_s``
sway       ``v_m_per_s``               ``v_U``
rudders    ``delta_s_deg``, ``delta_b_deg`` (applied angles, deg; bow absent: held at 0)
=========  ==========================  ==============================================

SI values are converted with the base vehicle's ``length_m`` (L) and ``speed_m_per_s`` (U).
``columns`` maps a recognized name to a column of another name (``--columns psi_deg=hdg``).
Every problem is one line naming the file and, where there is one, the line.
"""
from __future__ import annotations

import csv
import hashlib
import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from auvtrack.schema import ConfigError

OUTPUTS = ("x", "y", "psi", "v", "r")  # the plant state's order (core.vehicle)
MIN_SAMPLES = 3
RADIAN_SUSPECT_DEG = 0.8  # a rudder column never beyond this looks like radians (0.8 rad = 46 deg)
MAX_RUDDER_DEG = 90.0

# name: (quantity, dimension); normalized value = value · factor(dimension, L, T)
UNIT_NAMES = {
    "t_s": ("t", "s"), "t_T": ("t", "1"),
    "x_m": ("x", "m"), "x_L": ("x", "1"),
    "y_m": ("y", "m"), "y_L": ("y", "1"),
    "psi_deg": ("psi", "deg"), "psi_rad": ("psi", "1"),
    "r_deg_per_s": ("r", "deg/s"), "r_rad_per_s": ("r", "1/s"),
    "r_deg_per_T": ("r", "deg"), "r_rad_per_T": ("r", "1"),
    "v_m_per_s": ("v", "m/s"), "v_U": ("v", "1"),
    "delta_s_deg": ("delta_s", "1"), "delta_b_deg": ("delta_b", "1"),
}
QUANTITY_WORDS = {"t": "time", "x": "x (north)", "y": "y (east)", "psi": "heading",
                  "r": "yaw rate", "v": "sway velocity", "delta_s": "stern rudder",
                  "delta_b": "bow rudder"}


def factor(name: str, length_m: float, time_s: float) -> float:
    """Normalized value per unit of the column ``name`` (x_m → 1/L, r_deg_per_s → π/180·T)."""
    dim = UNIT_NAMES[name][1]
    speed = length_m / time_s
    return {"1": 1.0, "s": 1.0 / time_s, "m": 1.0 / length_m, "m/s": 1.0 / speed,
            "deg": math.pi / 180.0, "deg/s": math.pi / 180.0 * time_s, "1/s": time_s}[dim]


@dataclass(frozen=True)
class Log:
    """One experiment in the model's normalized units: sample times ``t_T``, the logged
    outputs (``outputs[q]``, q in :data:`OUTPUTS`: x, y [L], ψ [rad, unwrapped], v [U],
    r [rad/T]) and the applied rudders [deg]. ``columns[q]`` is the log's column name for q
    (its unit) and ``scale[q]`` the factor from normalized values back to that unit."""

    name: str
    sha256: str
    t_T: np.ndarray
    outputs: dict[str, np.ndarray]
    stern_deg: np.ndarray
    bow_deg: np.ndarray
    columns: dict[str, str] = field(default_factory=dict)
    scale: dict[str, float] = field(default_factory=dict)
    time_column: str = "t_T"

    @property
    def samples(self) -> int:
        return int(self.t_T.size)

    @property
    def duration_T(self) -> float:
        return float(self.t_T[-1] - self.t_T[0])

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(q for q in OUTPUTS if q in self.outputs)


def parse_columns(items) -> dict[str, str]:
    """``["psi_deg=hdg", ...]`` (or comma-separated) → {recognized name: column name}."""
    out = {}
    for item in items or ():
        for part in str(item).split(","):
            if not part.strip():
                continue
            name, sep, column = part.partition("=")
            name, column = name.strip(), column.strip()
            if not sep or not column:
                raise ConfigError(f"--columns {part.strip()}: expected NAME=COLUMN "
                                  f"(e.g. psi_deg=heading)")
            if name not in UNIT_NAMES:
                raise ConfigError(f"--columns {part.strip()}: unknown name {name!r} (known: "
                                  f"{', '.join(UNIT_NAMES)})")
            out[name] = column
    return out


def read_log(path, vehicle, columns: dict[str, str] | None = None) -> Log:
    """A CSV log file read into :class:`Log` (one-line :class:`ConfigError` if bad)."""
    path = Path(path)
    label = str(path)
    if path.is_dir() or path.suffix == ".mcap":  # a rosbag2 (auvtrack.config.rosbag)
        from auvtrack.config import files, rosbag

        text = files.csv_text(rosbag.bag_log_columns(path, vehicle))
        return parse_log(text, vehicle, label, columns, rosbag.bag_sha256(path))
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{label}: cannot read the log ({e.strerror})") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{label}: not UTF-8 text (byte {e.start})") from None
    return parse_log(text, vehicle, label, columns, hashlib.sha256(data).hexdigest())


def parse_log(text: str, vehicle, label: str, columns: dict[str, str] | None = None,
              sha256: str | None = None) -> Log:
    """:func:`read_log` of the CSV ``text``."""
    rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    if not rows:
        raise ConfigError(f"{label}: empty log (expected a header row of unit-carrying names "
                          "such as t_s,psi_deg,delta_s_deg)")
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    columns = dict(columns or {})
    for name, col in columns.items():
        if col not in header:
            raise ConfigError(f"{label}: --columns {name}={col}: no column {col!r} in the log")
    position = {}  # quantity -> (recognized name, index)
    for name, (quantity, _) in UNIT_NAMES.items():
        col = columns.get(name, name)
        if col in header and not (name not in columns and col in columns.values()):
            if quantity in position:
                raise ConfigError(f"{label}: two columns for the {QUANTITY_WORDS[quantity]}: "
                                  f"{position[quantity][0]!r} and {col!r} (keep one, or map "
                                  "one with --columns)")
            position[quantity] = (name, header.index(col))
    if "t" not in position:
        raise ConfigError(f"{label}: no time column (t_s or t_T; another name: --columns "
                          "t_s=NAME)")
    if "psi" not in position and "r" not in position:
        raise ConfigError(f"{label}: needs the heading (psi_deg) or the yaw rate (r_deg_per_s, "
                          "r_deg_per_T); found none")
    if "delta_s" not in position:
        raise ConfigError(f"{label}: no stern rudder column delta_s_deg (the applied angle, "
                          "deg; another name: --columns delta_s_deg=NAME)")
    if len(body) < MIN_SAMPLES:
        raise ConfigError(f"{label}: {len(body)} sample(s); a log needs at least {MIN_SAMPLES}")
    values = {}
    for quantity, (name, k) in position.items():
        col = np.empty(len(body))
        for i, row in enumerate(body):
            line = i + 2
            cell = row[k].strip() if k < len(row) else ""
            if not cell:
                raise ConfigError(f"{label} line {line}: column {header[k]!r} is empty (every "
                                  "row needs every used column)")
            try:
                x = float(cell)
            except ValueError:
                raise ConfigError(f"{label} line {line}: column {header[k]!r} holds {cell!r}, "
                                  "not a number") from None
            if not math.isfinite(x):
                raise ConfigError(f"{label} line {line}: column {header[k]!r} is {cell} (NaN "
                                  "or infinite values cannot be fitted: remove the row)")
            col[i] = x
        values[quantity] = (name, col)
    L, T = vehicle.length_m, vehicle.time_unit_s
    t_name, t = values["t"]
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0])
        raise ConfigError(f"{label} line {i + 3}: time {t_name} = {t[i + 1]:g} does not "
                          f"increase (previous {t[i]:g}); samples must be in time order, "
                          "without repeats")
    for q in ("delta_s", "delta_b"):
        if q not in values:
            continue
        name, d = values[q]
        peak = float(np.max(np.abs(d)))
        if 0 < peak <= RADIAN_SUSPECT_DEG:
            raise ConfigError(f"{label}: {name} never exceeds {peak:.3g} in size: these look "
                              f"like radians ({peak:.3g} rad = {math.degrees(peak):.3g} deg); "
                              "the rudder columns are in degrees")
        if peak > MAX_RUDDER_DEG:
            raise ConfigError(f"{label}: {name} reaches {peak:g} deg, beyond "
                              f"{MAX_RUDDER_DEG:g} deg: not a rudder angle")
    stern = values["delta_s"][1]
    bow = values["delta_b"][1] if "delta_b" in values else np.zeros_like(stern)
    if vehicle.rudders == "stern" and np.any(bow != 0):
        raise ConfigError(f"{label}: vehicle {vehicle.name!r} has a single stern rudder but "
                          "the log moves delta_b_deg")
    outputs, names, scale = {}, {}, {}
    for q in OUTPUTS:
        if q not in values:
            continue
        name, col = values[q]
        f = factor(name, L, T)
        x = col * f
        if q == "psi":
            x = np.unwrap(x)  # a heading that wraps at ±180 deg
        outputs[q], names[q], scale[q] = x, name, 1.0 / f
    if sha256 is None:
        sha256 = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return Log(name=Path(label).name, sha256=sha256, t_T=t * factor(t_name, L, T),
               outputs=outputs, stern_deg=stern, bow_deg=bow, columns=names, scale=scale,
               time_column=t_name)


def log_table(t_T, states: np.ndarray, stern_deg, bow_deg, vehicle, units: str = "si",
              channels=OUTPUTS) -> dict[str, np.ndarray]:
    """Columns of a log in ``units`` ("si" or "normalized") from normalized sample times and
    plant states (n, 5: x, y [L], ψ [rad], v [U], r [rad/T]): the format :func:`read_log`
    reads."""
    L, T = vehicle.length_m, vehicle.time_unit_s
    names = {"si": {"t": "t_s", "x": "x_m", "y": "y_m", "psi": "psi_deg", "v": "v_m_per_s",
                    "r": "r_deg_per_s"},
             "normalized": {"t": "t_T", "x": "x_L", "y": "y_L", "psi": "psi_deg", "v": "v_U",
                            "r": "r_deg_per_T"}}[units]
    out = {names["t"]: np.asarray(t_T) / factor(names["t"], L, T)}
    for q in OUTPUTS:
        if q in channels:
            out[names[q]] = states[:, OUTPUTS.index(q)] / factor(names[q], L, T)
    out["delta_s_deg"] = np.asarray(stern_deg, float)
    out["delta_b_deg"] = np.asarray(bow_deg, float)
    return out
