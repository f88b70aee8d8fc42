"""One control period at a time, on either side of a wire: the plant (the truth vehicle
advanced with a held command) and the controller (the scenario's law sampled on what the
vehicle's navigation reports), split so that a middleware (``auvtrack.ros2``) can sit
between them.

Together they fly what :func:`~auvtrack.engine.simulate.simulate` flies with the same
``settings.control_period``: the plant is the compiled loop itself (``Simulation.advance``
with the command held over the period, as its sample-and-hold law holds it); the
controller evaluates the law on the measurement rebuilt from the navigation numbers
(:class:`~auvtrack.config.rosbag.Navigation`), the reference at the sample time t = i·dt
and, on a path, the guidance stage first (``core.guidance.guide_path``), as the loop's first
RK4 stage does. The rebuilt measurement differs from the loop's by rounding (a rotation
into the body frame and back), so the two loops agree to rounding for a law whose command
reads no integrated state. A law's state (and a path's along-track state) is integrated
here once a period, explicit Euler on its rate at the sample, with ÿ and ψ̈ from
successive measurements: the loop integrates it in every RK4 stage with the plant's own
accelerations, which a controller on the other side of a wire does not have.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from auvtrack.core import currents as core_currents
from auvtrack.core import guidance as core_guidance
from auvtrack.core import sim as core
from auvtrack.core.reference import reference_at
from auvtrack.engine.simulate import Scenario, Simulation

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Navigation:
    """What the vehicle's navigation reports, in the model's units: position x (north),
    y (east) in L, heading ψ (rad), yaw rate r (rad/T), the velocity over ground in the body
    frame (u_g forward, v_g to starboard, U) and through the water (u_w, v_w, U)."""

    x_L: float
    y_L: float
    psi_rad: float
    r_rad_per_T: float
    u_ground_U: float
    v_ground_U: float
    u_water_U: float
    v_water_U: float

    def ydot_U(self) -> float:
        """ẏ (U): the east component of the velocity over ground (Eq. 24 with the current)."""
        return self.u_ground_U * math.sin(self.psi_rad) + self.v_ground_U * math.cos(self.psi_rad)

    def is_finite(self) -> bool:
        return all(math.isfinite(v) for v in (self.x_L, self.y_L, self.psi_rad, self.r_rad_per_T,
                                              self.u_ground_U, self.v_ground_U,
                                              self.u_water_U, self.v_water_U))


def period_steps(scenario: Scenario) -> int:
    """Steps dt in one control period; ValueError when the scenario has none."""
    h = scenario.settings.hold_every
    if h <= 0:
        raise ValueError(f"scenario {scenario.name!r} has no control period: set "
                         "settings.control_period > 0 (T), e.g. --set settings.control_period=0.01")
    return h


class PlantStepper:
    """The truth vehicle of ``scenario`` (currents, disturbances, noise, rudder limits and
    servo), advanced one control period at a time with the command held."""

    def __init__(self, scenario: Scenario, run_id: int = 0):
        self.scenario = scenario
        self.steps = period_steps(scenario)
        self.sim = Simulation(scenario, run_id)
        self._meas = np.empty(core.N_MEAS)

    @property
    def t_T(self) -> float:
        return self.sim.step * self.scenario.settings.dt

    @property
    def done(self) -> bool:
        return self.sim.done

    def current_U(self) -> tuple[float, float]:
        """The ocean current (north, east; U) over the next step."""
        sim = self.sim
        inp, cfg, st = sim._inputs, sim._cfg, sim._state
        cur = inp.act[core.ACT_CURRENT:]
        if cur.size and core_currents.current_active(cur):
            cx, cy = core_currents.current_at(cur, cfg.seed, inp.run_id, sim.step, cfg.dt,
                                              st.current.copy())
            return float(cx), float(cy)
        return 0.0, 0.0

    def navigation(self) -> Navigation:
        """What the navigation reports at the next sample: the measurement the compiled law
        would see there (sensor noise included), the velocity over ground rotated into
        the body frame by the measured heading, and the sway through the water."""
        sim = self.sim
        core.measurement(sim._inputs, sim._cfg, sim._state, self._meas)
        m = self._meas
        x = sim._state.wx[core.W_STATE]
        cx, cy = self.current_U()
        u = float(sim._inputs.coeff[core.U])
        psi_true, v_true = float(x[core.PSI]), float(x[core.V])
        north_dot = u * math.cos(psi_true) - v_true * math.sin(psi_true) + cx
        east_dot = float(m[core.N_PLANT])  # ẏ as the law measures it
        psi = float(m[2])
        c, s = math.cos(psi), math.sin(psi)
        cur = sim._inputs.act[core.ACT_CURRENT:]
        v_water = float(m[3])
        if cur.size and core_currents.current_active(cur) and cur[core_currents.CUR_GROUND_V]:
            v_water -= core_currents.body_sway_of_current(cx, cy, math.cos(psi_true),
                                                          math.sin(psi_true))
        return Navigation(x_L=float(m[0]), y_L=float(m[1]), psi_rad=psi,
                          r_rad_per_T=float(m[4]),
                          u_ground_U=north_dot * c + east_dot * s,
                          v_ground_U=-north_dot * s + east_dot * c,
                          u_water_U=u, v_water_U=v_water)

    def rudder_angles_deg(self) -> tuple[float, float]:
        """The rudders as they are now (servo states with a rate limit, else the held
        command saturated)."""
        st = self.sim._state
        rud = self.scenario.rudders
        if rud.rate_limit_deg_per_T > 0:
            x = st.wx[core.W_STATE]
            return float(x[core.N_PLANT]), float(x[core.N_PLANT + 1])
        lim = rud.limit_deg
        return tuple(min(lim, max(-lim, float(c))) for c in st.hold_cmd)

    def advance(self, command_deg) -> int:
        """One control period with ``command_deg`` (stern, bow) held; returns the steps."""
        return self.sim.advance(self.steps, hold_command_deg=command_deg)

    def result(self):
        return self.sim.result()


class CompiledCommand:
    """A compiled law's command and state rate (built-in or user compiled)."""

    def __init__(self, scenario: Scenario):
        from auvtrack.control.contract import compiled_law

        ctrl = scenario.controller
        self.kernels = compiled_law(type(ctrl))
        self.cp = ctrl.packed_params()
        self.names = tuple(type(ctrl).Params._fields)
        self.stateful = type(ctrl).kernels.state_rate is not None

    def __call__(self, t, meas, ref, z):
        s, b = self.kernels.command(t, meas, ref, self.cp, z)
        return float(s), float(b)

    def rate(self, t, meas, ref, z, ydd, psidd, dz) -> None:
        if self.stateful and z.size:
            self.kernels.state_rate(t, meas, ref, self.cp, z, ydd, psidd, dz)
            self.kernels.post_step(self.cp, z)


