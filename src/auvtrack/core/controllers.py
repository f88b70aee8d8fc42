"""Tracking laws of seed §3.2-3.4, written through the public law contract.

Each law is ``command(m, r, p, s)``, and for a law with a state ``state_rate(m, r, p, s,
ydd, psidd, ds)`` and ``post_step(p, s)`` (``auvtrack.control.contract``): ``m`` the
measurement and ``r`` the reference by name, ``p`` the law's parameters by name (its
``Params``), ``s`` its state. Tracking errors follow the seed's Eqs. (26)-(27):
ỹ = y - y_d, ψ̃ = ψ - ψ_d.

The laws that invert the design model read its numbers from ``p``: a11, a12, a21, a22 of
Eqs. (21)-(22), g11..g22 = b⁻¹/u² and the forward speed u_U (``auvtrack.control.laws``
computes them).
"""
import numpy as np
from auvtrack.core import jit

# The loop's measurement array (the contract's Measurement, after t_T, in this order).
MX, MY, MPSI, MV, MR, MYDOT, MCOS, MSIN = range(8)
N_MEAS = 8
N_SENSED = 6  # channels that carry sensor noise: x, y, ψ, v, r, ẏ


@jit(inline="always")
def invert_model(mu, nu, m, p):
    """Rudders that give ÿ = μ and ψ̈ = ν on the design model: Eqs. (30)-(31).

    Eq. (28) solved for the rudders; in the printed (30)-(31) the ``v`` inside the
    b12/b11 brackets is the servo signal ν and ``u ψ̇`` is u r. With G = b⁻¹/u² in ``p``,
    δs = g11 A + g12 B and δb = g21 A + g22 B, A and B the braces of (30)-(31).
    """
    v, r, c = m.v_U, m.r_rad_per_T, m.cos_psi
    u = p.u_U
    a_rhs = (mu + v * r * m.sin_psi) / c - u * r - p.a11 * u * v - p.a12 * u * r
    b_rhs = nu - p.a21 * u * v - p.a22 * u * r
    return p.g11 * a_rhs + p.g12 * b_rhs, p.g21 * a_rhs + p.g22 * b_rhs


@jit(inline="always")
def tracking_errors(m, r):
    """(ỹ, dỹ/dt, ψ̃, dψ̃/dt), Eqs. (26)-(27)."""
    return (m.y_L - r.y_d_L, m.ydot_U - r.ydot_d_U,
            m.psi_rad - r.psi_d_rad, m.r_rad_per_T - r.psidot_d_rad_per_T)


# --- computed torque, §3.2 ------------------------------------------------------

@jit(inline="always")
def ct_servo(r, ey, eyd, ep, epd, lam1, lam2):
    """Servo laws μ, ν of §3.2 (Eq. 4 with K_p = λ², K_v = 2λ, Eqs. 5-6).

    Eq. (4) is printed without its dots: u = q̈_d + K_v dq̃/dt + K_p q̃ with q̃ = q_d - q;
    with the seed's §3.2 sign (ỹ = y - y_d) the gains change sign.
    """
    mu = r.yddot_d_U_per_T - 2.0 * lam1 * eyd - lam1 * lam1 * ey
    nu = r.psiddot_d_rad_per_T2 - 2.0 * lam2 * epd - lam2 * lam2 * ep
    return mu, nu


@jit(inline="always")
def ct_command(m, r, p, s):
    """Computed torque, Eqs. (30)-(31) with the servo laws of §3.2."""
    ey, eyd, ep, epd = tracking_errors(m, r)
    mu, nu = ct_servo(r, ey, eyd, ep, epd, p.lam_y, p.lam_psi)
    return invert_model(mu, nu, m, p)


# --- sliding ("suction") control, §3.4 ------------------------------------------

@jit(inline="always")
def switching(s, phi, use_sign):
    """sgn(s), or sat(s/Φ) in the boundary layer |s| ≤ Φ (§3.4)."""
    if use_sign:
        return np.sign(s)
    x = s / phi
    return min(1.0, max(-1.0, x))


