"""Rudders from inverse dynamics along the desired trajectory (seed §4.4).

On the trajectory y = y_d, ψ = ψ_d, so r = ψ̇_d, ṙ = ψ̈_d; Eq. (25) gives the sway speed
v = (ẏ_d - u sin ψ_d)/cos ψ_d and its derivative v̇ = (ÿ_d - u r cos ψ_d + v r sin ψ_d)/cos ψ_d;
Eqs. (21)-(22) (drag neglected) solved for the rudders give
    b u² [δs, δb]ᵀ = [v̇ - a11 u v - a12 u r,  ṙ - a21 u v - a22 u r]ᵀ.
No simulation is involved: the result depends on the trajectory (and the vehicle) alone.
All in numpy, sharing no code with the compiled kernels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from auvtrack.model.references import SumOfSines
from auvtrack.engine.simulate import Initial
from auvtrack.model.vehicle import Coefficients
from auvtrack.reproduce.bisection import Bracket, bisect_level


def sines_channel(terms, heading: bool, offset: float, t: np.ndarray):
    """(q, q̇, q̈) of offset + Σ A sin(ωt + φ), in L or rad."""
    q, dq, ddq = np.full_like(t, offset), np.zeros_like(t), np.zeros_like(t)
    for s in terms:
        a, w, ph = s.value(heading), s.omega, math.radians(s.phase_deg)
        arg = w * t + ph
        q = q + a * np.sin(arg)
        dq = dq + a * w * np.cos(arg)
        ddq = ddq - a * w * w * np.sin(arg)
    return q, dq, ddq


@dataclass(frozen=True)
class TrajectoryMotion:
    """Motion that stays exactly on the trajectory (L, U, rad, rad/T and their rates)."""

    t: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    r: np.ndarray
    vdot: np.ndarray
    rdot: np.ndarray


def trajectory_motion(ref: SumOfSines, c: Coefficients, t) -> TrajectoryMotion:
    """v, r and their rates on the trajectory, from Eqs. (23) and (25)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    y, yd, ydd = sines_channel(ref.y, False, ref.y_offset, t)
    psi, psid, psidd = sines_channel(ref.psi, True, math.radians(ref.psi_offset_deg), t)
    u, cp, sp = c.u, np.cos(psi), np.sin(psi)
    v = (yd - u * sp) / cp
    vdot = (ydd - u * psid * cp + v * psid * sp) / cp
    return TrajectoryMotion(t, y, psi, v, psid, vdot, psidd)


def trajectory_rudders_deg(ref: SumOfSines, c: Coefficients, t) -> tuple[np.ndarray, np.ndarray]:
    """(δs, δb) in the equations' unit (deg) that keep the vehicle on the trajectory,
    Eqs. (21)-(22) solved for the rudders."""
    m = trajectory_motion(ref, c, t)
    mats = c.model_matrices()
    a, b, u = mats["a"], mats["b"], c.u
    rhs = np.vstack([m.vdot - a[0, 0] * u * m.v - a[0, 1] * u * m.r,
                     m.rdot - a[1, 0] * u * m.v - a[1, 1] * u * m.r])
    delta = np.linalg.solve(b * u * u, rhs)
    return delta[0], delta[1]


def on_trajectory_initial(ref: SumOfSines, c: Coefficients) -> Initial:
    """The initial state that lies exactly on the trajectory at t = 0."""
    m = trajectory_motion(ref, c, 0.0)
    return Initial(x=0.0, y=float(m.y[0]), psi_deg=math.degrees(m.psi[0]), v=float(m.v[0]),
                   r_deg_per_T=math.degrees(m.r[0]))


def table2_reference(omega: float, psi: str = "cos", psi_ratio: float = 1.0) -> SumOfSines:
    """§4.4: y_d = 2 sin ωt and ψ_d = cos(ωt) (same ω, Table 2's note)."""
    return SumOfSines.seed(2.0, omega, psi_ratio * omega, psi)


@dataclass(frozen=True)
class SteadyState:
    """Steady-state (trajectory-only) saturation for the Table 2 family of trajectories."""

    psi: str = "cos"
    psi_ratio: float = 1.0
    samples: int = 8192  # per period; the sampled maximum is low by ~ (π/samples)²/2

    def max_rudder_deg(self, omega: float, c: Coefficients, which: str = "both") -> float:
        """max over one period of |δs|, |δb| or both, for y_d = 2 sin ωt, ψ_d = cos ωt."""
        ref = table2_reference(omega, self.psi, self.psi_ratio)
        if omega <= 0.0:
            t = np.zeros(1)
        else:
            period = 2 * math.pi / (omega * min(1.0, self.psi_ratio))
            t = np.linspace(0.0, period, self.samples, endpoint=False)
        ds, db = trajectory_rudders_deg(ref, c, t)
        pick = {"both": (ds, db), "stern": (ds,), "bow": (db,)}[which]
        return float(max(np.max(np.abs(x)) for x in pick))

    def saturation(self, c: Coefficients, level_deg: float, lo: float = 0.0, hi: float = 2.0,
                   tol: float = 1e-9) -> Bracket:
        """The trajectory-only saturation frequency: max |δ| = level on the trajectory."""
        return bisect_level(lambda w: self.max_rudder_deg(w, c), lo, hi, level_deg, tol)

    def minimum(self, c: Coefficients, lo: float = 0.0, hi: float = 2.0,
                n: int = 401) -> tuple[float, float]:
        """(ω, max |δ|) at the ω that needs the least rudder (a grid, then a local refine)."""
        from scipy.optimize import minimize_scalar

        grid = np.linspace(lo, hi, n)
        vals = [self.max_rudder_deg(w, c) for w in grid]
        k = int(np.argmin(vals))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, n - 1)]
        res = minimize_scalar(lambda w: self.max_rudder_deg(w, c), bounds=(a, b),
                              method="bounded", options={"xatol": 1e-8})
        return float(res.x), float(res.fun)