class PythonCommand:
    """A plain-Python law (``auvtrack.control.python_law``) as the controller's command."""

    def __init__(self, scenario: Scenario, law: Callable):
        from auvtrack.engine.python_loop import python_scenario

        self.scenario = python_scenario(scenario, law)
        self.law = law
        self.names = ()
        self.stateful = False
        self.rudders_deg = (0.0, 0.0)
        if hasattr(law, "reset"):
            law.reset(scenario)

    def __call__(self, t, meas, ref, z):
        from auvtrack.control.python_law import (Actuators, Measurement, ReferenceSample,
                                                 ReferenceView)
        from auvtrack.engine.python_loop import _command

        r = self.scenario.rudders
        act = Actuators(*self.rudders_deg, r.limit_deg, r.rate_limit_deg_per_T)
        now = ReferenceSample(t, *map(float, ref))
        return _command(self.law(t, Measurement(t, *map(float, meas)),
                                 ReferenceView(now, self.scenario.reference), act), t)

    def rate(self, *args) -> None:
        pass


class NMPCCommand:
    """The NMPC baseline (``auvtrack.control.nmpc``) planning at each sample."""

    def __init__(self, scenario: Scenario, config):
        from auvtrack.control.nmpc import NMPCController

        self.config = config
        self.ctrl = NMPCController(config, scenario.rudders.limit_deg,
                                   scenario.rudders.rate_limit_deg_per_T)
        self.packed = scenario.reference.pack()
        self.names = ()
        self.stateful = False
        self.last_status = ""

    def __call__(self, t, meas, ref, z):
        from auvtrack.control.nmpc import preview

        x = np.array([meas[1], meas[2], meas[3], meas[4]])
        plan = self.ctrl.solve(t, x, *preview(self.packed, t, self.config.horizon_steps,
                                              self.config.control_period))
        self.last_status = plan.status
        if not plan.success:
            raise ValueError(f"IPOPT returned {plan.status} at t = {t:.4g} T")
        return float(plan.inputs_deg[0][0]), float(plan.inputs_deg[0][1])

    def rate(self, *args) -> None:
        pass


