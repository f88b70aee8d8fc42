"""python-control systems of the truth plant and of a scenario's closed loop.

``plant_system(vehicle)`` is Eqs. (21)-(25) (with the vehicle's cross-flow drag if enabled)
as a ``control.NonlinearIOSystem``; ``closed_loop_system(scenario)`` adds the scenario's law
(its compiled ``command`` and ``state_rate``, called from Python), reference, rudder limit
and servo, step disturbances, parameter variation and a constant ocean current — the loop
``simulate`` integrates, in continuous time, so that python-control's ``linearize``,
``find_eqpt``, ``interconnect`` and ``input_output_response`` apply. Units are in the signal names; angles inside the
states are radians (those of the equations), rudders degrees (Eqs. 21-22).
"""
from __future__ import annotations

import math

import numpy as np

from auvtrack.core import sim as ksim
from auvtrack.core import vehicle as kv
from auvtrack.core import reference as kref
from auvtrack.model.currents import Current
from auvtrack.model.vehicle import Coefficients, Vehicle

PLANT_STATES = ("x_L", "y_L", "psi_rad", "v_U", "r_rad_per_T")
RUDDER_INPUTS = ("delta_s_deg", "delta_b_deg")
SERVO_STATES = ("delta_s_servo_deg", "delta_b_servo_deg")


def _control():
    try:
        import control
    except ImportError:
        raise ImportError("auvtrack.interop needs python-control: pip install control") from None
    return control


class _Plant:
    """Eqs. (21)-(25) with (possibly time-varying) coefficients, in Python over the kernels."""

    def __init__(self, vehicle: Vehicle, var: np.ndarray | None = None):
        self.coeff = vehicle.coefficients.as_array()
        self.drag_xi, self.drag_w = vehicle.drag.quadrature()
        self.var = np.zeros((3, kv.N_COEFF)) if var is None else var
        self.varied = bool(np.any(self.var[0] != 0.0))
        self.cbuf = self.coeff.copy()
        self.pm = np.empty(kv.N_PM)
        kv.plant_matrices(self.coeff, self.pm)

    def coefficients_at(self, t: float) -> tuple[float, float]:
        """(u, du/dt) at t, updating the plant matrices under parameter variation."""
        if not self.varied:
            return self.coeff[kv.U], 0.0
        du = kv.vary_coefficients(t, self.coeff, self.var, self.cbuf)
        kv.plant_matrices(self.cbuf, self.pm)
        return self.cbuf[kv.U], du

    def rates(self, t, s, stern, bow, sway_force=0.0, yaw_moment=0.0, cx=0.0, cy=0.0):
        """(d[x, y, ψ, v, r]/dt, ÿ, ψ̈) at t for rudders (deg), external loads and a
        current (cx, cy) over ground (U; v is then the sway velocity through the water)."""
        u, du = self.coefficients_at(t)
        ds = np.empty(kv.N_PLANT)
        ydd, psidd = kv.plant_rhs(self.pm, u, du, s, math.cos(s[kv.PSI]), math.sin(s[kv.PSI]),
                                  stern, bow, sway_force, yaw_moment, self.drag_xi,
                                  self.drag_w, cx, cy, ds)
        return ds, ydd, psidd, u


def _constant_current(who: str, current: Current) -> tuple[float, float]:
    """(cx, cy) over ground (U) of a constant current; ValueError for a random one."""
    if current.varying:
        raise ValueError(f"{who}: a Gauss-Markov current (current.speed_std_U or "
                         "direction_std_deg > 0) is random; bridge a constant current only")
    return current.velocity_U()


def plant_system(vehicle: Vehicle | Coefficients | None = None, name: str = "auv",
                 current: Current | None = None):
    """The truth plant as a ``control.NonlinearIOSystem``: inputs ``delta_s_deg``,
    ``delta_b_deg``; states and outputs ``x_L, y_L, psi_rad, v_U, r_rad_per_T``. With a
    constant ``current`` the kinematics (Eqs. 23-25) are over ground and v is the sway
    velocity through the water, as ``simulate`` has it; a Gauss-Markov current is random and
    refused (ValueError)."""
    control = _control()
    if vehicle is None:
        vehicle = Vehicle()
    elif isinstance(vehicle, Coefficients):
        vehicle = Vehicle(coefficients=vehicle)
    cx, cy = _constant_current("plant_system", current or Current())
    plant = _Plant(vehicle)

    def update(t, x, u, params):
        return plant.rates(t, np.asarray(x, float), float(u[0]), float(u[1]), 0.0, 0.0,
                           cx, cy)[0]

    return control.nlsys(update, lambda t, x, u, params: np.asarray(x, float), name=name,
                         inputs=list(RUDDER_INPUTS), states=list(PLANT_STATES),
                         outputs=list(PLANT_STATES))


