"""Path geometry and line-of-sight guidance on plain floats and arrays.

A path is a chain of segments, one row each of a (n, N_SEG) array: straight legs and
circular arcs (fillets), each starting at (x0, y0) with tangent heading χ0 and constant
curvature κ (0 on a leg; 1/R > 0 turning left, i.e. towards +χ), of length ℓ, at arc length
s0 from the path's start. Lengths in L, headings in rad. The first and last segments are
legs and are extended beyond their ends as straight lines.

The path frame of a point: its projection on the active segment, at arc length s, where
the tangent has heading χ_p(s); the cross-track error e is the signed distance from the
path, positive to the left of the direction of travel. For a vehicle at heading ψ with
sway speed v through the water and forward speed u (Eqs. 23-25), with ψ_r = ψ - χ_p
(Serret-Frenet) and a current whose components along and across the path are V_t, V_n:

    ė = u sin ψ_r + v cos ψ_r + V_n,   ṡ = (u cos ψ_r - v sin ψ_r + V_t) / (1 - κ e),
    χ̇_p = κ ṡ.

On a leg these are Eqs. (24)-(25) rotated by χ_p: e and ψ_r obey the seed's model with
(y, ψ) → (e, ψ_r), which is what lets the seed's laws follow a path unchanged. ė and ṡ are
over ground, as the laws measure ẏ (``auvtrack.model.currents``): the guidance takes the vehicle's
velocity over ground from its navigation.

Guidance kernels (one compiled function per kind, chosen like a controller's kernels) share
one signature and are evaluated in the closed-loop right-hand side before the law:

    guide(X, meas, gp, path, Z, ref, dZ, cx, cy) -> (error y or e (L), heading error (rad),
                                                     progress)

They read the true state ``X`` (for the returned errors, which the metrics use), the
measurement ``meas`` (layout of ``core.controllers``), the guidance parameters ``gp``, the
guidance state [s, y_int] at ``Z[gp[GP_G0]:]`` (after the law's own state) and the ocean
current (cx, cy) over ground (U); they rewrite ``meas`` into the path frame (y → e,
ẏ → ė, ψ → ψ_r), fill the reference ``ref`` = [e_d, ė_d, ë_d, ψ_d - χ_p, ψ̇_d, ψ̈_d] the law
tracks and the guidance state's rates in ``dZ``. ``progress`` is the fraction of the path's
length travelled. :func:`guide_none` (time references) leaves everything as it is.
"""
import numpy as np

from auvtrack.core import jit
from auvtrack.core.controllers import MCOS, MPSI, MR, MSIN, MV, MX, MY, MYDOT
from auvtrack.core.vehicle import PSI, X_POS, Y_POS

# Segment row layout.
SX, SY, SCHI, SKAPPA, SLEN, SS0 = range(6)
N_SEG = 6
# Guidance parameters: number of segments, lookahead Δ (L), integral gain σ, forward speed u
# (U), index of the guidance state in Z, path length (L), sway measured over ground (1) or
# through the water (0), the sway law's pole λ_e (1/T; 0: the sway is free, heading only),
# line-of-sight term on (1) or the bare tangent (0).
(GP_NSEG, GP_LOOKAHEAD, GP_SIGMA, GP_U, GP_G0, GP_LENGTH, GP_GROUND_V, GP_SWAY_POLE,
 GP_LOS) = range(9)
N_GP = 9
# Guidance state (offsets from GP_G0): along-track coordinate s (L), ILOS integral y_int (T).
G_S, G_YINT = range(2)
N_G = 2

CURVATURE_FACTOR_MIN = 0.05  # 1 - κe below this (inside 95 % of a fillet's radius): held there


