"""Figs. 2-4: each controller in its seed scenario under the disturbance and under 10 %
and 50 % parameter variation, with the seed's panels (§4.1-4.3).

Fig. 2 (computed torque): (a) δb and (b) ỹ under the disturbance, (c) δb and (d) ỹ under
parameter variation; Figs. 3 (adaptive) and 4 (sliding) show ψ̃ in (a). The seed shows
the 10 % disturbance for computed torque (20 % is unstable, §4.1), the 20 % one for the
adaptive law (§4.2); for sliding control it does not say, so both are shown.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from auvtrack.config import files as io
from auvtrack.reproduce import runs
from auvtrack.engine.progress import QUIET, Parts
from auvtrack.reproduce.seed import PRIMARY_READING, RUDDER_LIMIT_DEG, DisturbanceReading


@dataclass(frozen=True)
class FigureSpec:
    number: int
    kind: str                       # controller kind
    builtin: str                    # base built-in scenario name
    panel_a: str                    # "delta_b" or "error_psi"
    fractions: tuple[float, ...]    # disturbance sizes shown in (a), (b)


FIGURES = (
    FigureSpec(2, "computed_torque", "seed-ct", "delta_b", (0.1,)),
    FigureSpec(3, "adaptive", "seed-adaptive", "error_psi", (0.2,)),
    FigureSpec(4, "sliding", "seed-sliding", "error_psi", (0.1, 0.2)),
)
VARIATIONS = ((0.1, "var10"), (0.5, "var50"))


@dataclass(frozen=True)
class FigureOptions:
    reading: DisturbanceReading = PRIMARY_READING


def figure_runs(spec: FigureSpec, reading: DisturbanceReading,
                progress: Parts = QUIET) -> tuple[dict, dict, float]:
    """({label: Result} under the disturbance, {label: Result} under variation, basis)."""
    base = runs.builtin(spec.builtin)
    nominal = runs.run(base, progress)
    basis = nominal.metrics["max_abs_rudder_cmd_deg"]
    dist = {f"disturbance {100 * f:.0f} %": runs.run(dataclasses.replace(
        base, disturbances=(reading.disturbance(f, basis),)), progress) for f in spec.fractions}
    var = {f"variation {100 * a:.0f} %": runs.run(runs.builtin(f"{spec.builtin}-{suffix}"),
                                                   progress) for a, suffix in VARIATIONS}
    return dist, var, basis


PANEL_COLUMNS = {"delta_b": ("delta_b_cmd_deg", "bow rudder δb [deg]"),
                 "error_psi": ("error_psi_deg", "heading error ψ̃ [deg]"),
                 "error_y": ("error_y_L", "sway error ỹ [L]")}


def _panel(ax, results: dict, key: str, title: str):
    col, label = PANEL_COLUMNS[key]
    for name, res in results.items():
        ax.plot(res.t, res.column(col), lw=1.1, label=f"{name} ({res.verdict})")
    if key == "delta_b":
        for s in (1, -1):
            ax.axhline(s * RUDDER_LIMIT_DEG, color="grey", ls=":", lw=0.8)
    ax.set_title(f"{title} {label}", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def plot_figure(spec: FigureSpec, dist: dict, var: dict) -> bytes:
    from auvtrack.plotting.run import plt, png_bytes  # matplotlib only when a figure is drawn

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    _panel(axes[0, 0], dist, spec.panel_a, "(a)")
    _panel(axes[0, 1], dist, "error_y", "(b)")
    _panel(axes[1, 0], var, "delta_b", "(c)")
    _panel(axes[1, 1], var, "error_y", "(d)")
    for ax in axes[1]:
        ax.set_xlabel("t [T = L/U]")
    fig.suptitle(f"Fig. {spec.number}: {spec.kind.replace('_', ' ')} (seed scenario "
                 f"{spec.builtin})", fontsize=11)
    return png_bytes(fig)


def figure_data(dist: dict, var: dict) -> str:
    """CSV: t and, per run, the plotted signals (NaN after a failed run stops)."""
    all_runs = {**dist, **var}
    t = max((r.t for r in all_runs.values()), key=len)
    cols = {"t_T": t}
    for name, res in all_runs.items():
        tag = name.replace(" %", "pct").replace(" ", "_")
        for key in ("delta_b", "error_psi", "error_y"):
            col = PANEL_COLUMNS[key][0]
            padded = np.full(t.size, np.nan)
            padded[:res.t.size] = res.column(col)
            cols[f"{tag}_{col}"] = padded
    return io.csv_text(cols)
