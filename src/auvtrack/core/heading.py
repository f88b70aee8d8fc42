"""Heading-only laws on plain floats and arrays: the heading channel of seed §3.2 (computed
torque), and the heading forms of the PID and LQR baselines; the sway is free.

One combined rudder δ drives the rudders as (δs, δb) = δ (w_s, w_b); Eq. (29) solved for it,
ψ̈ = a21 u v + a22 u r + (b21 w_s + b22 w_b) u² δ = ν, with the servo ν of §3.2. The sway
channel is not controlled: v evolves freely under Eq. (21). Written through the public law
contract as ``core.controllers``; their parameters hold a21, a22, bw = b21 w_s + b22 w_b,
u_U and the weights w_s, w_b.
"""
from auvtrack.core import jit


@jit(inline="always")
def heading_ct_command(m, r, p, s):
    """δ = (ν - a21 u v - a22 u r) / ((b21 w_s + b22 w_b) u²) (Eq. 29 solved for the combined
    rudder), ν = ψ̈_d - 2λ dψ̃/dt - λ² ψ̃ (§3.2, Eqs. 4-6), ψ̃ = ψ - ψ_d (Eq. 27)."""
    lam, u = p.lam_psi, p.u_U
    ep = m.psi_rad - r.psi_d_rad
    epd = m.r_rad_per_T - r.psidot_d_rad_per_T
    nu = r.psiddot_d_rad_per_T2 - 2.0 * lam * epd - lam * lam * ep
    delta = (nu - p.a21 * u * m.v_U - p.a22 * u * m.r_rad_per_T) / (p.bw * u * u)
    return delta * p.w_s, delta * p.w_b


# --- heading PID; s = [∫ψ̃ dt (rad·T)]
HP_NSTATE = 1


@jit(inline="always")
def heading_pid_servo(m, r, p, s):
    """δ of Eq. (29) solved for the combined rudder with the servo ν = ψ̈_d - k_d dψ̃/dt
    - k_p ψ̃ - k_i ∫ψ̃ dt (the ψ channel of the PID baseline); returns (δ, ψ̃)."""
    u = p.u_U
    ep = m.psi_rad - r.psi_d_rad
    epd = m.r_rad_per_T - r.psidot_d_rad_per_T
    nu = r.psiddot_d_rad_per_T2 - p.kd * epd - p.kp * ep - p.ki * s[0]
    return (nu - p.a21 * u * m.v_U - p.a22 * u * m.r_rad_per_T) / (p.bw * u * u), ep


@jit(inline="always")
def heading_pid_command(m, r, p, s):
    delta, _ = heading_pid_servo(m, r, p, s)
    return delta * p.w_s, delta * p.w_b


@jit(inline="always")
def heading_pid_state_rate(m, r, p, s, ydd, psidd, ds):
    """d/dt ∫ψ̃ = ψ̃, held while the combined rudder is beyond the windup limit and
    integrating would push it further (∂δ/∂∫ψ̃ = -k_i/((b21 w_s + b22 w_b) u²))."""
    delta, ep = heading_pid_servo(m, r, p, s)
    ds[0] = ep
    pushes_out = delta * (-p.ki * ep) / p.bw > 0.0
    if p.anti_windup != 0.0 and abs(delta) >= p.windup_limit_deg and pushes_out:
        ds[0] = 0.0


# --- heading LQR


@jit(inline="always")
def heading_lqr_command(m, r, p, s):
    """δ = δ_ff - K [ψ̃, v, r - ψ̇_d]: δ_ff = (ψ̈_d - a22 u ψ̇_d)/((b21 w_s + b22 w_b) u²) is
    Eq. (29) solved for the combined rudder along the reference (r = ψ̇_d, ṙ = ψ̈_d, v = 0:
    the sway is free and has no reference); K the LQR gain of Eqs. (21)-(23) linearized at
    straight-line cruise for the state [ψ, v, r] and the combined rudder."""
    u = p.u_U
    ff = (r.psiddot_d_rad_per_T2 - p.a22 * u * r.psidot_d_rad_per_T) / (p.bw * u * u)
    delta = ff - (p.k_psi * (m.psi_rad - r.psi_d_rad) + p.k_v * m.v_U
                  + p.k_r * (m.r_rad_per_T - r.psidot_d_rad_per_T))
    return delta * p.w_s, delta * p.w_b