@jit(inline="always")
def sm_command(m, r, p, s):
    """U = B⁻¹(N̈_r - A X - K sat(S/Φ)) of §3.4.

    N̈_r = N̈_d - λ dÑ/dt (the printed "ẏ_r = ẏ_d - λ1 ẏ" lost its tilde), and the
    second row of the printed A matrix has a12 where the model (Eq. 22) has a21.
    Dividing the first row by cos ψ shows U is Eqs. (30)-(31) with the servo
    μ = ÿ_d - λ1 dỹ/dt - k1 sat(s1/Φ1), ν likewise, which is how it is computed.
    """
    ey, eyd, ep, epd = tracking_errors(m, r)
    s1 = eyd + p.lam_y * ey  # sliding surfaces s_i = dÑ_i/dt + λ_i Ñ_i (tildes lost in print)
    s2 = epd + p.lam_psi * ep
    use_sign = p.sign_switching != 0.0
    mu = r.yddot_d_U_per_T - p.lam_y * eyd - p.k_y * switching(s1, p.phi_y, use_sign)
    nu = r.psiddot_d_rad_per_T2 - p.lam_psi * epd - p.k_psi * switching(s2, p.phi_psi, use_sign)
    return invert_model(mu, nu, m, p)


# --- adaptive computed torque, §3.3 ---------------------------------------------
ACC_IDEAL, ACC_FILTERED = 0.0, 1.0
LAW_LYAPUNOV, LAW_SEED = 0.0, 1.0
# s = [p̂1..p̂8, filter states z_y, ż_y, z_ψ, ż_ψ]
AD_NSTATE = 12
FY, FYDOT, FPSI, FPSIDOT = range(8, 12)


@jit(inline="always")
def parameter_functions(a11, a12, a21, a22, b11, b12, b21, b22, u):
    """p1..p8 of §3.3, the linear parameterization of Eqs. (30)-(31).

    The printed p7 has b21 a21; expanding Eq. (31) gives b21 a12 (the seed's typo).
    """
    d = (b11 * b22 - b21 * b12) * u * u
    return np.array([
        b22 / d,
        (b12 * a21 * u - b22 * a11 * u) / d,
        (b12 * a22 * u - b22 * a12 * u - b22 * u) / d,
        b12 / d,
        b21 / d,
        (b21 * a11 * u - b11 * a21 * u) / d,
        (b21 * a12 * u - b11 * a22 * u + b21 * u) / d,
        b11 / d,
    ])


@jit(inline="always")
def parameterized_law(p, mu, nu, cos_psi, sin_psi, v, r):
    """Eqs. (32)-(35): δs = p1 X + p2 v + p3 r - p4 ν, δb = -p5 X + p6 v + p7 r + p8 ν.

    X = (μ + v r sin ψ)/cos ψ. The printed last terms read ``v``: they are ν.
    """
    x = (mu + v * r * sin_psi) / cos_psi
    stern = p[0] * x + p[1] * v + p[2] * r - p[3] * nu
    bow = -p[4] * x + p[5] * v + p[6] * r + p[7] * nu
    return stern, bow


@jit(inline="always")
def ad_command(m, r, p, s):
    """Adaptive computed torque, Eqs. (34)-(35) with the estimates p̂ = s[0:8]."""
    ey, eyd, ep, epd = tracking_errors(m, r)
    mu, nu = ct_servo(r, ey, eyd, ep, epd, p.lam_y, p.lam_psi)
    return parameterized_law(s, mu, nu, m.cos_psi, m.sin_psi, m.v_U, m.r_rad_per_T)


@jit(inline="always")
def regressor(ydd, cos_psi, sin_psi, v, r):
    """Rows of W in Ĥ e = W P̃, e = [(ÿ-μ)/cos ψ, ψ̈-ν] (Eqs. 36-37, rederived).

    Subtracting Eqs. (34)-(35) from the exact inverse (32)-(33) evaluated at the
    true accelerations gives
      row 1: [-X_a, -v, -r,  ψ̈, 0, 0, 0, 0],   row 2: [0, 0, 0, 0, X_a, -v, -r, -ψ̈],
    X_a = (ÿ + v r sin ψ)/cos ψ, with Ĥ = [[p̂1, -p̂4], [-p̂5, p̂8]]. The printed second
    row has the opposite sign, which belongs to Ĥ's second row written as [p̂5, -p̂8].
    Returns X_a (the other entries are v, r, ψ̈).
    """
    return (ydd + v * r * sin_psi) / cos_psi