class ControllerStepper:
    """The scenario's law on the controller's side: a command from a navigation sample at
    t = i·dt (the module docstring: the same float operations as the loop's first RK4
    stage, up to the measurement's rounding). ``law``: a :class:`CompiledCommand` (the
    scenario's own, the default), :class:`PythonCommand` or :class:`NMPCCommand`."""

    def __init__(self, scenario: Scenario, law=None, period_T: float | None = None):
        self.scenario = scenario
        self.law = law if law is not None else CompiledCommand(scenario)
        self.dt = scenario.settings.dt
        if period_T is None:
            period_T = period_steps(scenario) * self.dt
        self.period_T = float(period_T)
        inp = scenario.kernel_inputs()
        self.inp = inp
        self.z = inp.cs0.astype(float).copy()
        self.n_law = int(inp.gp[core_guidance.GP_G0]) if inp.gp.size else self.z.size
        self._dz = np.zeros(self.z.size)
        self._x = np.zeros(core.N_FIXED)
        self.ref = np.zeros(6)
        self.meas = np.zeros(core.N_MEAS)
        cur = scenario.current
        self.sway_over_ground = cur.velocity == "ground" and (cur.speed_U != 0.0
                                                               or cur.speed_std_U != 0.0)
        self._psi_prev = math.radians(scenario.initial.psi_deg)
        self._prev = None  # (t, ẏ, r) of the previous sample

    def sample_time(self, t_T: float) -> float:
        """t on the loop's step grid: i·dt with i the nearest whole step."""
        return round(t_T / self.dt) * self.dt

    def measurement(self, nav: Navigation) -> np.ndarray:
        """The loop's measurement array (``core.controllers`` layout) from ``nav``: ψ kept
        continuous with the previous sample (the laws do not wrap ψ - ψ_d)."""
        psi = nav.psi_rad
        k = round((self._psi_prev - psi) / TWO_PI)
        if k:
            psi += k * TWO_PI
        self._psi_prev = psi
        m = self.meas
        m[0], m[1], m[2] = nav.x_L, nav.y_L, psi
        m[3] = nav.v_ground_U if self.sway_over_ground else nav.v_water_U
        m[4] = nav.r_rad_per_T
        m[5] = nav.ydot_U()
        m[6], m[7] = math.cos(psi), math.sin(psi)
        return m

    def current_U(self, nav: Navigation) -> tuple[float, float]:
        """The current over ground (north, east; U): ground minus water velocity, rotated
        into the earth frame."""
        du, dv = nav.u_ground_U - nav.u_water_U, nav.v_ground_U - nav.v_water_U
        c, s = math.cos(self.meas[2]), math.sin(self.meas[2])
        return du * c - dv * s, du * s + dv * c

    def command(self, t_T: float, nav: Navigation) -> tuple[float, float]:
        """(stern, bow) deg at the sample ``t_T`` from ``nav``; the reference the law
        tracked is left in :attr:`ref` (on a path: the guidance's, in the path frame). A
        law's state is then advanced by one control period."""
        t = self.sample_time(t_T)
        meas = self.measurement(nav)
        ydot, r = float(meas[5]), float(meas[4])
        inp = self.inp
        reference_at(t, inp.sines, inp.offset, inp.breaks, inp.coefs, inp.npieces, self.ref)
        dz = self._dz
        dz[:] = 0.0
        if inp.gp.size:
            x = self._x
            x[:5] = meas[:5]
            cx, cy = self.current_U(nav)
            core_guidance.guide_path(x, meas, inp.gp, inp.path, self.z, self.ref, dz, cx, cy)
        z_law = self.z[:self.n_law]
        cmd = self.law(t, meas, self.ref, z_law)
        if self.z.size:
            if self._prev is not None and t > self._prev[0]:
                h = t - self._prev[0]
                ydd, psidd = (ydot - self._prev[1]) / h, (r - self._prev[2]) / h
            else:
                ydd = psidd = 0.0
            self.law.rate(t, meas, self.ref, z_law, ydd, psidd, dz[:self.n_law])
            self.z += self.period_T * dz
        self._prev = (t, ydot, r)
        return cmd

    def set_parameter(self, name: str, value: float) -> None:
        """Change one of a compiled law's parameters (its ``Params`` field) from now on."""
        names = getattr(self.law, "names", ())
        if name not in names:
            raise KeyError(name)
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value}: not finite")
        self.law.cp[names.index(name)] = value


def lockstep(scenario: Scenario, law=None) -> tuple:
    """The two sides wired directly (no middleware): (Result of the plant, the commands,
    the controller). The loop that :mod:`auvtrack.ros2` flies through DDS."""
    plant = PlantStepper(scenario)
    ctrl = ControllerStepper(scenario, law)
    commands = []
    while not plant.done:
        cmd = ctrl.command(plant.t_T, plant.navigation())
        commands.append(cmd)
        plant.advance(cmd)
    return plant.result(), np.array(commands), ctrl