def closed_loop_system(scenario, name: str | None = None):
    """The scenario's closed loop as a ``control.NonlinearIOSystem`` (see the module doc).

    States: the plant's ``x_L … r_rad_per_T``, the servo angles (with a rudder rate limit),
    then the controller state (``controller.state_names``). Inputs ``delta_s_dist_deg``,
    ``delta_b_dist_deg`` add to the applied rudders (zero for the scenario itself). Outputs:
    the plant states, then the applied ``delta_s_deg``, ``delta_b_deg``.
    ``system.initial_state`` is the scenario's x0 (a numpy array). A constant current
    enters as ``simulate`` has it (kinematics over ground, hydrodynamics through the water,
    the law measuring v through the water or over ground, ``auvtrack.model.currents``). Refused
    (ValueError): sensor noise, a Gauss-Markov current and a control period, which no
    deterministic continuous-time system has, and path following (its guidance stage is
    not bridged). The adaptive law's projection after each step is left out: its rate is
    already zero at the bounds.
    """
    control = _control()
    if any(scenario.noise.std()):
        raise ValueError("closed_loop_system: sensor noise has no continuous-time model; "
                         "set the [noise] levels to 0")
    if scenario.settings.control_period > 0:
        raise ValueError("closed_loop_system: a sampled law (settings.control_period > 0) is "
                         "no continuous-time system; set control_period = 0")
    if scenario.reference.is_path:
        raise ValueError("closed_loop_system: path following (a guidance stage) is not "
                         "bridged; use a time reference (sines or waypoints)")
    k = scenario.kernel_inputs()
    command, state_rate, _ = scenario.kernels()
    reference = kref.reference_at
    plant = _Plant(scenario.vehicle, k.var)
    servo = scenario.rudders.rate_limit_deg_per_T > 0
    ns = ksim.N_PLANT + (2 if servo else 0)
    ncs = k.cs0.size
    lim, rate, tau = k.act[ksim.ACT_LIMIT], k.act[ksim.ACT_RATE], k.act[ksim.ACT_TAU]
    ref = np.empty(6)
    meas = np.empty(8)
    dcs = np.empty(ncs)
    ref_args = (k.sines, k.offset, k.breaks, k.coefs, k.npieces)
    cx, cy = _constant_current("closed_loop_system", scenario.current)
    ground_v = scenario.current.velocity == "ground"
    no_noise = np.zeros(ksim.N_PLANT + 1)

    def loop(t, x, u):
        x = np.asarray(x, dtype=float)
        s, z = x[:ksim.N_PLANT], np.ascontiguousarray(x[ns:])
        reference(float(t), *ref_args, ref)
        u_fwd, _ = plant.coefficients_at(t)
        ksim.measure(s, no_noise, u_fwd, cx, cy, ground_v, meas)  # as the kernel measures
        cmd = command(float(t), meas, ref, k.cp, z)
        sat = [min(lim, max(-lim, float(v))) for v in cmd]
        dx = np.empty(x.size)
        applied = x[ksim.N_PLANT:ns] if servo else sat
        if servo:
            for j in range(2):
                dx[ksim.N_PLANT + j] = min(rate, max(-rate, (sat[j] - applied[j]) / tau))
        loads = [applied[0] + u[0], applied[1] + u[1], 0.0, 0.0]
        for ch, mag, t0, t1 in k.dist:
            if t0 <= t < t1:
                loads[int(ch)] += mag  # DIST_STERN, DIST_BOW, DIST_SWAY, DIST_YAW = 0..3
        ds, ydd, psidd, _ = plant.rates(t, s, *loads, cx, cy)
        dx[:ksim.N_PLANT] = ds
        if ncs:
            state_rate(float(t), meas, ref, k.cp, z, ydd, psidd, dcs)
            dx[ns:] = dcs
        return dx, applied

    def update(t, x, u, params):
        return loop(t, x, u)[0]

    def output(t, x, u, params):
        return np.concatenate([np.asarray(x[:ksim.N_PLANT], float), loop(t, x, u)[1]])

    names = list(PLANT_STATES) + (list(SERVO_STATES) if servo else []) + (
        list(scenario.controller.state_names) or [f"controller_{i}" for i in range(ncs)])
    system = control.nlsys(update, output, name=name or scenario.name,
                           inputs=["delta_s_dist_deg", "delta_b_dist_deg"], states=names,
                           outputs=list(PLANT_STATES) + list(RUDDER_INPUTS))
    system.initial_state = np.concatenate([k.x0, np.zeros(2 if servo else 0), k.cs0])
    return system