@jit(inline="always")
def hhat_inv_t_times(p, z1, z2):
    """Ĥ⁻ᵀ [z1, z2] for Ĥ = [[p1, -p4], [-p5, p8]]."""
    det = p[0] * p[7] - p[3] * p[4]
    return (p[7] * z1 + p[4] * z2) / det, (p[3] * z1 + p[0] * z2) / det


@jit(inline="always")
def ad_state_rate(m, r, p, s, ydd, psidd, ds):
    """Adaptation law Eq. (10): dP̂/dt = Γ Wᵀ Ĥ⁻ᵀ D Y, with Y = dÑ/dt + Φ Ñ.

    The error dynamics are  d²Ñ + K_v dÑ + K_p Ñ = D Ĥ⁻¹ W P̃  with D = diag(cos ψ, 1),
    because e's first entry is divided by cos ψ (Eq. 37). Carrying D through the
    Lyapunov derivative (Eqs. 13-14) gives the law above, for which V of Eq. (12)
    never increases. ``p.law = LAW_SEED`` uses the printed law (D = I) instead.
    The accelerations come from the plant (ideal) or from a second-order
    state-variable filter on the measured y, ψ (bandwidth ω_f, damping ζ_f).
    """
    ey, eyd, ep, epd = tracking_errors(m, r)
    psi, v, rate_r, c = m.psi_rad, m.v_U, m.r_rad_per_T, m.cos_psi
    wf, zf = p.filter_bandwidth, p.filter_damping
    fy_acc = wf * wf * (m.y_L - s[FY]) - 2.0 * zf * wf * s[FYDOT]
    fp_acc = wf * wf * (psi - s[FPSI]) - 2.0 * zf * wf * s[FPSIDOT]
    ds[FY] = s[FYDOT]
    ds[FYDOT] = fy_acc
    ds[FPSI] = s[FPSIDOT]
    ds[FPSIDOT] = fp_acc
    if p.acceleration == ACC_FILTERED:
        ydd, psidd = fy_acc, fp_acc
    y1 = eyd + p.phi_y * ey
    y2 = epd + p.phi_psi * ep
    if p.law == LAW_LYAPUNOV:
        y1 *= c
    z1, z2 = hhat_inv_t_times(s, y1, y2)
    xa = regressor(ydd, c, m.sin_psi, v, rate_r)
    w = (-xa * z1, -v * z1, -rate_r * z1, psidd * z1, xa * z2, -v * z2, -rate_r * z2,
         -psidd * z2)
    gamma, lo, hi = adaptation_gains(p)
    for i in range(8):
        rate = gamma[i] * w[i]
        if (s[i] >= hi[i] and rate > 0.0) or (s[i] <= lo[i] and rate < 0.0):
            rate = 0.0  # projection onto the box that keeps Ĥ invertible
        ds[i] = rate


@jit(inline="always")
def adaptation_gains(p):
    """(γ1..γ8, the box's low corner, its high corner) of the adaptive law's ``p``."""
    return ((p.gamma_1, p.gamma_2, p.gamma_3, p.gamma_4, p.gamma_5, p.gamma_6, p.gamma_7,
             p.gamma_8),
            (p.lo_1, p.lo_2, p.lo_3, p.lo_4, p.lo_5, p.lo_6, p.lo_7, p.lo_8),
            (p.hi_1, p.hi_2, p.hi_3, p.hi_4, p.hi_5, p.hi_6, p.hi_7, p.hi_8))


@jit(inline="always")
def ad_post_step(p, s):
    """The estimates kept in their box (the projection of :func:`ad_state_rate`)."""
    _, lo, hi = adaptation_gains(p)
    for i in range(8):
        s[i] = min(hi[i], max(lo[i], s[i]))
