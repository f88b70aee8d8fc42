"""Sway/yaw AUV plant on plain floats and arrays (seed §3.1, Eqs. 19-25).

Coefficients travel as one float64 vector indexed by the constants below.
All quantities are the seed's normalized ones: lengths in vehicle lengths L,
speeds in forward speed U, time in T = L/U, heading in rad. The rudder angle
enters the equations in degrees (the seed's convention: docs, "The rudder unit").
"""
import numpy as np
from auvtrack.core import jit

# Index of each coefficient in a coefficient vector (order is part of the API).
M_, IZ, XG, YVDOT, YRDOT, NVDOT, NRDOT, YV, YR, NV, NR, YDS, YDB, NDS, NDB, U = range(16)
N_COEFF = 16
COEFF_NAMES = (
    "m", "I_z", "x_G", "Y_vdot", "Y_rdot", "N_vdot", "N_rdot",
    "Y_v", "Y_r", "N_v", "N_r", "Y_delta_s", "Y_delta_b", "N_delta_s", "N_delta_b", "u",
)

# Plant state vector layout.
X_POS, Y_POS, PSI, V, R = range(5)
N_PLANT = 5


@jit(inline="always")
def mass_matrix(c):
    """Left-hand side of Eqs. (19)-(20): [[m - Y_vdot, m x_G - Y_rdot], [m x_G - N_vdot, I_z - N_rdot]].

    Eq. (20) is printed with ``v`` for the acceleration ``v̇``; the dot was lost.
    """
    return (c[M_] - c[YVDOT], c[M_] * c[XG] - c[YRDOT],
            c[M_] * c[XG] - c[NVDOT], c[IZ] - c[NRDOT])


@jit(inline="always")
def model_matrices(c):
    """a_ij, b_ij of Eqs. (21)-(22), obtained by solving Eqs. (19)-(20) for v̇, ṙ.

    a = M⁻¹ [[Y_v, Y_r - m], [N_v, N_r - m x_G]],  b = M⁻¹ [[Y_δs, Y_δb], [N_δs, N_δb]].
    Returns (a11, a12, a21, a22, b11, b12, b21, b22).
    """
    m11, m12, m21, m22 = mass_matrix(c)
    det = m11 * m22 - m12 * m21
    i11, i12, i21, i22 = m22 / det, -m12 / det, -m21 / det, m11 / det
    f11, f12 = c[YV], c[YR] - c[M_]
    f21, f22 = c[NV], c[NR] - c[M_] * c[XG]
    g11, g12, g21, g22 = c[YDS], c[YDB], c[NDS], c[NDB]
    return (i11 * f11 + i12 * f21, i11 * f12 + i12 * f22,
            i21 * f11 + i22 * f21, i21 * f12 + i22 * f22,
            i11 * g11 + i12 * g21, i11 * g12 + i12 * g22,
            i21 * g11 + i22 * g21, i21 * g12 + i22 * g22)


# Layout of the plant matrices of Eqs. (21)-(22): a_ij, b_ij and M⁻¹ (for drag and loads).
PM_A11, PM_A12, PM_A21, PM_A22, PM_B11, PM_B12, PM_B21, PM_B22 = range(8)
PM_MI11, PM_MI12, PM_MI21, PM_MI22 = range(8, 12)
N_PM = 12


@jit(inline="always")
def plant_matrices(c, out):
    """Fill ``out`` with a_ij, b_ij of Eqs. (21)-(22) and M⁻¹, from coefficients ``c``."""
    m11, m12, m21, m22 = mass_matrix(c)
    det = m11 * m22 - m12 * m21
    out[PM_MI11], out[PM_MI12], out[PM_MI21], out[PM_MI22] = m22 / det, -m12 / det, -m21 / det, m11 / det
    a = model_matrices(c)
    for k in range(8):
        out[k] = a[k]


@jit(inline="always")
def crossflow_drag(v, r, drag_xi, drag_w):
    """d1, d2 of Eqs. (19)-(20) by quadrature along the hull.

    d1 = ρ/2 ∫ C_Dy h(ξ) (v+ξr)³/|v+ξr| dξ,  d2 = the same integrand times ξ.
    ``drag_w`` holds C_Dy h(ξ_q) times the quadrature weight at node ξ_q (normalized
    units: ρ/2 is absorbed by the (ρ/2)L²U² force scale, see ``CrossflowDrag``);
    empty arrays give the seed's model (drag neglected, §3.1).
    """
    d1 = 0.0
    d2 = 0.0
    for q in range(drag_xi.shape[0]):
        w = v + drag_xi[q] * r
        f = drag_w[q] * w * abs(w)
        d1 += f
        d2 += f * drag_xi[q]
    return d1, d2


@jit(inline="always")
def vary_coefficients(t, nominal, var, out):
    """p(t) = p (1 + a sin(ωt + φ)) for each coefficient (seed §4); returns du/dt.

    ``var`` rows are the relative amplitudes a, the frequencies ω (1/T), the phases φ (rad).
    """
    du = 0.0
    for k in range(N_COEFF):
        a = var[0, k]
        if a != 0.0:
            arg = var[1, k] * t + var[2, k]
            out[k] = nominal[k] * (1.0 + a * np.sin(arg))
            if k == U:
                du = nominal[k] * a * var[1, k] * np.cos(arg)
        else:
            out[k] = nominal[k]
    return du


