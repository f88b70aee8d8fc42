"""rclpy messages of the auvtrack topics (``auvtrack.config.rosbag`` conventions)."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from auvtrack.config import rosbag as conv
from auvtrack.engine.stepping import Navigation

QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=conv.QOS_DEPTH, durability=DurabilityPolicy.VOLATILE)

TYPES = {conv.TOPIC_ODOMETRY: Odometry, conv.TOPIC_WATER_VELOCITY: TwistStamped,
         conv.TOPIC_RUDDERS: JointState, conv.TOPIC_RUDDER_ANGLES: JointState,
         conv.TOPIC_REFERENCE: JointState, conv.TOPIC_STATUS: String, conv.TOPIC_CLOCK: Clock}


def stamp(ns: int) -> Time:
    sec, nanosec = conv.split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


def stamp_ns(msg) -> int:
    return conv.joined_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)


def clock(ns: int) -> Clock:
    return Clock(clock=stamp(ns))


def odometry(ns: int, nav: Navigation, units: conv.Units) -> Odometry:
    o = conv.odometry_fields(nav, units)
    msg = Odometry()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = conv.FRAME_ODOM
    msg.child_frame_id = conv.FRAME_BASE
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = o["east_m"], o["north_m"], 0.0
    q = o["quaternion"]
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    t = msg.twist.twist
    t.linear.x, t.linear.y = o["forward_m_per_s"], o["left_m_per_s"]
    t.angular.z = o["yaw_rate_rad_per_s"]
    return msg


def water_velocity(ns: int, nav: Navigation, units: conv.Units) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = conv.FRAME_BASE
    msg.twist.linear.x = nav.u_water_U * units.speed_m_per_s
    msg.twist.linear.y = -nav.v_water_U * units.speed_m_per_s
    return msg


def navigation(odom: Odometry, water: TwistStamped | None, units: conv.Units) -> Navigation:
    """:class:`Navigation` of an odometry message (and the water-relative twist of the same
    stamp; None: the velocity over ground stands for it)."""
    p, q, t = odom.pose.pose.position, odom.pose.pose.orientation, odom.twist.twist
    w = water.twist.linear if water is not None else t.linear
    return conv.navigation_of(p.x, p.y, (q.x, q.y, q.z, q.w), t.linear.x, t.linear.y,
                              t.angular.z, w.x, w.y, units)


def joint_state(ns: int, names, position, velocity=(), effort=()) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp(ns)
    msg.header.frame_id = conv.FRAME_BASE
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def rudders(ns: int, stern_deg: float, bow_deg: float) -> JointState:
    return joint_state(ns, conv.JOINTS, (math.radians(stern_deg), math.radians(bow_deg)))


def rudders_deg(msg: JointState) -> tuple[float, float]:
    """(stern, bow) deg of a rudder message; ValueError (what is wrong) if it is not one."""
    names = list(msg.name)
    pos = list(msg.position)
    if len(names) != len(pos):
        raise ValueError(f"{len(names)} joint names but {len(pos)} positions")
    angles = dict(zip(names, pos))
    if conv.JOINTS[0] not in angles:
        raise ValueError(f"no joint {conv.JOINTS[0]!r} (joints: {names})")
    out = (math.degrees(angles[conv.JOINTS[0]]), math.degrees(angles.get(conv.JOINTS[1], 0.0)))
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"non-finite rudder angle {out} deg")
    return out


def reference(ns: int, ref, units: conv.Units) -> JointState:
    """The tracked reference (core.reference layout, rad) in SI (``config.rosbag``)."""
    L, U, T = units.length_m, units.speed_m_per_s, units.time_s
    ref = np.asarray(ref, float)
    return joint_state(ns, conv.REFERENCE_JOINTS, (ref[0] * L, conv.yaw_enu(ref[3])),
                       (ref[1] * U, -ref[4] / T), (ref[2] * U / T, -ref[5] / T ** 2))


def status(text: str) -> String:
    return String(data=text)
