"""Tracking laws of seed §3.2-3.4 on plain floats and arrays.

Every controller is three ``@njit`` functions with the same signatures, so the
simulator kernel is specialised on them without knowing which law it runs:

- ``command(t, meas, ref, cp, cs) -> (stern_deg, bow_deg)``
- ``state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs)``: writes d(cs)/dt into ``dcs``
- ``post_step(cp, cs)``: projection of the state after an integrator step

``meas`` = [x, y, ψ, v, r, ẏ, cos ψ, sin ψ] (measured; the trigonometry of the measured
heading is computed once per evaluation), ``ref`` = [y_d, ẏ_d, ÿ_d, ψ_d, ψ̇_d, ψ̈_d],
``cp`` the law's parameters (layouts below), ``cs`` its state (adaptive estimates).
Tracking errors follow the seed's Eqs. (26)-(27): ỹ = y - y_d, ψ̃ = ψ - ψ_d.
"""
import numpy as np
from auvtrack.core import jit

# Measurement vector layout.
MX, MY, MPSI, MV, MR, MYDOT, MCOS, MSIN = range(8)
N_MEAS = 8
N_SENSED = 6  # channels that carry sensor noise: x, y, ψ, v, r, ẏ

# --- model inversion shared by computed torque and sliding control -------------
# cp[0:4] = a11 a12 a21 a22 of the design model, cp[4:8] = the inverse of its b matrix
# divided by u², cp[8] = u (see ``auvtrack.control.laws`` for the packing).
A11, A12, A21, A22, G11, G12, G21, G22, UD = range(9)


@jit(inline="always")
def invert_model(mu, nu, meas, cp):
    """Rudders that give ÿ = μ and ψ̈ = ν on the design model: Eqs. (30)-(31).

    Eq. (28) solved for the rudders; in the printed (30)-(31) the ``v`` inside the
    b12/b11 brackets is the servo signal ν and ``u ψ̇`` is u r. With G = b⁻¹/u² packed
    in ``cp``, δs = G11 A + G12 B and δb = G21 A + G22 B, A and B the braces of (30)-(31).
    """
    v, r, c = meas[MV], meas[MR], meas[MCOS]
    u = cp[UD]
    a_rhs = (mu + v * r * meas[MSIN]) / c - u * r - cp[A11] * u * v - cp[A12] * u * r
    b_rhs = nu - cp[A21] * u * v - cp[A22] * u * r
    return cp[G11] * a_rhs + cp[G12] * b_rhs, cp[G21] * a_rhs + cp[G22] * b_rhs


@jit(inline="always")
def tracking_errors(meas, ref):
    """(ỹ, dỹ/dt, ψ̃, dψ̃/dt), Eqs. (26)-(27)."""
    return (meas[MY] - ref[0], meas[MYDOT] - ref[1],
            meas[MPSI] - ref[3], meas[MR] - ref[4])


@jit(inline="always")
def no_state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs):
    pass


@jit(inline="always")
def no_post_step(cp, cs):
    pass


# --- computed torque, §3.2 ------------------------------------------------------
# cp = [a11..a22, G11..G22, u, λ1, λ2]
CT_LAM1, CT_LAM2 = 9, 10
CT_NPARAM = 11


@jit(inline="always")
def ct_servo(ref, ey, eyd, ep, epd, lam1, lam2):
    """Servo laws μ, ν of §3.2 (Eq. 4 with K_p = λ², K_v = 2λ, Eqs. 5-6).

    Eq. (4) is printed without its dots: u = q̈_d + K_v dq̃/dt + K_p q̃ with q̃ = q_d - q;
    with the seed's §3.2 sign (ỹ = y - y_d) the gains change sign.
    """
    mu = ref[2] - 2.0 * lam1 * eyd - lam1 * lam1 * ey
    nu = ref[5] - 2.0 * lam2 * epd - lam2 * lam2 * ep
    return mu, nu


@jit(inline="always")
def ct_command(t, meas, ref, cp, cs):
    """Computed torque, Eqs. (30)-(31) with the servo laws of §3.2."""
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    mu, nu = ct_servo(ref, ey, eyd, ep, epd, cp[CT_LAM1], cp[CT_LAM2])
    return invert_model(mu, nu, meas, cp)


# --- sliding ("suction") control, §3.4 ------------------------------------------
# cp = [a11..a22, G11..G22, u, λ1, λ2, k1, k2, Φ1, Φ2, switching (0 sat, 1 sgn)]
SM_LAM1, SM_LAM2, SM_K1, SM_K2, SM_PHI1, SM_PHI2, SM_SWITCH = range(9, 16)
SM_NPARAM = 16


@jit(inline="always")
def switching(s, phi, use_sign):
    """sgn(s), or sat(s/Φ) in the boundary layer |s| ≤ Φ (§3.4)."""
    if use_sign:
        return np.sign(s)
    x = s / phi
    return min(1.0, max(-1.0, x))