@jit(inline="always")
def plant_rhs(pm, u, du, s, cp, sp, stern_deg, bow_deg, sway_force, yaw_moment, drag_xi, drag_w,
              cx, cy, ds):
    """Eqs. (21)-(25): writes ẋ, ẏ, ψ̇, v̇, ṙ of plant state ``s`` into ``ds``.

    ``pm`` are the plant matrices (:func:`plant_matrices`) of the possibly time-varying
    coefficients, ``u`` the forward speed and ``du`` = du/dt, ``cp``, ``sp`` = cos ψ, sin ψ of
    the true heading, the rudders in degrees, ``sway_force``/``yaw_moment`` external
    normalized loads on the right-hand sides of Eqs. (19)-(20); the cross-flow drag d1, d2
    enters through M⁻¹ (the terms d_v, d_r of Eqs. 21-22). ``cx``, ``cy``: the ocean current
    over ground (earth frame, U), added to Eqs. (24)-(25); the state v and u are then
    velocities through the water (``auvtrack.model.currents``).
    Returns (ÿ, ψ̈), the accelerations the adaptive law may measure (Eq. 28 plus du/dt sin ψ;
    the current is held over a step, so it adds nothing to ÿ).
    """
    v, r = s[V], s[R]
    d1, d2 = crossflow_drag(v, r, drag_xi, drag_w)
    f1 = sway_force - d1
    f2 = yaw_moment - d2
    uv, ur, u2 = u * v, u * r, u * u
    vdot = (pm[PM_A11] * uv + pm[PM_A12] * ur + (pm[PM_B11] * stern_deg + pm[PM_B12] * bow_deg) * u2
            + pm[PM_MI11] * f1 + pm[PM_MI12] * f2)
    rdot = (pm[PM_A21] * uv + pm[PM_A22] * ur + (pm[PM_B21] * stern_deg + pm[PM_B22] * bow_deg) * u2
            + pm[PM_MI21] * f1 + pm[PM_MI22] * f2)
    ds[X_POS] = u * cp - v * sp + cx
    ds[Y_POS] = u * sp + v * cp + cy
    ds[PSI] = r
    ds[V] = vdot
    ds[R] = rdot
    ydd = du * sp + ur * cp + vdot * cp - v * r * sp
    return ydd, rdot


# --- open loop (maneuvers) -------------------------------------------------------------

MAX_SWITCHES = 64


@jit(inline="always")
def _open_loop_rhs(pm, u, X, stern_deg, bow_deg, drag_xi, drag_w, current, ds):
    plant_rhs(pm, u, 0.0, X, np.cos(X[PSI]), np.sin(X[PSI]), stern_deg, bow_deg, 0.0, 0.0,
              drag_xi, drag_w, current[0], current[1], ds)


@jit
def open_loop(coeff, drag_xi, drag_w, current, x0, dt, n_steps, stern_deg, bow_deg,
              switch_rad, sense, out_x, out_sign, switch_t):
    """Classical RK4 of the plant, Eqs. (21)-(25), with the rudders held open loop.

    The command is ``sign`` · (stern_deg, bow_deg), sign = +1 at t = 0. With ``switch_rad``
    > 0 (zigzag) the sign is reversed at the first step where the heading change
    sense·(ψ - ψ0) reaches +switch_rad (sign +1) or -switch_rad (sign -1); the switch times
    go to ``switch_t``. ``current`` = the water's velocity over ground (earth frame, U),
    added to Eqs. (24)-(25) (the plant state v is the sway velocity through the water).
    Saves every step into ``out_x`` (n_steps + 1, 5) and ``out_sign``; returns the number
    of switches. Unlike the closed loop it has no cos ψ = 0 singularity: no law divides by it.
    """
    pm = np.empty(N_PM)
    plant_matrices(coeff, pm)
    u = coeff[U]
    X = x0.copy()
    Xs = np.empty(N_PLANT)
    k1 = np.empty(N_PLANT)
    k2 = np.empty(N_PLANT)
    k3 = np.empty(N_PLANT)
    k4 = np.empty(N_PLANT)
    sign = 1.0
    n_switch = 0
    psi0 = x0[PSI]
    hdt = 0.5 * dt
    for i in range(n_steps + 1):
        if switch_rad > 0.0:
            h = sense * (X[PSI] - psi0)
            if (sign > 0.0 and h >= switch_rad) or (sign < 0.0 and h <= -switch_rad):
                sign = -sign
                if n_switch < switch_t.shape[0]:
                    switch_t[n_switch] = i * dt
                n_switch += 1
        for j in range(N_PLANT):
            out_x[i, j] = X[j]
        out_sign[i] = sign
        if i == n_steps:
            break
        s, b = sign * stern_deg, sign * bow_deg
        _open_loop_rhs(pm, u, X, s, b, drag_xi, drag_w, current, k1)
        for j in range(N_PLANT):
            Xs[j] = X[j] + hdt * k1[j]
        _open_loop_rhs(pm, u, Xs, s, b, drag_xi, drag_w, current, k2)
        for j in range(N_PLANT):
            Xs[j] = X[j] + hdt * k2[j]
        _open_loop_rhs(pm, u, Xs, s, b, drag_xi, drag_w, current, k3)
        for j in range(N_PLANT):
            Xs[j] = X[j] + dt * k3[j]
        _open_loop_rhs(pm, u, Xs, s, b, drag_xi, drag_w, current, k4)
        for j in range(N_PLANT):
            X[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return n_switch
