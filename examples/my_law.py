"""A user's control law through auvtrack's public contract: computed torque (seed §3.2)."""
from dataclasses import dataclass, field
from typing import NamedTuple

from auvtrack import Coefficients, Controller, Kernels, kernel


class Params(NamedTuple):
    """The design model (Eqs. 21-22: a, b, u in U) and the servo gains (1/T)."""

    a11: float
    a12: float
    a21: float
    a22: float
    b11: float
    b12: float
    b21: float
    b22: float
    u_U: float
    lam_y: float
    lam_psi: float


@kernel
def command(m, r, p, s):
    """Servo laws μ, ν of §3.2, then Eqs. (28)-(29) solved for the rudders (deg)."""
    mu = (r.yddot_d_U_per_T - 2 * p.lam_y * (m.ydot_U - r.ydot_d_U)
          - p.lam_y ** 2 * (m.y_L - r.y_d_L))
    nu = (r.psiddot_d_rad_per_T2 - 2 * p.lam_psi * (m.r_rad_per_T - r.psidot_d_rad_per_T)
          - p.lam_psi ** 2 * (m.psi_rad - r.psi_d_rad))
    u, v, rate = p.u_U, m.v_U, m.r_rad_per_T
    sway = (mu + v * rate * m.sin_psi) / m.cos_psi - u * rate - p.a11 * u * v - p.a12 * u * rate
    yaw = nu - p.a21 * u * v - p.a22 * u * rate
    det = (p.b11 * p.b22 - p.b12 * p.b21) * u * u
    return (p.b22 * sway - p.b12 * yaw) / det, (p.b11 * yaw - p.b21 * sway) / det


@dataclass(frozen=True)
class MyComputedTorque(Controller):
    lam: tuple[float, float] = (5.0, 5.0)
    design: Coefficients = field(default_factory=Coefficients)

    Params = Params
    kernels = Kernels(command)  # state_rate and post_step: none (a law without state)

    def params(self):
        m = self.design.model_matrices()
        return Params(*m["a"].ravel(), *m["b"].ravel(), self.design.u, *self.lam)
