"""The plant node and the controller node (rclpy), in lockstep or in real time.

Lockstep (simulated time): the plant publishes /clock, the rudder angles, the water-relative
velocity and the odometry of sample i, then waits for the rudder command stamped with that
sample's time; with it, it advances one control period (the command held) and publishes
sample i + 1. The controller answers each odometry sample with the law's command, stamped
as the sample. Nothing depends on how long a message takes, so the loop through DDS is the
loop of ``engine.stepping.lockstep`` (and of ``simulate``). While it waits, the plant
publishes its sample again every ``REPUBLISH_S`` (a controller that joins late, or a lost
first message); the controller answers a repeated sample with the command it gave.

Real time: once the controller has answered the first sample, the plant advances one
control period every control period of wall time (``T = L/U`` seconds per model time unit,
divided by ``real_time_factor``) with the command answering the previous sample if it has
arrived, else the command it holds (counted as late).

Bad input is refused and said on ``/auvtrack/status`` (JSON text): a message with a NaN (the
controller holds its previous command, the plant its previous command), a topic published
with another message type (its messages never arrive: the graph is checked every second),
an odometry silent for longer than ``odometry_timeout_s`` (the controller publishes zero
rudders at its control period and says so). Ctrl-C stops a node within ``SPIN_S`` and
closes its bag whole.
"""
from __future__ import annotations

import json
import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from auvtrack.config import rosbag as conv
from auvtrack.engine import interrupt
from auvtrack.engine.stepping import ControllerStepper, PlantStepper
from auvtrack.ros2 import messages as msgs

REPUBLISH_S = 0.1   # a waiting plant publishes its sample again after this (wall s)
GRAPH_CHECK_S = 1.0  # topic types checked this often (wall s)
STATUS_S = 0.5       # status published at least this often (wall s)
SPIN_S = 0.05        # longest wait of the spin loop (wall s): Ctrl-C is seen within it


def _steady() -> Clock:
    return Clock(clock_type=ClockType.STEADY_TIME)


class _Base:
    """What both nodes share: the status topic and the check of the topics' types."""

    name = "node"

    def __init__(self, node: Node, subscribed: tuple[str, ...]):
        self.node = node
        self.finished = False
        self.refusals: dict[str, str] = {}  # topic -> why its messages are refused
        self._subscribed = subscribed
        self.status_pub = node.create_publisher(msgs.String, conv.TOPIC_STATUS, msgs.QOS)
        node.create_timer(GRAPH_CHECK_S, self.check_graph, clock=_steady())
        node.create_timer(STATUS_S, self.publish_status, clock=_steady())

    def check_graph(self) -> None:
        for topic in self._subscribed:
            expected = conv.MESSAGE_TYPES[topic]
            wrong = [(i.node_name, i.topic_type)
                     for i in self.node.get_publishers_info_by_topic(topic)
                     if i.topic_type != expected]
            key = f"type:{topic}"
            if wrong:
                who = ", ".join(f"{t} by node {n!r}" for n, t in wrong)
                self.refusals[key] = (f"{topic} is published as {who}; expected {expected}: "
                                      "those messages are not read")
            else:
                self.refusals.pop(key, None)

    def status_fields(self) -> dict:
        return {}

    def publish_status(self) -> None:
        fields = {"node": self.name, **self.status_fields()}
        if self.refusals:
            fields.setdefault("state", "refused")
            fields["refused"] = sorted(self.refusals.values())
        self.status_pub.publish(msgs.status(json.dumps(fields, allow_nan=False)))

    def close(self) -> None:
        pass


