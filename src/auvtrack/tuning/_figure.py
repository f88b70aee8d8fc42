"""tuning.png: the objective over the evaluations, and the landscape over one or two gains."""
from __future__ import annotations

import numpy as np

from auvtrack.plotting.run import plt, png_bytes


def _label_125(value, _position=None) -> str:
    """A log axis's tick label: 1, 2 and 5 times a power of ten, plainly written."""
    if value <= 0:
        return ""
    lead = value / 10.0 ** np.floor(np.log10(value) + 1e-9)
    return f"{value:g}" if min(abs(lead - 1), abs(lead - 2), abs(lead - 5)) < 1e-6 else ""


def _log_axis(axis) -> None:
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(_label_125))
    axis.set_minor_formatter(FuncFormatter(_label_125))


def tuning_figure(result) -> bytes:
    """Left: each candidate's objective in order (within the failure bound: dots; above it:
    crosses) with the best so far, and its failure rate. Right: the landscape: objective
    and failure rate over the gain (one gain), or the candidates over the first two gains
    coloured by objective (crosses: above the failure bound); the best marked."""
    h = result.history
    n = np.array([c.number for c in h])
    obj = np.array([c.objective for c in h], float)
    rate = np.array([c.failure_rate for c in h])
    ok = rate <= result.max_failure_rate
    fig, (ax, land) = plt.subplots(1, 2, figsize=(12, 4.8))
    name = result.objective.name
    finite = np.isfinite(obj)
    ax.plot(n[ok & finite], obj[ok & finite], "o", color="tab:blue",
            label=f"failure rate <= {result.max_failure_rate:g}")
    ax.plot(n[~ok & finite], obj[~ok & finite], "x", color="tab:red", label="above the bound")
    running, best = [], np.inf
    for c in h:
        if c.failure_rate <= result.max_failure_rate and np.isfinite(c.objective):
            best = min(best, c.objective)
        running.append(best)
    if np.isfinite(running).any():
        ax.step(n, running, where="post", color="k", lw=1, label="best within the bound")
    ax.set_xlabel("evaluation (candidate number)")
    ax.set_ylabel(name)
    if finite.any() and np.all(obj[finite] > 0) and obj[finite].max() > 20 * obj[finite].min():
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    twin = ax.twinx()
    twin.plot(n, 100 * rate, ".", color="tab:gray", ms=4)
    twin.axhline(100 * result.max_failure_rate, color="tab:gray", ls=":", lw=1)
    twin.set_ylabel("failure rate on the tuning runs [%] (grey)")
    ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=3, frameon=False)
    _landscape(land, result, obj, rate, ok)
    b = result.best
    lo, hi = b.failure_rate_ci95
    title = (f"{result.spec.name}: {len(h)} candidates x {result.runs} runs; best "
             f"{', '.join(f'{k} = {v:.4g}' for k, v in b.gains.items())}\n{name} "
             f"{b.objective:.4g}, failure rate {100 * b.failure_rate:.1f} % (95 % CI "
             f"{100 * lo:.1f}-{100 * hi:.1f} %) on the tuning runs")
    v = result.verification
    if v is not None:
        t, u = v["tuned"], v["untuned"]
        title += (f"; on {v['runs']} fresh runs {100 * t['failure_rate']:.1f} % "
                  f"({100 * t['failure_rate_ci95'][1]:.1f} % upper), untuned "
                  f"{100 * u['failure_rate']:.1f} %")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    return png_bytes(fig)


def _landscape(ax, result, obj, rate, ok) -> None:
    gains = result.gains
    h = result.history
    best = result.best
    finite = np.isfinite(obj)
    if len(gains) == 1:
        g = gains[0]
        x = np.array([c.gains[g.key] for c in h])
        ax.plot(x[ok & finite], obj[ok & finite], "o", color="tab:blue")
        ax.plot(x[~ok & finite], obj[~ok & finite], "x", color="tab:red")
        ax.plot([best.gains[g.key]], [best.objective], "*", ms=16, color="gold",
                markeredgecolor="k", label="best")
        ax.set_xlabel(f"{g.key} ({g.scale} scale)")
        if g.log:
            ax.set_xscale("log")
            _log_axis(ax.xaxis)
        ax.set_ylabel(result.objective.name)
        if finite.any() and np.all(obj[finite] > 0) and \
                obj[finite].max() > 20 * obj[finite].min():
            ax.set_yscale("log")
        twin = ax.twinx()
        order = np.argsort(x)
        twin.plot(x[order], 100 * rate[order], "-", color="tab:gray", lw=1)
        twin.axhline(100 * result.max_failure_rate, color="tab:gray", ls=":", lw=1)
        twin.set_ylabel("failure rate [%] (grey)")
        ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), frameon=False)
    else:
        gx, gy = gains[0], gains[1]
        x = np.array([c.gains[gx.key] for c in h])
        y = np.array([c.gains[gy.key] for c in h])
        sel = ok & finite
        if sel.any():
            sc = ax.scatter(x[sel], y[sel], c=obj[sel], cmap="viridis_r", s=36,
                            edgecolors="k", linewidths=0.4)
            fig = ax.figure
            fig.colorbar(sc, ax=ax, label=f"{result.objective.name} (within the bound)")
        ax.scatter(x[~sel], y[~sel], marker="x", color="tab:red", s=30,
                   label="failure rate above the bound")
        for xi, yi, r in zip(x[~sel], y[~sel], rate[~sel]):
            ax.annotate(f"{100 * r:.0f}%", (xi, yi), fontsize=6, color="tab:red",
                        xytext=(2, 2), textcoords="offset points")
        ax.plot([best.gains[gx.key]], [best.gains[gy.key]], "*", ms=18, color="gold",
                markeredgecolor="k", label="best")
        ax.set_xlim(gx.low, gx.high)
        ax.set_ylim(gy.low, gy.high)
        if gx.log:
            ax.set_xscale("log")
            _log_axis(ax.xaxis)
        if gy.log:
            ax.set_yscale("log")
            _log_axis(ax.yaxis)
        ax.set_ylabel(gy.key)
        more = f" (of {len(gains)} gains)" if len(gains) > 2 else ""
        ax.set_xlabel(f"{gx.key}: the candidates over the first two gains{more}")
        ax.legend(fontsize=8, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2,
                  frameon=False)
    ax.grid(alpha=0.3)
