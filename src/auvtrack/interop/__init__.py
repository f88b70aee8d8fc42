"""Bridges to other tools. ``plant_system`` and ``closed_loop_system`` give python-control
``NonlinearIOSystem`` objects of the truth plant and of a scenario's whole closed loop."""
from auvtrack.interop.python_control import closed_loop_system, plant_system

__all__ = ["plant_system", "closed_loop_system"]
