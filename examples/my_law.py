"""A user's control law through auvtrack's public interface: computed torque (seed §3.2)."""
from dataclasses import dataclass, field

import numpy as np

from auvtrack.control.laws import Controller, Kernels, kernel
from auvtrack.model.vehicle import Coefficients


@kernel
def command(t, meas, ref, cp, cs):
    """Servo laws μ, ν of §3.2, then Eqs. (28)-(29) solved for the rudders (deg)."""
    x, y, psi, v, r, ydot, cos_psi, sin_psi = meas[0], meas[1], meas[2], meas[3], meas[4], \
        meas[5], meas[6], meas[7]
    y_d, ydot_d, yddot_d, psi_d, psidot_d, psiddot_d = ref[0], ref[1], ref[2], ref[3], \
        ref[4], ref[5]
    a11, a12, a21, a22, b11, b12, b21, b22, u, lam_y, lam_psi = cp[0], cp[1], cp[2], cp[3], \
        cp[4], cp[5], cp[6], cp[7], cp[8], cp[9], cp[10]
    mu = yddot_d - 2 * lam_y * (ydot - ydot_d) - lam_y ** 2 * (y - y_d)
    nu = psiddot_d - 2 * lam_psi * (r - psidot_d) - lam_psi ** 2 * (psi - psi_d)
    sway = (mu + v * r * sin_psi) / cos_psi - u * r - a11 * u * v - a12 * u * r
    yaw = nu - a21 * u * v - a22 * u * r
    det = (b11 * b22 - b12 * b21) * u * u
    return (b22 * sway - b12 * yaw) / det, (b11 * yaw - b21 * sway) / det


@dataclass(frozen=True)
class MyComputedTorque(Controller):
    lam: tuple[float, float] = (5.0, 5.0)
    design: Coefficients = field(default_factory=Coefficients)

    kernels = Kernels(command)  # state_rate and post_step: none (a law without state)

    def params(self):
        m = self.design.model_matrices()
        return np.array([*m["a"].ravel(), *m["b"].ravel(), self.design.u, *self.lam])
