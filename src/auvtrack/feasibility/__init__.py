"""Can this vehicle fly this reference with these rudders? (``auvtrack feasibility``)

Beyond the seed's §4.4: the trajectory-only rudder demand of any reference by inverse
dynamics, the time stretch that makes it feasible, the transient demand of the scenario's
start under its own controller, and a feasibility map of sine references.
"""
from auvtrack.feasibility.analysis import Feasibility, analyse, slow_down, transient_demand
from auvtrack.feasibility.maps import SineMap, sine_map

__all__ = ["Feasibility", "analyse", "slow_down", "transient_demand", "SineMap", "sine_map"]