@jit(inline="always")
def sm_command(t, meas, ref, cp, cs):
    """U = B⁻¹(N̈_r - A X - K sat(S/Φ)) of §3.4.

    N̈_r = N̈_d - λ dÑ/dt (the printed "ẏ_r = ẏ_d - λ1 ẏ" lost its tilde), and the
    second row of the printed A matrix has a12 where the model (Eq. 22) has a21.
    Dividing the first row by cos ψ shows U is Eqs. (30)-(31) with the servo
    μ = ÿ_d - λ1 dỹ/dt - k1 sat(s1/Φ1), ν likewise, which is how it is computed.
    """
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    s1 = eyd + cp[SM_LAM1] * ey  # sliding surfaces s_i = dÑ_i/dt + λ_i Ñ_i (tildes lost in print)
    s2 = epd + cp[SM_LAM2] * ep
    use_sign = cp[SM_SWITCH] != 0.0
    mu = ref[2] - cp[SM_LAM1] * eyd - cp[SM_K1] * switching(s1, cp[SM_PHI1], use_sign)
    nu = ref[5] - cp[SM_LAM2] * epd - cp[SM_K2] * switching(s2, cp[SM_PHI2], use_sign)
    return invert_model(mu, nu, meas, cp)


# --- adaptive computed torque, §3.3 ---------------------------------------------
# cp = [λ1, λ2, φ1, φ2, γ1..γ8, lo1..lo8, hi1..hi8, acceleration source, ω_f, ζ_f, law]
AD_LAM1, AD_LAM2, AD_PHI1, AD_PHI2 = range(4)
AD_GAMMA = 4
AD_LO = 12
AD_HI = 20
AD_ACC, AD_WF, AD_ZF, AD_LAW = 28, 29, 30, 31
AD_NPARAM = 32
ACC_IDEAL, ACC_FILTERED = 0.0, 1.0
LAW_LYAPUNOV, LAW_SEED = 0.0, 1.0
# cs = [p̂1..p̂8, filter states z_y, ż_y, z_ψ, ż_ψ]
AD_NSTATE = 12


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
def ad_command(t, meas, ref, cp, cs):
    """Adaptive computed torque, Eqs. (34)-(35) with the estimates p̂ = cs[0:8]."""
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    mu, nu = ct_servo(ref, ey, eyd, ep, epd, cp[AD_LAM1], cp[AD_LAM2])
    return parameterized_law(cs, mu, nu, meas[MCOS], meas[MSIN], meas[MV], meas[MR])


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
def ad_state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs):
    """Adaptation law Eq. (10): dP̂/dt = Γ Wᵀ Ĥ⁻ᵀ D Y, with Y = dÑ/dt + Φ Ñ.

    The error dynamics are  d²Ñ + K_v dÑ + K_p Ñ = D Ĥ⁻¹ W P̃  with D = diag(cos ψ, 1),
    because e's first entry is divided by cos ψ (Eq. 37). Carrying D through the
    Lyapunov derivative (Eqs. 13-14) gives the law above, for which V of Eq. (12)
    never increases. ``law = LAW_SEED`` uses the printed law (D = I) instead.
    The accelerations come from the plant (ideal) or from a second-order
    state-variable filter on the measured y, ψ (bandwidth ω_f, damping ζ_f).
    """
    ey, eyd, ep, epd = tracking_errors(meas, ref)
    psi, v, r, c = meas[MPSI], meas[MV], meas[MR], meas[MCOS]
    wf, zf = cp[AD_WF], cp[AD_ZF]
    fy_acc = wf * wf * (meas[MY] - cs[8]) - 2.0 * zf * wf * cs[9]
    fp_acc = wf * wf * (psi - cs[10]) - 2.0 * zf * wf * cs[11]
    dcs[8] = cs[9]
    dcs[9] = fy_acc
    dcs[10] = cs[11]
    dcs[11] = fp_acc
    if cp[AD_ACC] == ACC_FILTERED:
        ydd, psidd = fy_acc, fp_acc
    y1 = eyd + cp[AD_PHI1] * ey
    y2 = epd + cp[AD_PHI2] * ep
    if cp[AD_LAW] == LAW_LYAPUNOV:
        y1 *= c
    z1, z2 = hhat_inv_t_times(cs, y1, y2)
    xa = regressor(ydd, c, meas[MSIN], v, r)
    w = (-xa * z1, -v * z1, -r * z1, psidd * z1, xa * z2, -v * z2, -r * z2, -psidd * z2)
    for i in range(8):
        rate = cp[AD_GAMMA + i] * w[i]
        if (cs[i] >= cp[AD_HI + i] and rate > 0.0) or (cs[i] <= cp[AD_LO + i] and rate < 0.0):
            rate = 0.0  # projection onto the box that keeps Ĥ invertible
        dcs[i] = rate


@jit(inline="always")
def ad_post_step(cp, cs):
    for i in range(8):
        cs[i] = min(cp[AD_HI + i], max(cp[AD_LO + i], cs[i]))
