"""The NMPC baseline in the loop: the compiled plant advanced one control period at a time
with the planned command held (:mod:`auvtrack.control.nmpc` plans it)."""
from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from auvtrack.control.nmpc import NMPC, NMPCController, deferred_interrupt, preview
from auvtrack.engine.simulate import Simulation
from auvtrack.schema import ConfigError


@dataclass
class NMPCRun:
    """A closed-loop NMPC run: the Result (verdict ``solver-failed`` if a solve failed),
    every plan's status and wall time."""

    result: object
    statuses: list
    solve_times_s: np.ndarray
    plans: list

    def timing(self) -> dict:
        t = self.solve_times_s
        return {"solves": int(t.size),
                "solve_time_median_ms": float(np.median(t) * 1e3) if t.size else None,
                "solve_time_p99_ms": float(np.percentile(t, 99) * 1e3) if t.size else None,
                "solve_time_max_ms": float(t.max() * 1e3) if t.size else None}



def run_nmpc(scenario, config: NMPC, keep_plans: bool = False) -> NMPCRun:
    """The scenario with the NMPC in the loop: the compiled plant (truth vehicle,
    disturbances, variations, noise, rudder limits) advanced one control period at a time
    with the planned command held (``Simulation.advance(hold_command_deg=...)``), the loop
    of :func:`auvtrack.engine.python_loop.simulate_python` (which runs :class:`NMPCLaw` with the
    same commands, tested) plus what it cannot do: end the run at a failed solve with the
    verdict ``solver-failed`` and keep the solve statistics in the metrics."""
    s = scenario.settings
    steps = config.control_period / s.dt
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise ConfigError(f"nmpc control_period = {config.control_period:g} T is not a whole "
                          f"number of steps dt = {s.dt:g} T")
    steps = int(round(steps))
    ctrl = NMPCController(config, scenario.rudders.limit_deg,
                          scenario.rudders.rate_limit_deg_per_T)
    packed = scenario.reference.pack()
    sim = Simulation(scenario)
    statuses, times, plans, failure = [], [], [], None
    while not sim.done:
        m = sim.measurement()
        x = np.array([m["y_L"], math.radians(m["psi_deg"]), m["v_U"],
                      math.radians(m["r_deg_per_T"])])
        with deferred_interrupt() as interrupted:
            plan = ctrl.solve(m["t_T"], x, *preview(packed, m["t_T"], config.horizon_steps,
                                                    config.control_period))
        if interrupted():
            raise KeyboardInterrupt
        statuses.append(plan.status)
        times.append(plan.solve_time_s)
        if keep_plans:
            plans.append(plan)
        if not plan.success:
            failure = plan
            break
        sim.advance(steps, hold_command_deg=plan.inputs_deg[0])
    res = sim.result()
    run = NMPCRun(res, statuses, np.array(times), plans)
    metrics = dict(res.metrics, **run.timing(), control_period_T=config.control_period,
                   solver_statuses=dict(Counter(statuses)))
    if failure is not None:
        metrics.update(verdict="solver-failed", t_end_T=failure.t_T,
                       reason=f"IPOPT returned {failure.status} at t = {failure.t_T:.4g} T "
                              f"after {failure.iterations} iterations")
    run.result = dataclasses.replace(res, metrics=metrics)
    return run
