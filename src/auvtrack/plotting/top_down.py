"""Top-down view of an episode (``render_mode="rgb_array"``): the vehicle's track, the
reference y_d at the same instants, and the hull at its current position and heading."""
from __future__ import annotations

import math

import numpy as np

WIDTH_PX, HEIGHT_PX, DPI = 640, 360, 80
WINDOW_L = 16.0  # the view spans this many vehicle lengths along x


def _hull(x: float, y: float, psi: float) -> np.ndarray:
    """A 1 L hull outline (pointed nose) at (x, y), heading psi (rad), as (k, 2) points."""
    s = np.array([[0.5, 0.0], [0.3, 0.06], [-0.45, 0.06], [-0.5, 0.0], [-0.45, -0.06],
                  [0.3, -0.06]])
    c, n = math.cos(psi), math.sin(psi)
    return np.column_stack([x + c * s[:, 0] - n * s[:, 1], y + n * s[:, 0] + c * s[:, 1]])


def top_down(track, scenario, period: float) -> np.ndarray:
    """(HEIGHT_PX, WIDTH_PX, 3) uint8 image of ``track`` = [(x, y, psi, y_d), ...]."""
    from auvtrack.plotting.run import plt

    a = np.asarray(track, dtype=float).reshape(-1, 4)
    a = np.nan_to_num(a)
    fig = plt.figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
    try:
        ax = fig.add_axes((0.08, 0.13, 0.9, 0.78))
        ax.plot(a[:, 0], a[:, 3], "--", color="0.45", lw=1.2, label="reference y_d")
        ax.plot(a[:, 0], a[:, 1], color="tab:blue", lw=1.6, label="vehicle")
        x, y, psi = a[-1, :3]
        ax.fill(*_hull(x, y, psi).T, color="tab:orange", zorder=3)
        x_lo = max(a[:, 0].min() - 1.0, x + 4.0 - WINDOW_L)  # the vehicle 4 L from the right
        ax.set_xlim(x_lo, x_lo + WINDOW_L)
        span = WINDOW_L * HEIGHT_PX / WIDTH_PX / 0.9 * 0.78
        ax.set_ylim(y - span / 2, y + span / 2)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.set_xlabel("x [L]")
        ax.set_ylabel("y [L] (starboard down)")
        ax.invert_yaxis()  # seen from above: +y is to starboard of +x
        t = (len(a) - 1) * period
        ax.set_title(f"{scenario.name}   t = {t:.2f} T   y-y_d = {a[-1, 1] - a[-1, 3]:+.3f} L"
                     f"   psi = {math.degrees(psi):+.1f} deg", fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    finally:
        plt.close(fig)
    return img
