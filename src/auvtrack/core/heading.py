"""Heading-only laws on plain floats and arrays: the heading channel of seed §3.2 (computed
torque), and the heading forms of the PID and LQR baselines; the sway is free.

One combined rudder δ drives the rudders as (δs, δb) = δ (w_s, w_b); Eq. (29) solved for it,
ψ̈ = a21 u v + a22 u r + (b21 w_s + b22 w_b) u² δ = ν, with the servo ν of §3.2. The sway
channel is not controlled: v evolves freely under Eq. (21). Kernel signatures as in
``core.controllers``.
"""
from auvtrack.core import jit
from auvtrack.core.controllers import MPSI, MR, MV

# cp = [a21, a22, b21 w_s + b22 w_b, u, λ, w_s, w_b]
HD_A21, HD_A22, HD_BW, HD_U, HD_LAM, HD_WS, HD_WB = range(7)
HD_NPARAM = 7


@jit(inline="always")
def heading_ct_command(t, meas, ref, cp, cs):
    """δ = (ν - a21 u v - a22 u r) / ((b21 w_s + b22 w_b) u²) (Eq. 29 solved for the combined
    rudder), ν = ψ̈_d - 2λ dψ̃/dt - λ² ψ̃ (§3.2, Eqs. 4-6), ψ̃ = ψ - ψ_d (Eq. 27)."""
    lam, u = cp[HD_LAM], cp[HD_U]
    ep = meas[MPSI] - ref[3]
    epd = meas[MR] - ref[4]
    nu = ref[5] - 2.0 * lam * epd - lam * lam * ep
    delta = (nu - cp[HD_A21] * u * meas[MV] - cp[HD_A22] * u * meas[MR]) / (cp[HD_BW] * u * u)
    return delta * cp[HD_WS], delta * cp[HD_WB]


# --- heading PID: cp = [a21, a22, b21 w_s + b22 w_b, u, k_p, k_i, k_d, w_s, w_b, windup
# limit (deg), anti-windup]; cs = [∫ψ̃ dt (rad·T)]
HP_KP, HP_KI, HP_KD, HP_WS, HP_WB, HP_LIMIT, HP_AW = range(4, 11)
HP_NPARAM = 11
HP_NSTATE = 1


@jit(inline="always")
def heading_pid_servo(meas, ref, cp, cs):
    """δ of Eq. (29) solved for the combined rudder with the servo ν = ψ̈_d - k_d dψ̃/dt
    - k_p ψ̃ - k_i ∫ψ̃ dt (the ψ channel of the PID baseline); returns (δ, ψ̃)."""
    u = cp[HD_U]
    ep = meas[MPSI] - ref[3]
    epd = meas[MR] - ref[4]
    nu = ref[5] - cp[HP_KD] * epd - cp[HP_KP] * ep - cp[HP_KI] * cs[0]
    return (nu - cp[HD_A21] * u * meas[MV] - cp[HD_A22] * u * meas[MR]) / (cp[HD_BW] * u * u), ep


@jit(inline="always")
def heading_pid_command(t, meas, ref, cp, cs):
    delta, _ = heading_pid_servo(meas, ref, cp, cs)
    return delta * cp[HP_WS], delta * cp[HP_WB]


@jit(inline="always")
def heading_pid_state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs):
    """d/dt ∫ψ̃ = ψ̃, held while the combined rudder is beyond the windup limit and
    integrating would push it further (∂δ/∂∫ψ̃ = -k_i/((b21 w_s + b22 w_b) u²))."""
    delta, ep = heading_pid_servo(meas, ref, cp, cs)
    dcs[0] = ep
    pushes_out = delta * (-cp[HP_KI] * ep) / cp[HD_BW] > 0.0
    if cp[HP_AW] != 0.0 and abs(delta) >= cp[HP_LIMIT] and pushes_out:
        dcs[0] = 0.0


# --- heading LQR: cp = [a21, a22, b21 w_s + b22 w_b, u, K_ψ, K_v, K_r, w_s, w_b]
HL_KPSI, HL_KV, HL_KR, HL_WS, HL_WB = range(4, 9)
HL_NPARAM = 9


@jit(inline="always")
def heading_lqr_command(t, meas, ref, cp, cs):
    """δ = δ_ff - K [ψ̃, v, r - ψ̇_d]: δ_ff = (ψ̈_d - a22 u ψ̇_d)/((b21 w_s + b22 w_b) u²) is
    Eq. (29) solved for the combined rudder along the reference (r = ψ̇_d, ṙ = ψ̈_d, v = 0:
    the sway is free and has no reference); K the LQR gain of Eqs. (21)-(23) linearized at
    straight-line cruise for the state [ψ, v, r] and the combined rudder."""
    u = cp[HD_U]
    ff = (ref[5] - cp[HD_A22] * u * ref[4]) / (cp[HD_BW] * u * u)
    delta = ff - (cp[HL_KPSI] * (meas[MPSI] - ref[3]) + cp[HL_KV] * meas[MV]
                  + cp[HL_KR] * (meas[MR] - ref[4]))
    return delta * cp[HL_WS], delta * cp[HL_WB]
