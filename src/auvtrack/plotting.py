"""Figures laid out like the seed's Figs. 2-4 (matplotlib, Agg backend, PNG bytes)."""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .simulate import Result  # noqa: E402


def png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def plot_signal(ax, result: Result, column: str, label: str | None = None, **kw):
    ax.plot(result.t, result.column(column), label=label, **kw)


def run_figure(result: Result, title: str | None = None) -> bytes:
    """(a) ψ̃, (b) ỹ, (c) δs, (d) δb (command dashed, applied solid)."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    panels = [("error_psi_deg", "(a) heading error psi~ [deg]"),
              ("error_y_L", "(b) sway error y~ [L]"),
              ("delta_s", "(c) stern rudder delta_s [deg]"),
              ("delta_b", "(d) bow rudder delta_b [deg]")]
    for ax, (col, label) in zip(axes.flat, panels):
        if col.startswith("delta"):
            plot_signal(ax, result, f"{col}_cmd_deg", "command", ls="--", lw=1)
            plot_signal(ax, result, f"{col}_deg", "applied", lw=1.2)
            ax.legend(loc="best", fontsize=8)
        else:
            plot_signal(ax, result, col, lw=1.2)
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t [T = L/U]")
    fig.suptitle(title or f"{result.scenario.name}: {result.metrics['verdict']}", fontsize=11)
    return png_bytes(fig)
