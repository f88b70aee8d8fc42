"""Figures of the maneuvers (matplotlib, Agg backend, PNG bytes)."""
from __future__ import annotations

import numpy as np

from auvtrack.plotting.run import plt, png_bytes


def _thin(n: int, most: int = 4000) -> slice:
    return slice(None, None, max(1, n // most))


def turning_circle_figure(res) -> bytes:
    m, X, t = res.metrics, res.states, res.t
    k = _thin(len(t))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 5))
    ax.plot(X[k, 1], X[k, 0], lw=1.2)
    ax.plot([0], [0], "ko", ms=4)
    if m["tactical_diameter_L"] is not None:
        i90 = np.searchsorted(t, m["time_to_90_deg_T"])
        i180 = np.searchsorted(t, m["time_to_180_deg_T"])
        ax.plot(X[i90, 1], X[i90, 0], "s", label=f"90 deg: advance {m['advance_L']:.3g} L, "
                f"transfer {m['transfer_L']:.3g} L")
        ax.plot(X[i180, 1], X[i180, 0], "^", label=f"180 deg: tactical diameter "
                f"{m['tactical_diameter_L']:.3g} L")
        ax.legend(loc="best", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y [L] (east)")
    ax.set_ylabel("x [L] (north, initial heading)")
    ax.set_title("track", fontsize=10)
    ax.grid(alpha=0.3)
    ax2.plot(t[k], np.degrees(X[k, 4]), lw=1.2, label="yaw rate r [deg/T]")
    ax2.axhline(m["linear_steady_yaw_rate_deg_per_T"], ls=":", c="k", lw=1,
                label="linear steady state, Eqs. (21)-(22)")
    ax2.set_xlabel("t [T = L/U]")
    ax2.set_ylabel("r [deg/T]")
    ax3 = ax2.twinx()
    ax3.plot(t[k], X[k, 3], c="tab:orange", lw=1, label="sway v [U]")
    ax3.set_ylabel("v [U]", color="tab:orange")
    ax2.legend(loc="center right", fontsize=8)
    ax2.grid(alpha=0.3)
    ax2.set_title(f"steady r = {m['steady_yaw_rate_deg_per_T']:.4g} deg/T, "
                  f"diameter {m['steady_diameter_L']:.3g} L", fontsize=10)
    fig.suptitle(f"turning circle: {m['vehicle']}, stern {m['stern_rudder_deg']:g} deg, "
                 f"bow {m['bow_rudder_deg']:g} deg", fontsize=11)
    return png_bytes(fig)


def zigzag_figure(res) -> bytes:
    m, t = res.metrics, res.t
    k = _thin(len(t))
    h = res.heading_change_deg
    size = abs(m["stern_rudder_deg"] or m["bow_rudder_deg"])
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.plot(t[k], h[k], lw=1.3, label="heading change [deg] (in the turning sense)")
    ax.plot(t[k], size * res.sign[k], lw=1, ls="--",
            label="rudder [deg] (+: the first deflection)")
    for s in (1, -1):
        ax.axhline(s * m["switch_deg"], c="k", lw=0.6, ls=":")
    ax.set_xlabel("t [T = L/U]")
    ax.set_ylabel("deg")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)

    def fmt(v):
        return "n/a" if v is None else f"{v:.3g}"

    ax.set_title(f"zigzag {m['name']}: {m['vehicle']}; overshoots {fmt(m['first_overshoot_deg'])}, "
                 f"{fmt(m['second_overshoot_deg'])} deg; period {fmt(m['period_T'])} T", fontsize=10)
    return png_bytes(fig)
