"""Plain-Python twins of the compiled closed loop, written straight from the seed's equations.

They share none of the kernel's plant, laws or integrator: the plant solves Eqs. (19)-(20)
with ``numpy.linalg.solve`` at every call, computed torque and sliding control solve
Eqs. (28)-(29) = servo for the rudders, the adaptive law builds W and Ĥ as matrices. They
do reuse the reference evaluation, ``Coefficients.model_matrices`` (the design model's a, b)
and ``Scenario.kernel_inputs`` (the initial state). Tests integrate them with scipy's DOP853
and compare with the kernel; they are slow and meant for tests and debugging only.
"""
from __future__ import annotations

import math

import numpy as np

from auvtrack.control.laws import AdaptiveComputedTorque, ComputedTorque, SlidingMode
from auvtrack.engine.simulate import Scenario
from auvtrack.model.vehicle import COEFFICIENT_NAMES


def _coefficients(c, t, variations):
    values = dict(zip(COEFFICIENT_NAMES, c.as_array()))  # rudder derivatives per degree
    du = 0.0
    for v in variations:
        for n in v.names():
            arg = v.omega * t + math.radians(v.phase_deg)
            values[n] = c.as_array()[COEFFICIENT_NAMES.index(n)] * (
                1 + v.relative_amplitude * math.sin(arg))
            if n == "u":
                du = c.u * v.relative_amplitude * v.omega * math.cos(arg)
    return values, du


def plant(values, du, state, stern, bow):
    """Eqs. (19)-(20) solved for v̇, ṙ, and the kinematics (23)-(25); returns (ds, ÿ)."""
    x, y, psi, v, r = state
    k = values
    u = k["u"]
    m = np.array([[k["m"] - k["Y_vdot"], k["m"] * k["x_G"] - k["Y_rdot"]],
                  [k["m"] * k["x_G"] - k["N_vdot"], k["I_z"] - k["N_rdot"]]])
    rhs = np.array([
        k["Y_delta_s"] * stern * u * u + k["Y_delta_b"] * bow * u * u + k["Y_v"] * u * v
        + (k["Y_r"] - k["m"]) * u * r,
        k["N_delta_s"] * stern * u * u + k["N_delta_b"] * bow * u * u + k["N_v"] * u * v
        + (k["N_r"] - k["m"] * k["x_G"]) * u * r])
    vdot, rdot = np.linalg.solve(m, rhs)
    ydot = u * math.sin(psi) + v * math.cos(psi)
    yddot = du * math.sin(psi) + u * r * math.cos(psi) + vdot * math.cos(psi) - v * r * math.sin(psi)
    return np.array([u * math.cos(psi) - v * math.sin(psi), ydot, r, vdot, rdot]), yddot


def _rudders_for(design, state, mu, nu):
    """Rudders making ÿ = μ, ψ̈ = ν on the design model: Eq. (28), (29) solved directly."""
    mats = design.model_matrices()
    a, b, u = mats["a"], mats["b"], design.u
    _, _, psi, v, r = state
    c, s = math.cos(psi), math.sin(psi)
    lhs = np.array([[b[0, 0] * u * u * c, b[0, 1] * u * u * c], [b[1, 0] * u * u, b[1, 1] * u * u]])
    rhs = np.array([mu - u * r * c - (a[0, 0] * u * v + a[0, 1] * u * r) * c + v * r * s,
                    nu - a[1, 0] * u * v - a[1, 1] * u * r])
    return np.linalg.solve(lhs, rhs)


def closed_loop(scenario: Scenario):
    """f(t, z) for scipy: z = [x, y, ψ, v, r, controller states...] (no noise, no saturation
    model beyond a plain clip, no disturbances, continuous control)."""
    ctl = scenario.controller
    c = scenario.vehicle.coefficients
    ref = scenario.reference
    lim = scenario.rudders.limit_deg

    def f(t, z):
        state = z[:5]
        values, du = _coefficients(c, t, scenario.variations)
        yd, yd1, yd2, pd, pd1, pd2 = ref.evaluate(t)[0]
        x, y, psi, v, r = state
        ydot = values["u"] * math.sin(psi) + v * math.cos(psi)
        ey, eyd, ep, epd = y - yd, ydot - yd1, psi - pd, r - pd1
        dz = np.zeros_like(z)
        if isinstance(ctl, ComputedTorque):
            (l1, l2) = ctl.lam
            mu = yd2 - 2 * l1 * eyd - l1 * l1 * ey
            nu = pd2 - 2 * l2 * epd - l2 * l2 * ep
            delta = _rudders_for(ctl.design, state, mu, nu)
        elif isinstance(ctl, SlidingMode):
            (l1, l2), (k1, k2), (f1, f2) = ctl.lam, ctl.k, ctl.boundary_layer

            def switch(s, phi):
                return np.sign(s) if ctl.switching == "sgn" else max(-1.0, min(1.0, s / phi))

            mu = yd2 - l1 * eyd - k1 * switch(eyd + l1 * ey, f1)
            nu = pd2 - l2 * epd - k2 * switch(epd + l2 * ep, f2)
            delta = _rudders_for(ctl.design, state, mu, nu)
        else:
            assert isinstance(ctl, AdaptiveComputedTorque) and ctl.acceleration == "ideal"
            p = z[5:13]
            (l1, l2), (f1, f2) = ctl.lam, ctl.phi
            mu = yd2 - 2 * l1 * eyd - l1 * l1 * ey
            nu = pd2 - 2 * l2 * epd - l2 * l2 * ep
            xm = (mu + v * r * math.sin(psi)) / math.cos(psi)
            delta = np.array([p[0] * xm + p[1] * v + p[2] * r - p[3] * nu,
                              -p[4] * xm + p[5] * v + p[6] * r + p[7] * nu])
        delta = np.clip(delta, -lim, lim)
        ds, ydd = plant(values, du, state, *delta)
        dz[:5] = ds
        if isinstance(ctl, AdaptiveComputedTorque):
            psidd = ds[4]
            xa = (ydd + v * r * math.sin(psi)) / math.cos(psi)
            w = np.array([[-xa, -v, -r, psidd, 0, 0, 0, 0], [0, 0, 0, 0, xa, -v, -r, -psidd]])
            hhat = np.array([[p[0], -p[3]], [-p[4], p[7]]])
            yv = np.array([eyd + f1 * ey, epd + f2 * ep])
            if ctl.law == "lyapunov":
                yv[0] *= math.cos(psi)
            dz[5:13] = np.array(ctl.gamma) * (w.T @ np.linalg.solve(hhat.T, yv))
            wf, zf = ctl.filter_bandwidth, ctl.filter_damping
            dz[13], dz[14] = z[14], wf * wf * (y - z[13]) - 2 * zf * wf * z[14]
            dz[15], dz[16] = z[16], wf * wf * (psi - z[15]) - 2 * zf * wf * z[16]
        return dz

    return f


def initial_state(scenario: Scenario) -> np.ndarray:
    k = scenario.kernel_inputs()
    return np.concatenate([k.x0, k.cs0])