class PlantNode(_Base):
    """The truth vehicle of ``scenario`` (``engine.stepping.PlantStepper``) as a ROS 2 node."""

    name = "plant"

    def __init__(self, scenario, context=None, lockstep: bool = True,
                 real_time_factor: float = 1.0, bag=None):
        node = Node("auvtrack_plant", context=context)
        super().__init__(node, (conv.TOPIC_RUDDERS,))
        self.scenario = scenario
        self.plant = PlantStepper(scenario)
        self.units = conv.Units.of(scenario.vehicle)
        self.lockstep = lockstep
        self.bag = bag
        q = msgs.QOS
        self.pub_clock = node.create_publisher(msgs.Clock, conv.TOPIC_CLOCK, q)
        self.pub_odom = node.create_publisher(msgs.Odometry, conv.TOPIC_ODOMETRY, q)
        self.pub_water = node.create_publisher(msgs.TwistStamped, conv.TOPIC_WATER_VELOCITY, q)
        self.pub_angles = node.create_publisher(msgs.JointState, conv.TOPIC_RUDDER_ANGLES, q)
        node.create_subscription(msgs.JointState, conv.TOPIC_RUDDERS, self.on_rudders, q)
        self.command = (0.0, 0.0)       # held
        self.answers: dict[int, tuple] = {}
        self.pending_ns = -1
        self.sent_at = 0.0
        self.late = 0
        self.refused_commands = 0
        self.periods = 0
        self._sample = None
        self.started = lockstep  # real time: the wall clock starts at the first answer
        self._tick_s = (self.plant.steps * scenario.settings.dt * self.units.time_s
                        / real_time_factor)
        node.create_timer(REPUBLISH_S, self.republish, clock=_steady())
        self.publish_sample()

    # -- samples ----------------------------------------------------------------------
    def publish_sample(self) -> None:
        ns = self.units.stamp_ns(self.plant.t_T)
        if ns != self.pending_ns:
            nav = self.plant.navigation()
            self._sample = (ns, msgs.clock(ns), msgs.water_velocity(ns, nav, self.units),
                            msgs.rudders(ns, *self.plant.rudder_angles_deg()),
                            msgs.odometry(ns, nav, self.units))
            if self.bag is not None:
                self.bag.navigation(ns, nav)
                s, b = self.plant.rudder_angles_deg()
                self.bag.rudder_angles(ns, math.radians(s), math.radians(b))
            self.pending_ns = ns
        _, clk, water, angles, odom = self._sample
        self.pub_clock.publish(clk)
        self.pub_water.publish(water)
        self.pub_angles.publish(angles)
        self.pub_odom.publish(odom)  # last: a controller has the rest when it arrives
        self.sent_at = time.monotonic()

    def republish(self) -> None:
        waiting = self.lockstep or not self.started
        if waiting and not self.finished and time.monotonic() - self.sent_at >= REPUBLISH_S:
            self.publish_sample()

    def on_rudders(self, msg) -> None:
        ns = msgs.stamp_ns(msg)
        try:
            cmd = msgs.rudders_deg(msg)
            self.refusals.pop("command", None)
        except ValueError as e:
            self.refused_commands += 1
            self.refusals["command"] = (f"{conv.TOPIC_RUDDERS} at t = {ns * 1e-9:.6g} s "
                                        f"refused ({e}): the previous command is held")
            cmd = self.command
        if self.bag is not None and ns == self.pending_ns and ns not in self.answers:
            self.bag.rudders(ns, math.radians(cmd[0]), math.radians(cmd[1]))
        if self.lockstep:
            if ns == self.pending_ns and not self.finished:
                self.command = cmd
                self.step()
        else:
            self.answers[ns] = cmd
            if not self.started and ns == self.pending_ns:  # the controller is there
                self.started = True
                self.node.create_timer(self._tick_s, self.tick, clock=_steady())

    def step(self) -> None:
        self.plant.advance(self.command)
        self.periods += 1
        self.publish_sample()  # the last one too (the state at the end of the run)
        if self.plant.done:
            self.finished = True
            self.publish_status()

    def tick(self) -> None:
        if self.finished:
            return
        cmd = self.answers.pop(self.pending_ns, None)
        if cmd is None:
            self.late += 1
        else:
            self.command = cmd
        self.answers.clear()
        self.step()

    def status_fields(self) -> dict:
        sim = self.plant.sim
        out = {"t_s": self.plant.t_T * self.units.time_s,
               "state": "done" if self.finished else "running", "verdict": sim.verdict,
               "periods": self.periods, "late_commands": self.late,
               "refused_commands": self.refused_commands}
        if self.finished:
            out["reason"] = sim.result().metrics["reason"]
        return out

    def result(self):
        return self.plant.result()


