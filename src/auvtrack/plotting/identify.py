"""The figure of an identification (``auvtrack identify``): per experiment the measured and
simulated outputs and the residuals, and the 95 % confidence ellipses of the most correlated
pairs of identified derivatives. Takes an ``IdentificationResult`` (duck-typed: this layer
sits below the study)."""
from __future__ import annotations

import math

import numpy as np

from auvtrack.plotting.run import plt, png_bytes

CHI2_95_2DOF = 5.991464547107979  # 95 % quantile of χ² with 2 degrees of freedom
MAX_ELLIPSES = 3


def _pairs(names, corr, most=MAX_ELLIPSES):
    pairs = [(abs(corr[i, j]), i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    return [(i, j) for _, i, j in sorted(pairs, reverse=True)[:most]]


def identification_figure(result) -> bytes:
    experiments = result.experiments
    names, corr, cov = result.correlation_names, result.correlation, result.covariance
    pairs = _pairs(names, corr)
    n_rows = len(experiments) + (1 if pairs else 0)
    fig, axes = plt.subplots(n_rows, 3, figsize=(14, 3.1 * n_rows), squeeze=False)
    for row, e in enumerate(experiments):
        log = e.log
        si = log.time_column == "t_s"
        t = e.t_T * result.base.time_unit_s if si else e.t_T
        t_label = "t [s]" if si else "t [T]"
        main = "psi" if "psi" in e.measured else "r"
        ax = axes[row, 0]
        ax.plot(t, e.measured[main], ".", ms=2, c="0.5", label="measured")
        ax.plot(t, e.simulated[main], c="C0", lw=1.2, label="simulated (estimate)")
        ax.set_ylabel(log.columns[main])
        ax.set_title(f"{log.name}: {log.columns[main]}", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        ax = axes[row, 1]
        others = [q for q in e.measured if q != main]
        if others:
            q = others[0]
            ax.plot(t, e.measured[q], ".", ms=2, c="0.5")
            ax.plot(t, e.simulated[q], c="C1", lw=1.2)
            ax.set_ylabel(log.columns[q])
            ax.set_title(f"{log.name}: {log.columns[q]}", fontsize=9)
        ax2 = ax.twinx()
        ax2.step(t, log.stern_deg, where="post", c="C2", lw=0.8, alpha=0.6)
        if np.any(log.bow_deg != 0):
            ax2.step(t, log.bow_deg, where="post", c="C3", lw=0.8, alpha=0.6)
        ax2.set_ylabel("rudders [deg] (stern green, bow red)", fontsize=7)
        ax = axes[row, 2]
        for k, q in enumerate(e.measured):
            ax.plot(t, (e.measured[q] - e.simulated[q]) / e.noise[q], lw=0.6,
                    label=f"{log.columns[q]} / {e.noise[q]:.3g}", c=f"C{k}")
        ax.axhline(0, c="k", lw=0.5)
        ax.set_title("residuals over their noise std", fontsize=9)
        ax.legend(fontsize=7, loc="best")
        for a in axes[row]:
            a.set_xlabel(t_label)
            a.grid(alpha=0.3)
    if pairs:
        ax_row = axes[-1]
        for k, (i, j) in enumerate(pairs):
            ax = ax_row[k]
            c2 = cov[np.ix_([i, j], [i, j])]
            w, V = np.linalg.eigh(c2)
            a = np.linspace(0, 2 * math.pi, 200)
            circle = np.stack([np.cos(a), np.sin(a)])
            pts = V @ (np.sqrt(np.clip(w, 0, None) * CHI2_95_2DOF)[:, None] * circle)
            mi, mj = result.estimates[names[i]], result.estimates[names[j]]
            ax.plot(mi + pts[0], mj + pts[1], c="C0")
            ax.plot([mi], [mj], "k+")
            bi, bj = getattr(result.base.coefficients, names[i]), getattr(
                result.base.coefficients, names[j])
            ax.plot([bi], [bj], "x", c="C3", label=f"{result.base.name}")
            ax.set_xlabel(names[i])
            ax.set_ylabel(names[j])
            ax.set_title(f"95 % region, correlation {corr[i, j]:.3f}", fontsize=9)
            ax.legend(fontsize=7)
            ax.locator_params(nbins=4)
            ax.grid(alpha=0.3)
        for k in range(len(pairs), 3):
            ax_row[k].axis("off")
    fig.tight_layout()
    return png_bytes(fig)
