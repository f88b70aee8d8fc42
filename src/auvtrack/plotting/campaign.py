"""Campaign and sweep figures (PNG bytes)."""
from __future__ import annotations

import numpy as np

from auvtrack.plotting.run import plt, png_bytes

_HISTS = (("rms_error_y_L", "RMS sway error"), ("rms_error_psi_deg", "RMS heading error"),
          ("max_abs_rudder_cmd_deg", "max |rudder command|"))
_UNIT = {"_L": "L", "_m": "m", "_deg": "deg"}


def rudder_note(aggregate: dict, limit_deg: float) -> str:
    """What the runs that did not fail commanded, against the rudder limit."""
    q = aggregate["performance_over_non_failed_runs"]["max_abs_rudder_cmd_deg"]
    limit = "no rudder limit" if not np.isfinite(limit_deg) else \
        f"rudder limit {limit_deg:g} deg"
    if not q.get("n"):
        return f"{limit}; every run failed"
    return f"{limit}; up to {q['max']:.0f} deg of rudder commanded by the runs that did not fail"


def campaign_figure(ds, aggregate: dict, limit_deg: float = np.inf) -> bytes:
    """Histograms of the performance of the non-failed runs, and the failure drivers; the
    title says the rudder limit and the largest rudder the non-failed runs commanded.
    ``ds`` and ``aggregate`` in normalized or SI names."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ok = ~ds["failed"].values.astype(bool)
    si = aggregate.get("units") == "si"
    for ax, (name, label) in zip(axes.flat, _HISTS):
        if si and name.endswith("_L"):
            name = name[:-2] + "_m"
        unit = next(u for k, u in _UNIT.items() if name.endswith(k))
        v = ds[name].values[ok]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=40, color="tab:blue", alpha=0.8)
            q = aggregate["performance_over_non_failed_runs"][name]
            for key, style in (("q50", "-"), ("q95", "--"), ("cvar95", ":")):
                ax.axvline(q[key], color="k", ls=style, lw=1, label=key)
            ax.legend(fontsize=8)
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
    ax = axes[1, 1]
    drivers = aggregate["failure_drivers"][:8]
    if drivers:
        names = [d["input"] for d in drivers][::-1]
        ax.barh(names, [d["strength"] or 0.0 for d in drivers][::-1], color="tab:red")
        ax.set_xlim(0, 1)
        ax.set_xlabel("association with failure (|Cliff's delta| or Cramer's V)")
    else:
        ax.text(0.5, 0.5, "no failure drivers\n(no failures, or all runs failed)",
                ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
    lo, hi = aggregate["failure_rate_ci95"]
    fig.suptitle(f"{aggregate['campaign']}: {aggregate['runs']} runs, failure rate "
                 f"{100 * aggregate['failure_rate']:.2f} % "
                 f"(95 % CI {100 * lo:.2f}-{100 * hi:.2f} %)\n"
                 f"{rudder_note(aggregate, limit_deg)}", fontsize=11)
    fig.tight_layout()
    return png_bytes(fig)


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around grid points (midpoints; the ends mirrored)."""
    v = np.asarray(values, float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def sweep_figure(ds, metric: str, title: str) -> bytes:
    """Heatmap of ``metric`` over a 2-D grid (failed cells grey, crossed), or a line for 1-D."""
    dims = list(ds["stable"].dims)
    z = ds[metric].values.astype(float)
    stable = ds["stable"].values.astype(bool)
    if len(dims) == 1:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        x = ds[dims[0]].values
        ax.plot(x, np.where(stable, z, np.nan), "o-", label="stable")
        if (~stable).any():
            ax.plot(x[~stable], np.zeros((~stable).sum()), "rx", label="failed")
        ax.set_xlabel(dims[0])
        ax.set_ylabel(metric)
        ax.legend()
        ax.grid(alpha=0.3)
    else:
        fig, ax = plt.subplots(figsize=(8, 6))
        xd, yd = dims  # values indexed (x, y): rows of the image are y
        z, stable = z.T, stable.T
        masked = np.ma.masked_where(~stable | ~np.isfinite(z), z)
        positive = masked.count() and masked.min() > 0 and masked.max() > 100 * masked.min()
        from matplotlib.colors import LogNorm
        norm = LogNorm() if positive else None
        ax.set_facecolor("0.8")
        mesh = ax.pcolormesh(_edges(ds[xd].values), _edges(ds[yd].values), masked,
                             shading="flat", cmap="viridis", norm=norm)
        fig.colorbar(mesh, ax=ax, label=metric)
        yy, xx = np.nonzero(~stable)
        if yy.size:
            ax.plot(ds[xd].values[xx], ds[yd].values[yy], "rx", ms=4, label="failed")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_xlabel(xd)
        ax.set_ylabel(yd)
    ax.set_title(title, fontsize=10)
    return png_bytes(fig)
