"""auvtrack in a ROS 2 system: the plant node (the truth vehicle) and the controller node
(any law), on the topics, frames and units of :mod:`auvtrack.config.rosbag`.

Needs the ``ros`` extra (rclpy and the standard message packages as wheels)::

    pip install 'auvtrack[ros]'

``run_plant`` and ``run_controller`` run one node each until it is done or interrupted
(Ctrl-C); ``PlantNode`` and ``ControllerNode`` are the nodes themselves, to spin in a
program of one's own.
"""
from __future__ import annotations

try:
    import rclpy  # noqa: F401
    from nav_msgs.msg import Odometry  # noqa: F401
    from sensor_msgs.msg import JointState  # noqa: F401
    from geometry_msgs.msg import TwistStamped  # noqa: F401
    from rosgraph_msgs.msg import Clock  # noqa: F401
    from std_msgs.msg import String  # noqa: F401
except ImportError as _e:
    raise ImportError(f"auvtrack.ros2 needs ROS 2's Python packages ({_e.name} is missing): "
                      "pip install 'auvtrack[ros]'") from None

import warnings
from contextlib import contextmanager

with warnings.catch_warnings():  # the message generator's parser imports sre_parse
    warnings.simplefilter("ignore", DeprecationWarning)
    try:
        import rosidl_generator_py  # noqa: F401
    except ImportError:
        pass

from auvtrack.ros2.nodes import ControllerNode, PlantNode, spin

__all__ = ["ControllerNode", "PlantNode", "ros_context", "run_controller", "run_plant", "spin"]


@contextmanager
def ros_context():
    """An rclpy context of its own, without rclpy's signal handlers (Ctrl-C is Python's
    KeyboardInterrupt, seen between waits of at most ``nodes.SPIN_S``)."""
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield context
    finally:
        if context.ok():
            rclpy.shutdown(context=context)


def run_plant(scenario, lockstep: bool = True, real_time_factor: float = 1.0,
              bag_dir=None):
    """Run the plant node to the end of the scenario (or Ctrl-C); returns the node (its
    ``result()``: the :class:`~auvtrack.engine.simulate.Result`; ``late``: commands that
    missed their period in real time; ``refused_commands``). ``bag_dir``: record what it publishes and
    the commands it receives as a rosbag2 (MCAP), closed whole however the node stops."""
    from auvtrack.config.rosbag import BagWriter, Units

    with ros_context() as context:
        bag = BagWriter(bag_dir, Units.of(scenario.vehicle)) if bag_dir is not None else None
        if bag is not None:
            bag.__enter__()
        try:
            node = PlantNode(scenario, context, lockstep, real_time_factor, bag)
            spin(node, context)
            return node
        finally:
            if bag is not None:
                bag.close()


def run_controller(scenario, law=None, lockstep: bool = True, odometry_timeout_s: float = 1.0,
                   exit_with_plant: bool = True) -> ControllerNode:
    """Run the controller node until the plant says it is done (``exit_with_plant``) or
    Ctrl-C. ``law``: an ``engine.stepping`` command (default: the scenario's own law)."""
    with ros_context() as context:
        node = ControllerNode(scenario, law, context, lockstep, odometry_timeout_s,
                              exit_with_plant)
        spin(node, context)
        return node