@jit(inline="always")
def wrap_angle(a):
    """a wrapped to [-π, π)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@jit(inline="always")
def active_segment(path, nseg, s):
    """Index of the segment holding arc length s (the first/last one beyond the ends)."""
    lo, hi = 0, nseg
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if path[mid, SS0] <= s:
            lo = mid
        else:
            hi = mid
    return lo


@jit(inline="always")
def project(path, k, x, y):
    """Projection of (x, y) on segment k: (s, e, χ_p, κ).

    A leg is the line through its start (its extension beyond both ends included); an arc
    is its whole circle, the angle taken nearest the arc's middle.
    """
    x0, y0, chi0, kap = path[k, SX], path[k, SY], path[k, SCHI], path[k, SKAPPA]
    dx, dy = x - x0, y - y0
    if kap == 0.0:
        c, s = np.cos(chi0), np.sin(chi0)
        return path[k, SS0] + dx * c + dy * s, -dx * s + dy * c, chi0, 0.0
    rad = 1.0 / kap  # signed radius; the centre is at p0 + rad·(-sin χ0, cos χ0)
    wx = dx + rad * np.sin(chi0)
    wy = dy - rad * np.cos(chi0)
    d = np.sqrt(wx * wx + wy * wy)
    sk = 1.0 if kap > 0.0 else -1.0
    chi = np.arctan2(sk * wx, -sk * wy)  # tangent heading at the nearest point of the circle
    half = 0.5 * kap * path[k, SLEN]
    turned = wrap_angle(chi - chi0 - half) + half
    return path[k, SS0] + turned / kap, rad - sk * d, chi0 + turned, kap


@jit(inline="always")
def path_point(path, nseg, s):
    """(x, y, χ_p) of the path at arc length s (straight extensions beyond the ends)."""
    k = active_segment(path, nseg, s)
    x0, y0, chi0, kap = path[k, SX], path[k, SY], path[k, SCHI], path[k, SKAPPA]
    sl = s - path[k, SS0]
    if kap == 0.0:
        return x0 + sl * np.cos(chi0), y0 + sl * np.sin(chi0), chi0
    chi = chi0 + kap * sl
    return x0 + (np.sin(chi) - np.sin(chi0)) / kap, y0 - (np.cos(chi) - np.cos(chi0)) / kap, chi


@jit(inline="always")
def path_frame(meas, gp, path, s_state, cx, cy):
    """Path-frame errors of a measurement: (e, ė, ψ_r, κ, s, ṡ, χ_p, w_t, v_w, V_n), the
    Serret-Frenet rates of the module docstring from the kinematics Eqs. (24)-(25) with the
    current (cx, cy) added: ė = w_n and ṡ = w_t/(1 - κe) from the velocity over ground
    (w_t, w_n) in the path frame; v_w is the sway through the water, V_n the current's
    component across the path.

    The active segment is the one holding the integrated along-track state ``s_state``
    (which only picks the segment: s, e, χ_p come from the geometry).
    """
    k = active_segment(path, int(gp[GP_NSEG]), s_state)
    s, e, chi, kap = project(path, k, meas[MX], meas[MY])
    u, v = gp[GP_U], meas[MV]
    if gp[GP_GROUND_V] != 0.0:  # the law measures the sway over ground: v = v_w + v_c
        v -= -cx * meas[MSIN] + cy * meas[MCOS]
    psi_r = wrap_angle(meas[MPSI] - chi)
    c, sn = np.cos(psi_r), np.sin(psi_r)
    cc, sc = np.cos(chi), np.sin(chi)
    v_n = -cx * sc + cy * cc
    e_dot = u * sn + v * c + v_n
    along = u * c - v * sn + cx * cc + cy * sc
    factor = max(CURVATURE_FACTOR_MIN, 1.0 - kap * e)
    s_dot = along / factor
    return e, e_dot, psi_r, kap, s, s_dot, chi, along, v, v_n


@jit(inline="always")
def _to_path_frame(meas, e, e_dot, psi_r):
    meas[MY] = e
    meas[MYDOT] = e_dot
    meas[MPSI] = psi_r
    meas[MCOS] = np.cos(psi_r)
    meas[MSIN] = np.sin(psi_r)


@jit(inline="always")
def true_errors(X, gp, path, s_state, rel):
    """Cross-track error e (L), heading error ψ - ψ_d (rad, wrapped) and progress of the
    true state, ψ_d = χ_p + rel (the metrics and divergence checks use these)."""
    k = active_segment(path, int(gp[GP_NSEG]), s_state)
    s, e, chi, kap = project(path, k, X[X_POS], X[Y_POS])
    return e, wrap_angle(X[PSI] - chi - rel), s / gp[GP_LENGTH]


@jit(inline="always")
def guide_none(X, meas, gp, path, Z, ref, dZ, cx, cy):
    """Time references: nothing to do; the errors are Eqs. (26)-(27), ỹ = y - y_d, ψ̃ = ψ - ψ_d."""
    return X[Y_POS] - ref[0], X[PSI] - ref[3], 0.0


@jit(inline="always")
def los_heading(e, e_dot, y_int, delta, sigma, u, sway_pole):
    """Desired heading relative to the path and its derivatives, (integral) line of sight.

    ψ_d - χ_p = -atan(e_i/Δ) with e_i = e + σ y_int and ẏ_int = Δ e/(Δ² + e_i²)
    (integral LOS, Børhaug, Pavlov & Pettersen 2008; σ = 0 is proportional LOS). Its second
    derivative needs ë, which depends on the rudder; a servo signal stands in for it:

    - ``sway_pole`` λ_e > 0 (fully actuated): the sway is held by computed torque, whose
      servo (Eq. 4, §3.2) makes ë = -2λ_e ė - λ_e² e exactly on the model;
    - λ_e = 0 (heading only): the ë of the guided motion ė* = u sin(ψ_d - χ_p) =
      -u e_i/√(Δ² + e_i²), i.e. d/dt ė* = -u Δ² ė_i/(Δ² + e_i²)^{3/2} with the measured ė_i.

    Returns (ψ_d - χ_p, d/dt (ψ_d - χ_p), d²/dt² (ψ_d - χ_p), ẏ_int).
    """
    d2 = delta * delta
    ei = e + sigma * y_int
    q = d2 + ei * ei
    yint_dot = delta * e / q if sigma > 0.0 else 0.0
    ei_dot = e_dot + sigma * yint_dot
    rel = -np.arctan(ei / delta)
    rel_dot = -delta * ei_dot / q
    if sway_pole > 0.0:
        e_ddot = -2.0 * sway_pole * e_dot - sway_pole * sway_pole * e
    else:
        e_ddot = -u * d2 * ei_dot / (q * np.sqrt(q))
    ei_ddot = e_ddot + sigma * delta * (e_dot * q - 2.0 * e * ei * ei_dot) / (q * q)
    rel_ddot = -delta * ei_ddot / q + 2.0 * delta * ei * ei_dot * ei_dot / (q * q)
    return rel, rel_dot, rel_ddot, yint_dot


@jit(inline="always")
def guide_path(X, meas, gp, path, Z, ref, dZ, cx, cy):
    """Path following, both ways (module docstring): the measurement rewritten into the path
    frame (y → e, ẏ → ė over ground, ψ → ψ_r) and the reference the law tracks.

    Sway output e with reference 0: in the path frame the seed's Eq. (28) for ë holds with
    ψ → ψ_r except for the turning of the frame, ë = [Eq. (28) in (e, ψ_r)] - χ̇_p w_t
    (w_t the tangential speed over ground), so the reference carries ë_d = χ̇_p w_t and
    computed torque's servo laws (Eqs. 4-6) give ë + 2λ1 ė + λ1² e = 0, exactly on a leg
    (κ = 0), in a constant current too.

    Heading output ψ_d = χ_p + rel: rel = 0 (the bare tangent, ``GP_LOS`` off) or the
    line-of-sight angle of :func:`los_heading`, which is the heading-only way (sway free,
    ``GP_SWAY_POLE`` 0) and, for a fully-actuated law, a guidance term added to the seed's
    heading output. ψ̇_d = χ̇_p + (rel)˙, ψ̈_d = κ s̈ + (rel)¨ (s̈ without its
    rudder-dependent v̇ term); the laws read dψ̃/dt = r - ψ̇_d (Eqs. 26-27). For small errors
    and a heading loop much faster than u/Δ, heading-only LOS gives ė ≈ -(u/Δ) e: the
    cross-track error decays at the rate u/Δ.
    """
    g0 = int(gp[GP_G0])
    e, e_dot, psi_r, kap, s, s_dot, chi, along, v, v_n = path_frame(meas, gp, path,
                                                                    Z[g0 + G_S], cx, cy)
    chi_dot = kap * s_dot
    c, sn = np.cos(psi_r), np.sin(psi_r)
    u = gp[GP_U]
    factor = max(CURVATURE_FACTOR_MIN, 1.0 - kap * e)
    along_dot = (-u * sn - v * c) * (meas[MR] - chi_dot) + chi_dot * v_n
    s_ddot = (along_dot + along * kap * e_dot / factor) / factor
    rel = rel_dot = rel_ddot = yint_dot = 0.0
    if gp[GP_LOS] != 0.0:
        rel, rel_dot, rel_ddot, yint_dot = los_heading(
            e, e_dot, Z[g0 + G_YINT], gp[GP_LOOKAHEAD], gp[GP_SIGMA], u, gp[GP_SWAY_POLE])
    _to_path_frame(meas, e, e_dot, psi_r)
    ref[0] = 0.0
    ref[1] = 0.0
    ref[2] = chi_dot * along
    ref[3] = rel
    ref[4] = chi_dot + rel_dot
    ref[5] = kap * s_ddot + rel_ddot
    dZ[g0 + G_S] = s_dot
    dZ[g0 + G_YINT] = yint_dot
    return true_errors(X, gp, path, Z[g0 + G_S], rel)
