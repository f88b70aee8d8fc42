"""Baseline laws users compare against: LQR and a model-decoupled PID autopilot.

Both are written through the public law contract (``auvtrack.control.contract``), as the
seed's laws in ``core.controllers``, and reuse its model inversion: their parameters hold
the design model's a11..a22, g11..g22, u_U as computed torque's do.
"""
from auvtrack.core import jit
from auvtrack.core.controllers import invert_model, tracking_errors
import numpy as np

# --- LQR --------------------------------------------------------------------------------


@jit(inline="always")
def reference_state(r, u):
    """(cos ψ_d, sin ψ_d, v_d, r_d): the sway speed and yaw rate that move along the reference,
    from ẏ_d = u sin ψ_d + v_d cos ψ_d (Eq. 25) and r_d = ψ̇_d (Eq. 23)."""
    cd, sd = np.cos(r.psi_d_rad), np.sin(r.psi_d_rad)
    return cd, sd, (r.ydot_d_U - u * sd) / cd, r.psidot_d_rad_per_T


@jit(inline="always")
def lqr_command(m, r, p, s):
    """δ = δ_ff(t) - K [ỹ, ψ̃, v - v_d, r - r_d].

    δ_ff inverts the design model along the reference: Eqs. (28)-(29) solved for the rudders
    with ÿ = ÿ_d, ψ̈ = ψ̈_d at ψ = ψ_d, v = v_d, r = r_d (the (30)-(31) inversion evaluated on
    the reference instead of the measurement). K is the LQR gain of Eqs. (21)-(25)
    linearized at straight-line cruise (ψ = v = r = 0); its rows are the stern's (k_s_*) and
    the bow's (k_b_*).
    """
    ey, eyd, ep, epd = tracking_errors(m, r)
    u = p.u_U
    cd, sd, vd, rd = reference_state(r, u)
    a_rhs = (r.yddot_d_U_per_T + vd * rd * sd) / cd - u * rd - p.a11 * u * vd - p.a12 * u * rd
    b_rhs = r.psiddot_d_rad_per_T2 - p.a21 * u * vd - p.a22 * u * rd
    e2, e3 = m.v_U - vd, m.r_rad_per_T - rd
    stern = (p.g11 * a_rhs + p.g12 * b_rhs
             - (p.k_s_y * ey + p.k_s_psi * ep + p.k_s_v * e2 + p.k_s_r * e3))
    bow = (p.g21 * a_rhs + p.g22 * b_rhs
           - (p.k_b_y * ey + p.k_b_psi * ep + p.k_b_v * e2 + p.k_b_r * e3))
    return stern, bow


# --- PID --------------------------------------------------------------------------------
# s = [∫ỹ dt (L·T), ∫ψ̃ dt (rad·T)]
PID_NSTATE = 2


@jit(inline="always")
def pid_servo(m, r, p, s):
    """μ = ÿ_d - k_d,1 dỹ/dt - k_p,1 ỹ - k_i,1 ∫ỹ, ν likewise for ψ̃ (the servo laws of §3.2
    with an integral term)."""
    ey, eyd, ep, epd = tracking_errors(m, r)
    mu = r.yddot_d_U_per_T - p.kd_y * eyd - p.kp_y * ey - p.ki_y * s[0]
    nu = r.psiddot_d_rad_per_T2 - p.kd_psi * epd - p.kp_psi * ep - p.ki_psi * s[1]
    return mu, nu, ey, ep


@jit(inline="always")
def pid_command(m, r, p, s):
    """The rudders giving ÿ = μ, ψ̈ = ν on the design model (Eqs. 30-31)."""
    mu, nu, ey, ep = pid_servo(m, r, p, s)
    return invert_model(mu, nu, m, p)


@jit(inline="always")
def pid_state_rate(m, r, p, s, ydd, psidd, ds):
    """d/dt [∫ỹ, ∫ψ̃] = [ỹ, ψ̃], with conditional integration at the rudder limit.

    While a commanded rudder is beyond the limit, a channel's integrator stops if
    integrating would push that rudder further out: with J = ∂δ/∂(μ, ν) = [[G11/cos ψ, G12],
    [G21/cos ψ, G22]] (Eqs. 30-31), integration moves δ_j at the rate
    J_j1 (-k_i,1 ỹ) + J_j2 (-k_i,2 ψ̃); channel i stops when δ_j J_ji (-k_i,i e_i) > 0.
    """
    mu, nu, ey, ep = pid_servo(m, r, p, s)
    ds[0] = ey
    ds[1] = ep
    if p.anti_windup != 0.0:
        stern, bow = invert_model(mu, nu, m, p)
        lim = p.windup_limit_deg
        c = m.cos_psi
        py = -p.ki_y * ey / c
        pp = -p.ki_psi * ep
        if abs(stern) >= lim:
            if stern * p.g11 * py > 0.0:
                ds[0] = 0.0
            if stern * p.g12 * pp > 0.0:
                ds[1] = 0.0
        if abs(bow) >= lim:
            if bow * p.g21 * py > 0.0:
                ds[0] = 0.0
            if bow * p.g22 * pp > 0.0:
                ds[1] = 0.0
