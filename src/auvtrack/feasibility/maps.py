"""Feasibility map of the §4.4 family y_d = a sin ωt, ψ_d = cos ωt over amplitude × ω."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvtrack.model.shaping import inverse_rudders_deg
from auvtrack.model.vehicle import Coefficients

AMPLITUDES_L = np.linspace(0.1, 4.0, 79)
OMEGAS = np.linspace(0.02, 2.5, 125)
SAMPLES = 256  # per period


@dataclass(frozen=True)
class SineMap:
    amplitudes_L: np.ndarray
    omegas: np.ndarray
    max_rudder_deg: np.ndarray   # (amplitude, omega)

    def feasible(self, limit_deg: float) -> np.ndarray:
        return self.max_rudder_deg <= limit_deg

    def boundary(self, amplitude_L: float, limit_deg: float) -> list[float]:
        """The ω where the demand crosses the limit at one amplitude (linear interpolation
        on the grid row nearest to it)."""
        i = int(np.argmin(np.abs(self.amplitudes_L - amplitude_L)))
        f = self.max_rudder_deg[i] - limit_deg
        k = np.nonzero(np.sign(f[:-1]) != np.sign(f[1:]))[0]
        w = self.omegas
        return [float(w[j] - f[j] * (w[j + 1] - w[j]) / (f[j + 1] - f[j])) for j in k]


def sine_map(c: Coefficients | None = None, amplitudes_L=AMPLITUDES_L,
             omegas=OMEGAS, psi_amplitude_rad: float = 1.0) -> SineMap:
    """Trajectory-only max(|δs|, |δb|) over one period for every (a, ω), one vectorised
    inverse-dynamics pass (sampled: low by about (π/SAMPLES)²/2 relative); ``c`` defaults
    to the seed's coefficients (made on the call: importing this module calls nothing
    compiled)."""
    if c is None:
        c = Coefficients()
    a = np.asarray(amplitudes_L, float)[:, None, None]
    w = np.asarray(omegas, float)[None, :, None]
    th = np.linspace(0.0, 2 * math.pi, SAMPLES, endpoint=False)[None, None, :]
    shape = np.broadcast_shapes(a.shape, w.shape, th.shape)
    s, co = np.sin(th), np.cos(th)
    q = [a * s, a * w * co, -a * w * w * s, psi_amplitude_rad * co,
         -psi_amplitude_rad * w * s, -psi_amplitude_rad * w * w * co]
    q = np.array([np.broadcast_to(x, shape).ravel() for x in q])
    ds, db = inverse_rudders_deg(q, c)
    worst = np.maximum(np.abs(ds), np.abs(db)).reshape(shape).max(axis=2)
    return SineMap(np.asarray(amplitudes_L, float), np.asarray(omegas, float), worst)