class ControllerNode(_Base):
    """The scenario's law (``engine.stepping.ControllerStepper``) as a ROS 2 node; the law's
    parameters (its ``Params`` fields) are ROS parameters, changed at run time."""

    name = "controller"

    def __init__(self, scenario, law=None, context=None, lockstep: bool = True,
                 odometry_timeout_s: float = 1.0, exit_with_plant: bool = True):
        node = Node("auvtrack_controller", context=context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, bool(lockstep))])
        cur = scenario.current
        self.use_water = cur.velocity == "water" and (cur.speed_U != 0.0 or
                                                      cur.speed_std_U != 0.0)
        topics = (conv.TOPIC_ODOMETRY,) + ((conv.TOPIC_WATER_VELOCITY,) if self.use_water else ())
        super().__init__(node, topics)
        self.scenario = scenario
        self.stepper = ControllerStepper(scenario, law)
        self.units = conv.Units.of(scenario.vehicle)
        self.timeout_s = float(odometry_timeout_s)
        self.exit_with_plant = exit_with_plant
        q = msgs.QOS
        self.pub_rudders = node.create_publisher(msgs.JointState, conv.TOPIC_RUDDERS, q)
        self.pub_ref = node.create_publisher(msgs.JointState, conv.TOPIC_REFERENCE, q)
        node.create_subscription(msgs.Odometry, conv.TOPIC_ODOMETRY, self.on_odometry, q)
        if self.use_water:
            node.create_subscription(msgs.TwistStamped, conv.TOPIC_WATER_VELOCITY,
                                     self.on_water, q)
        node.create_subscription(msgs.String, conv.TOPIC_STATUS, self.on_status, q)
        if hasattr(self.stepper.law, "rudders_deg"):  # a plain-Python law reads the rudders
            node.create_subscription(msgs.JointState, conv.TOPIC_RUDDER_ANGLES,
                                     self.on_rudder_angles, q)
        self.period_ns = self.units.stamp_ns(self.stepper.period_T)
        self.half_step_ns = self.units.stamp_ns(0.5 * scenario.settings.dt)
        self.odom: dict[int, object] = {}
        self.water: dict[int, object] = {}
        self.answers: dict[int, tuple] = {}
        self.command = (0.0, 0.0)
        self.last_ns = None
        self.last_heard = time.monotonic()
        self.silent = False
        self.samples = 0
        self.saturated = 0
        self.tracking = "waiting for odometry"
        self.error = None
        limit = scenario.rudders.limit_deg
        self.limit = limit if math.isfinite(limit) else math.inf
        for name, value in zip(getattr(self.stepper.law, "names", ()),
                               getattr(self.stepper.law, "cp", ())):
            node.declare_parameter(name, float(value))
        node.add_on_set_parameters_callback(self.on_parameters)
        self._wall = Clock(clock_type=ClockType.SYSTEM_TIME)
        node.create_timer(min(0.1, self.timeout_s / 2), self.check_silence, clock=_steady())

    def on_parameters(self, params):
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name == "use_sim_time":
                continue
            try:
                self.stepper.set_parameter(p.name, p.value)
            except (KeyError, TypeError, ValueError) as e:
                return SetParametersResult(successful=False, reason=f"{p.name}: {e}")
        return SetParametersResult(successful=True)

    def on_status(self, msg) -> None:
        try:
            fields = json.loads(msg.data)
        except ValueError:
            return
        if (self.exit_with_plant and isinstance(fields, dict) and fields.get("node") == "plant"
                and fields.get("state") == "done"):
            self.finished = True

    def on_rudder_angles(self, msg) -> None:
        try:
            self.stepper.law.rudders_deg = msgs.rudders_deg(msg)
        except ValueError:
            pass  # the last good angles are kept

    def on_odometry(self, msg) -> None:
        self.last_heard = time.monotonic()
        ns = msgs.stamp_ns(msg)
        if ns in self.answers:  # the plant asks again: the same answer
            self.publish_command(ns, self.answers[ns])
            return
        self.odom[ns] = msg
        self.try_sample(ns)

    def on_water(self, msg) -> None:
        ns = msgs.stamp_ns(msg)
        self.water[ns] = msg
        if ns in self.odom:
            self.try_sample(ns)

    def try_sample(self, ns: int) -> None:
        if self.use_water and ns not in self.water:
            return  # its water-relative velocity is still on its way
        odom = self.odom.pop(ns)
        water = self.water.pop(ns, None)
        for d in (self.odom, self.water):  # older samples never sampled: forget them
            for k in [k for k in d if k < ns]:
                del d[k]
        if self.last_ns is not None and ns - self.last_ns < self.period_ns - self.half_step_ns:
            return  # faster than the control period: sampled at the period only
        nav = msgs.navigation(odom, water, self.units)
        t_s = ns * 1e-9
        if not nav.is_finite():
            self.refusals["odometry"] = (f"odometry at t = {t_s:.6g} s has a non-finite value "
                                         "(NaN or inf): refused, the previous command is held")
            self.remember(ns, self.command)
            return
        self.refusals.pop("odometry", None)
        try:
            cmd = self.stepper.command(self.units.t_T(ns), nav)
        except Exception as e:  # the law's own error: rudders to zero, said on status
            self.error = f"the law failed at t = {t_s:.6g} s: {e}"
            cmd = (0.0, 0.0)
        self.command = cmd
        self.samples += 1
        if abs(cmd[0]) > self.limit or abs(cmd[1]) > self.limit:
            self.saturated += 1
        self.update_tracking()
        self.remember(ns, cmd)
        self.pub_ref.publish(msgs.reference(ns, self.stepper.ref, self.units))

    def update_tracking(self) -> None:
        s = self.scenario.settings
        ey = self.stepper.meas[1] - self.stepper.ref[0]
        ep = self.stepper.meas[2] - self.stepper.ref[3]
        diverged = abs(ey) > s.max_error_y or abs(math.degrees(ep)) > s.max_error_psi_deg
        self.tracking = "diverged" if diverged else "tracking"

    def remember(self, ns: int, cmd) -> None:
        self.last_ns = ns
        self.answers = {k: v for k, v in self.answers.items() if k >= ns - 4 * self.period_ns}
        self.answers[ns] = cmd
        self.publish_command(ns, cmd)

    def publish_command(self, ns: int, cmd) -> None:
        self.pub_rudders.publish(msgs.rudders(ns, *cmd))

    def check_silence(self) -> None:
        quiet = time.monotonic() - self.last_heard
        if quiet > self.timeout_s:
            if not self.silent:
                self.silent = True
                self.publish_status()
            self.command = (0.0, 0.0)
            # stamped on the wall clock, which no sample carries: not an answer to a sample
            self.publish_command(self._wall.now().nanoseconds, self.command)
        elif self.silent:
            self.silent = False
            self.publish_status()

    def status_fields(self) -> dict:
        quiet = time.monotonic() - self.last_heard
        out = {"t_s": (self.last_ns or 0) * 1e-9, "verdict": self.tracking,
               "samples": self.samples, "saturated": self.samples > 0 and (
                   abs(self.command[0]) > self.limit or abs(self.command[1]) > self.limit),
               "saturated_fraction": self.saturated / self.samples if self.samples else 0.0,
               "command_deg": [float(self.command[0]), float(self.command[1])]}
        if self.silent:
            out["state"] = "silent"
            out["message"] = (f"no odometry for {quiet:.2f} s (timeout {self.timeout_s:g} s): "
                              "rudders held at zero")
        elif self.error:
            out["state"] = "error"
            out["message"] = self.error
        return out


def spin(owner, context, until=None) -> None:
    """Spin ``owner``'s node until it is finished (or ``until()``), SPIN_S at a time, so
    that Ctrl-C (KeyboardInterrupt) is seen within SPIN_S; the node is destroyed and its
    bag closed on the way out, however it ends."""
    try:  # rclpy's events executor: a third of the single-threaded one's latency here
        from rclpy.experimental import EventsExecutor as Executor
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor as Executor

    executor = Executor(context=context)
    executor.add_node(owner.node)
    try:
        while not owner.finished and context.ok() and not (until and until()):
            interrupt.check()  # Ctrl-C of the command line (its worker thread)
            executor.spin_once(timeout_sec=SPIN_S)
        if owner.finished:  # let the last status go out
            end = time.monotonic() + 0.2
            owner.publish_status()
            while time.monotonic() < end and context.ok():
                executor.spin_once(timeout_sec=SPIN_S)
    finally:
        owner.close()
        executor.remove_node(owner.node)
        owner.node.destroy_node()
