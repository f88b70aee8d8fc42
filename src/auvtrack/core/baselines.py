"""Baseline laws users compare against: LQR and a model-decoupled PID autopilot.

Both are written against the public law interface of ``auvtrack.control.laws`` (the same
signatures as the seed's laws in ``core.controllers``) and reuse its model inversion.
"""
from auvtrack.core import jit
from auvtrack.core.controllers import (A11, A12, A21, A22, G11, G12, G21, G22, MCOS, MR, MV, UD,
                          invert_model, tracking_errors)
import numpy as np

# --- LQR --------------------------------------------------------------------------------
# cp = [a11..a22, G11..G22, u (design model, as computed torque), K (2×4, row-major)]
LQR_K = 9
LQR_NPARAM = 17


@jit(inline="always")
def reference_state(ref, u):
    """(cos ψ_d, sin ψ_d, v_d, r_d): the sway speed and yaw rate that move along the reference,
    from ẏ_d = u sin ψ_d + v_d cos ψ_d (Eq. 25) and r_d = ψ̇_d (Eq. 23)."""
    cd, sd = np.cos(ref[3]), np.sin(ref[3])
    return cd, sd, (ref[1] - u * sd) / cd, ref[4]


@jit(inline="always")
def lqr_command(t, meas, ref, cp, cs):
    """δ = δ_ff(t) - K [ỹ, ψ̃, v - v_d, r - r_d].

    δ_ff inverts the design model along the reference: Eqs. (28)-(29) solved for the rudders
    with ÿ = ÿ_d, ψ̈ = ψ̈_d at ψ = ψ_d, v = v_d, r = r_d (the (30)-(31) inversion evaluated on
    the reference instead of the measurement). K is the LQR gain of Eqs. (21)-(25)
    linearized at straight-line cruise (ψ = v = r = 0).
    """
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    u = cp[UD]
    cd, sd, vd, rd = reference_state(ref, u)
    a_rhs = (ref[2] + vd * rd * sd) / cd - u * rd - cp[A11] * u * vd - cp[A12] * u * rd
    b_rhs = ref[5] - cp[A21] * u * vd - cp[A22] * u * rd
    e2, e3 = meas[MV] - vd, meas[MR] - rd
    k = LQR_K
    stern = (cp[G11] * a_rhs + cp[G12] * b_rhs
             - (cp[k] * ey + cp[k + 1] * ep + cp[k + 2] * e2 + cp[k + 3] * e3))
    bow = (cp[G21] * a_rhs + cp[G22] * b_rhs
           - (cp[k + 4] * ey + cp[k + 5] * ep + cp[k + 6] * e2 + cp[k + 7] * e3))
    return stern, bow


# --- PID --------------------------------------------------------------------------------
# cp = [a11..a22, G11..G22, u, kp1, kp2, ki1, ki2, kd1, kd2, windup limit (deg), anti-windup]
PID_KP1, PID_KP2, PID_KI1, PID_KI2, PID_KD1, PID_KD2, PID_LIMIT, PID_AW = range(9, 17)
PID_NPARAM = 17
# cs = [∫ỹ dt (L·T), ∫ψ̃ dt (rad·T)]
PID_NSTATE = 2


@jit(inline="always")
def pid_servo(meas, ref, cp, cs):
    """μ = ÿ_d - k_d,1 dỹ/dt - k_p,1 ỹ - k_i,1 ∫ỹ, ν likewise for ψ̃ (the servo laws of §3.2
    with an integral term)."""
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    mu = ref[2] - cp[PID_KD1] * eyd - cp[PID_KP1] * ey - cp[PID_KI1] * cs[0]
    nu = ref[5] - cp[PID_KD2] * epd - cp[PID_KP2] * ep - cp[PID_KI2] * cs[1]
    return mu, nu, ey, ep


@jit(inline="always")
def pid_command(t, meas, ref, cp, cs):
    """The rudders giving ÿ = μ, ψ̈ = ν on the design model (Eqs. 30-31)."""
    mu, nu, ey, ep = pid_servo(meas, ref, cp, cs)
    return invert_model(mu, nu, meas, cp)


@jit(inline="always")
def pid_state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs):
    """d/dt [∫ỹ, ∫ψ̃] = [ỹ, ψ̃], with conditional integration at the rudder limit.

    While a commanded rudder is beyond the limit, a channel's integrator stops if
    integrating would push that rudder further out: with J = ∂δ/∂(μ, ν) = [[G11/cos ψ, G12],
    [G21/cos ψ, G22]] (Eqs. 30-31), integration moves δ_j at the rate
    J_j1 (-k_i,1 ỹ) + J_j2 (-k_i,2 ψ̃); channel i stops when δ_j J_ji (-k_i,i e_i) > 0.
    """
    mu, nu, ey, ep = pid_servo(meas, ref, cp, cs)
    dcs[0] = ey
    dcs[1] = ep
    if cp[PID_AW] != 0.0:
        stern, bow = invert_model(mu, nu, meas, cp)
        lim = cp[PID_LIMIT]
        c = meas[MCOS]
        py = -cp[PID_KI1] * ey / c
        pp = -cp[PID_KI2] * ep
        if abs(stern) >= lim:
            if stern * cp[G11] * py > 0.0:
                dcs[0] = 0.0
            if stern * cp[G12] * pp > 0.0:
                dcs[1] = 0.0
        if abs(bow) >= lim:
            if bow * cp[G21] * py > 0.0:
                dcs[0] = 0.0
            if bow * cp[G22] * pp > 0.0:
                dcs[1] = 0.0
