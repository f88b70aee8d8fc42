"""A log's rudders replayed through the plant: the compiled RK4 of Eqs. (21)-(25).

The rudder angles of a log are the applied ones, held between samples; between two samples
the plant is integrated by classical RK4 (the integrator of ``core.vehicle.open_loop`` and of
the closed-loop engine, on the same ``core.vehicle.plant_rhs``) in equal steps of at most
``max_dt``, so uneven sample times are followed exactly. Unlike the closed-loop engine it has
no cos ψ = 0 singularity (no law divides by it), which every turning circle passes.

Several coefficient sets and initial states run in one call (a fitted trajectory and its
finite-difference neighbours, for the Jacobian of the output-error fit).
"""
from __future__ import annotations

import math

import numpy as np

from auvtrack.core import jit
from auvtrack.core import vehicle as core

N_STATE = core.N_PLANT  # x [L], y [L], ψ [rad], v [U], r [rad/T]


@jit(inline="always")
def _rhs(pm, u, X, stern_deg, bow_deg, drag_xi, drag_w, ds):
    core.plant_rhs(pm, u, 0.0, X, np.cos(X[core.PSI]), np.sin(X[core.PSI]), stern_deg, bow_deg,
                   0.0, 0.0, drag_xi, drag_w, 0.0, 0.0, ds)


@jit
def replay_runs(coeffs, drag_xi, drag_w, x0, t, stern_deg, bow_deg, max_dt, out):
    """Runs of the plant, one per row of ``coeffs`` (k, N_COEFF; rudder derivatives per
    degree, the kernel's vector) and ``x0`` (k, 5), through the sample times ``t`` (n,) in T
    with the rudders ``stern_deg[i]``, ``bow_deg[i]`` held over [t_i, t_i+1). Writes the
    state at every sample into ``out`` (k, n, 5)."""
    k = coeffs.shape[0]
    n = t.shape[0]
    pm = np.empty(core.N_PM)
    X = np.empty(N_STATE)
    Xs = np.empty(N_STATE)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    for run in range(k):
        core.plant_matrices(coeffs[run], pm)
        u = coeffs[run, core.U]
        for j in range(N_STATE):
            X[j] = x0[run, j]
            out[run, 0, j] = X[j]
        for i in range(n - 1):
            span = t[i + 1] - t[i]
            m = int(math.ceil(span / max_dt - 1e-9))
            if m < 1:
                m = 1
            dt = span / m
            hdt = 0.5 * dt
            s, b = stern_deg[i], bow_deg[i]
            for _ in range(m):
                _rhs(pm, u, X, s, b, drag_xi, drag_w, k1)
                for j in range(N_STATE):
                    Xs[j] = X[j] + hdt * k1[j]
                _rhs(pm, u, Xs, s, b, drag_xi, drag_w, k2)
                for j in range(N_STATE):
                    Xs[j] = X[j] + hdt * k2[j]
                _rhs(pm, u, Xs, s, b, drag_xi, drag_w, k3)
                for j in range(N_STATE):
                    Xs[j] = X[j] + dt * k3[j]
                _rhs(pm, u, Xs, s, b, drag_xi, drag_w, k4)
                for j in range(N_STATE):
                    X[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
            for j in range(N_STATE):
                out[run, i + 1, j] = X[j]


def replay(coeffs: np.ndarray, drag_xi: np.ndarray, drag_w: np.ndarray, x0: np.ndarray,
           t_T: np.ndarray, stern_deg: np.ndarray, bow_deg: np.ndarray,
           max_dt: float) -> np.ndarray:
    """(k, n, 5) states of :func:`replay_runs` (allocated here)."""
    coeffs = np.ascontiguousarray(np.atleast_2d(coeffs), dtype=float)
    x0 = np.ascontiguousarray(np.atleast_2d(x0), dtype=float)
    out = np.empty((coeffs.shape[0], t_T.size, N_STATE))
    replay_runs(coeffs, np.ascontiguousarray(drag_xi, float), np.ascontiguousarray(drag_w, float),
                x0, np.ascontiguousarray(t_T, float), np.ascontiguousarray(stern_deg, float),
                np.ascontiguousarray(bow_deg, float), float(max_dt), out)
    return out
