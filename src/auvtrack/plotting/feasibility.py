"""Figures of the feasibility analysis (PNG bytes)."""
from __future__ import annotations

import numpy as np

from auvtrack.plotting.run import plt, png_bytes
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the studies' results, only named here
    from auvtrack.feasibility.analysis import Feasibility
    from auvtrack.feasibility.maps import SineMap

SEED_OMEGA_SAT = 1.3606  # §4.4 trajectory-only ω_sat at 30° for a = 2 (auvtrack's value)


def demand_figure(f: Feasibility) -> bytes:
    """δs and δb against the limit: trajectory-only (inverse dynamics) over the run and
    the closed-loop transient from the initial state over its window."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    tr = f.transient.result.table()
    for ax, name, traj, cmd in ((axes[0], "stern rudder delta_s", f.stern_deg,
                                 tr["delta_s_cmd_deg"]),
                                (axes[1], "bow rudder delta_b", f.bow_deg,
                                 tr["delta_b_cmd_deg"])):
        ax.plot(f.t, np.clip(traj, -1e3, 1e3), lw=1.2, label="trajectory only (inverse dynamics)")
        ax.plot(f.transient.result.t, np.clip(cmd, -1e3, 1e3), lw=1.0, ls="--",
                label=f"closed loop from the initial state (first {f.window_T:g} T)")
        for sign in (1, -1):
            ax.axhline(sign * f.limit_deg, color="crimson", lw=1, ls=":")
        ax.text(f.t[0], f.limit_deg, f"limit {f.limit_deg:g} deg", color="crimson",
                va="bottom", ha="left", fontsize=8)
        peak = max(np.nanmax(np.abs(traj[np.isfinite(traj)])) if np.isfinite(traj).any() else 0,
                   np.abs(cmd).max() if cmd.size else 0, f.limit_deg)
        ax.set_ylim(-1.15 * min(peak, 1e3), 1.15 * min(peak, 1e3))
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.14)
    axes[1].set_xlabel("t [T = L/U]")
    s = f.summary()
    ts = "none" if s["time_scale"] is None else f"{s['time_scale']:.4g}"
    fig.suptitle(f"{f.scenario.name}: trajectory needs {s['trajectory_max_rudder_deg']:.3g} deg, "
                 f"start {s['transient_max_rudder_deg']:.3g} deg; time_scale {ts}", fontsize=10)
    return png_bytes(fig)


def map_figure(m: SineMap, limit_deg: float, title: str | None = None) -> bytes:
    """Heatmap of the demand (log colour) with the limit's contour (the generalised §4.4
    boundary) and the seed's Table 2 point (a = 2, ω_sat at 30°)."""
    from matplotlib.colors import LogNorm

    fig, ax = plt.subplots(figsize=(8.5, 5.5))
    z = np.clip(m.max_rudder_deg, 0.1, 1e3)
    mesh = ax.pcolormesh(m.omegas, m.amplitudes_L, z, shading="auto", cmap="viridis",
                         norm=LogNorm(vmin=max(z.min(), 0.1), vmax=min(z.max(), 300)))
    fig.colorbar(mesh, ax=ax, label="trajectory-only max |delta| [deg]")
    levels = sorted({limit_deg, 30.0})
    cs = ax.contour(m.omegas, m.amplitudes_L, m.max_rudder_deg, levels=levels,
                    colors=["white" if lv == limit_deg else "orange" for lv in levels],
                    linewidths=1.8)
    ax.clabel(cs, fmt=lambda v: f"{v:g} deg", fontsize=8)
    ax.plot([SEED_OMEGA_SAT], [2.0], "o", ms=7, mfc="none", mec="red", mew=2,
            label="§4.4: a = 2, omega_sat = 1.3606 at 30 deg")
    ax.set_xlabel("omega [rad/T]  (y_d = a sin wt, psi_d = cos wt)")
    ax.set_ylabel("amplitude a [L]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"feasibility of sine references: below the {limit_deg:g} deg contour "
                 "the rudders suffice (trajectory only)", fontsize=10)
    return png_bytes(fig)
