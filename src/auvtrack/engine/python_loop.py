"""The loop that flies a plain-Python law (:mod:`auvtrack.control.python_law`): the law
sampled every control period, its command held while the compiled RK4 loop integrates the
plant."""
from __future__ import annotations

import dataclasses
import math
import numbers
import time
from decimal import Decimal
from typing import Callable

import numpy as np

from auvtrack.control.python_law import (DEFAULT_CONTROL_PERIOD, PROGRESS_EVERY_S, Actuators,
                                         LawError, Measurement, PythonLaw, ReferenceSample,
                                         ReferenceView)
from auvtrack.engine import interrupt
from auvtrack.engine.simulate import Result, Scenario, Simulation


def python_scenario(scenario: Scenario, law: Callable, control_period: float | None = None,
                    source: str = "a Python callable", source_sha256: str = "") -> Scenario:
    """``scenario`` with ``law`` in place of its controller, sampled every
    ``control_period`` (T; default the scenario's ``settings.control_period``, else
    :data:`DEFAULT_CONTROL_PERIOD`), which must be a whole number of steps dt.
    ValueError (one line) for a path reference or a bad period."""
    if isinstance(scenario.controller, PythonLaw):
        raise ValueError("the scenario already runs a Python law: pass the scenario it was "
                         "made from")
    if scenario.reference.is_path:
        raise ValueError("a Python law reads the time reference, and a path's guidance runs in "
                         "the compiled loop: follow a path with a compiled law")
    s = scenario.settings
    h = control_period if control_period is not None else (
        s.control_period if s.control_period > 0 else DEFAULT_CONTROL_PERIOD)
    h = float(h)
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"a Python law needs a control period > 0 (T), got {h!r}")
    steps = h / s.dt
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        raise ValueError(f"the control period {h:g} T of a Python law must be a whole number "
                         f"of steps dt = {s.dt:g} T (set settings.control_period)")
    controller = PythonLaw(source, source_sha256, scenario.controller.kind, h)
    object.__setattr__(controller, "law", law)
    return dataclasses.replace(scenario, controller=controller,
                               settings=dataclasses.replace(s, control_period=h))


def _rudder_positions(rudders, servo, command) -> tuple[float, float]:
    """Applied rudders before the next sample: the servo states with a rate limit, else the
    held command saturated (the plant sees it at once)."""
    if rudders.rate_limit_deg_per_T > 0:
        return float(servo[0]), float(servo[1])
    lim = rudders.limit_deg
    return min(lim, max(-lim, command[0])), min(lim, max(-lim, command[1]))


def _angle(value) -> float | None:
    """``value`` as a float if it is a real number (a bool or a string is not an angle),
    ±inf if it is too large for one; None if it is not a number."""
    if isinstance(value, np.ndarray):
        if value.ndim != 0:
            return None
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, Decimal)):
        return None
    try:
        return float(value)
    except OverflowError:  # an int such as 10**400
        return math.inf if value > 0 else -math.inf
    except (TypeError, ValueError):
        return None


def _command(out, t) -> tuple[float, float]:
    """The law's output as two finite floats, else LawError."""
    angles = None
    if isinstance(out, (tuple, list)) or (isinstance(out, np.ndarray) and out.ndim == 1):
        if len(out) == 2:
            angles = [_angle(v) for v in out]
    if angles is None or None in angles:
        try:
            text = repr(out)
        except Exception:
            text = f"a {type(out).__name__}"
        text = text if len(text) <= 60 else text[:57] + "..."
        raise LawError(f"the law must return (stern_deg, bow_deg), got {text} at t = {t:g} T"
                       " (two numbers: not strings, not bools)")
    command = (angles[0], angles[1])
    if not (math.isfinite(command[0]) and math.isfinite(command[1])):
        raise LawError(f"the law returned {command} at t = {t:g} T; rudder commands must be "
                       "finite (deg)")
    return command


def simulate_python(scenario: Scenario, law: Callable, control_period: float | None = None,
                    run_id: int = 0, progress: Callable[[int, int], None] | None = None,
                    source: str = "a Python callable", source_sha256: str = "") -> Result:
    """Run ``scenario`` with the plain-Python ``law`` in place of its controller.

    ``control_period`` (T; default the scenario's ``settings.control_period``, else
    :data:`DEFAULT_CONTROL_PERIOD`) must be a whole number of steps dt. ``law.reset``, if
    any, is given ``scenario`` as passed (its own controller included, a design model a law
    may read). Returns the :class:`~auvtrack.engine.simulate.Result`, as ``simulate`` does (its
    scenario's controller is a :class:`PythonLaw` recording ``source``). A command that is
    not two finite angles raises :class:`LawError`; Ctrl-C (``auvtrack.engine.interrupt``) is
    honoured between samples; ``progress(step, n_steps)`` is called every
    PROGRESS_EVERY_S at most, and at the end. The law flies on the true state (a scenario
    with an ``[estimator]``: ``auvtrack.simulate_python``, ``auvtrack.engine.entry``).
    """
    sc = python_scenario(scenario, law, control_period, source, source_sha256)
    steps = sc.settings.hold_every
    sim = Simulation(sc, run_id)
    if hasattr(law, "reset"):
        law.reset(scenario)
    rudders = sc.rudders
    command = (0.0, 0.0)
    dt, last = sc.settings.dt, time.monotonic()
    while not sim.done:
        interrupt.check()
        meas, ref, x = sim.snapshot()  # the public view of the run at its next step
        t = sim.step * dt
        m = Measurement(t, *map(float, meas))
        now = ReferenceSample(t, *map(float, ref))
        act = Actuators(*_rudder_positions(rudders, x[5:7], command), rudders.limit_deg,
                        rudders.rate_limit_deg_per_T)
        command = _command(law(t, m, ReferenceView(now, sc.reference), act), t)
        sim.advance(steps, hold_command_deg=command)
        if progress is not None and (sim.done or time.monotonic() - last >= PROGRESS_EVERY_S):
            last = time.monotonic()
            progress(sim.step, sim.n_steps)
    return sim.result()
