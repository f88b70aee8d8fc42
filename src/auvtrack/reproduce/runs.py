"""Building and running the scenarios of the reproduction (thin helpers over ``simulate``)."""
from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from auvtrack.model.actuators import Rudders
from auvtrack.control.laws import ComputedTorque, Controller, SPRWarning
from auvtrack.model.references import Reference
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.entry import simulate
from auvtrack.engine.simulate import Initial, Result, Scenario, Settings
from auvtrack.engine.progress import QUIET, Parts

UNLIMITED = Rudders(limit_deg=math.inf)


def settings(t_final_T: float, dt_T: float, save_every: int = 0) -> Settings:
    return Settings(dt=dt_T, t_final=t_final_T, save_every=save_every)


def computed_torque(lam: float) -> ComputedTorque:
    """§3.2 with λ1 = λ2 = λ and the exact model (the seed's Table 1 and 2 runs)."""
    return ComputedTorque(lam=(float(lam), float(lam)))


def seed_controller(kind: str, for_variation: bool = False) -> Controller:
    """The controller of the seed's built-in scenario (§4.1-4.3 gains); sliding control
    uses k = 12 under parameter variation and k = 10 otherwise (§4.3)."""
    name = {"computed_torque": "seed-ct", "adaptive": "seed-adaptive",
            "sliding": "seed-sliding-var10" if for_variation else "seed-sliding"}[kind]
    return builtin(name).controller


def builtin(name: str) -> Scenario:
    """A built-in scenario; the adaptive one's SPR warning is reported, not printed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        return load_scenario(name)


def scenario(controller: Controller, reference: Reference, t_final_T: float, dt_T: float,
             *, save_every: int = 0, initial: Initial | None = None,
             rudders: Rudders = UNLIMITED, disturbances=(), variations=(),
             name: str = "reproduce") -> Scenario:
    return Scenario(name=name, controller=controller, reference=reference,
                    initial=initial or Initial(), rudders=rudders,
                    disturbances=tuple(disturbances), variations=tuple(variations),
                    settings=settings(t_final_T, dt_T, save_every))


def run(sc: Scenario, progress: Parts = QUIET) -> Result:
    result = simulate(sc)
    progress.advance()
    return result


def max_rudder_cmd_deg(res: Result) -> np.ndarray:
    """max(|δs|, |δb|) of the commanded rudders at each saved sample (deg)."""
    tab = res.table()
    return np.maximum(np.abs(tab["delta_s_cmd_deg"]), np.abs(tab["delta_b_cmd_deg"]))


def with_settings(sc: Scenario, **changes) -> Scenario:
    return dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, **changes))
