"""Standard open-loop maneuvers: the turning circle, the zigzag and a PRBS (``auvtrack maneuver``)."""
from auvtrack.maneuvers.trials import (Maneuver, ManeuverResult, linear_turn, prbs,
                                       rudder_command, steady_state_linear, turning_circle,
                                       zigzag)

__all__ = ["Maneuver", "ManeuverResult", "linear_turn", "prbs", "rudder_command",
           "steady_state_linear", "turning_circle", "zigzag"]
