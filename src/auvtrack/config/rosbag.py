"""The ROS 2 conventions of auvtrack, shared by the nodes (``auvtrack.ros2``) and the bags
(``auvtrack run --rosbag``, read back by ``auvtrack identify``).

Topics, message types, frames and QoS are fixed here; the model's normalized units (L, U,
T = L/U) become SI with the vehicle's ``length_m`` and ``speed_m_per_s``:

- pose in metres in frame ``odom``, ENU: east = y·L, north = x·L, yaw = π/2 - ψ
  (the model's x points north, y east, ψ from north towards east);
- twist in ``base_link``, FLU: forward = u·U, left = -v·U, yaw rate = -r·U/L, the
  velocity over ground (the water-relative velocity on its own topic);
- rudders in radians (``sensor_msgs/JointState`` joints ``stern_rudder``, ``bow_rudder``);
- every stamp is t_T·L/U seconds from 0 (simulated time in lockstep).

Bags are rosbag2 in MCAP, written and read with ``rosbags`` (pure Python, the ``ros``
extra). This module imports ``rosbags`` only when a bag is written or read.
"""
from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvtrack.engine.stepping import Navigation
from auvtrack.schema import ConfigError

TOPIC_ODOMETRY = "/auvtrack/odometry"
TOPIC_WATER_VELOCITY = "/auvtrack/water_velocity"
TOPIC_RUDDERS = "/auvtrack/rudders"            # the controller's command
TOPIC_RUDDER_ANGLES = "/auvtrack/rudder_angles"  # the plant's applied rudder angles
TOPIC_REFERENCE = "/auvtrack/reference"
TOPIC_STATUS = "/auvtrack/status"
TOPIC_CLOCK = "/clock"

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
JOINTS = ("stern_rudder", "bow_rudder")
REFERENCE_JOINTS = ("y_d", "psi_d")  # position: east (m), ENU yaw (rad); velocity, effort: rates

# QoS of every auvtrack topic: reliable, volatile, keep last QOS_DEPTH messages
# (/clock: the same, as rclpy's own clock subscription is reliable).
QOS_DEPTH = 10

MESSAGE_TYPES = {
    TOPIC_ODOMETRY: "nav_msgs/msg/Odometry",
    TOPIC_WATER_VELOCITY: "geometry_msgs/msg/TwistStamped",
    TOPIC_RUDDERS: "sensor_msgs/msg/JointState",
    TOPIC_RUDDER_ANGLES: "sensor_msgs/msg/JointState",
    TOPIC_REFERENCE: "sensor_msgs/msg/JointState",
    TOPIC_STATUS: "std_msgs/msg/String",
    TOPIC_CLOCK: "rosgraph_msgs/msg/Clock",
}

EXTRA_HINT = "pip install 'auvtrack[ros]'"


@dataclass(frozen=True)
class Units:
    """The vehicle's SI scales: L (m), U (m/s), T = L/U (s)."""

    length_m: float
    speed_m_per_s: float

    @classmethod
    def of(cls, vehicle) -> Units:
        return cls(float(vehicle.length_m), float(vehicle.speed_m_per_s))

    @property
    def time_s(self) -> float:
        return self.length_m / self.speed_m_per_s

    def stamp_ns(self, t_T: float) -> int:
        """The stamp (integer ns) of the model time t_T: t_T·L/U seconds."""
        return int(round(t_T * self.time_s * 1e9))

    def t_T(self, stamp_ns: int) -> float:
        return stamp_ns * 1e-9 / self.time_s


def split_ns(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a stamp in ns."""
    return int(ns // 1_000_000_000), int(ns % 1_000_000_000)


def joined_ns(sec: int, nanosec: int) -> int:
    return int(sec) * 1_000_000_000 + int(nanosec)


def yaw_enu(psi_rad: float) -> float:
    """ENU yaw (from east, counter-clockwise) of the model's heading ψ (from north, clockwise)."""
    return math.pi / 2.0 - psi_rad


def psi_of_yaw(yaw_rad: float) -> float:
    return math.pi / 2.0 - yaw_rad


def quaternion_of_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw_rad`` about the vertical."""
    return 0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw of a quaternion (its rotation about the vertical, ZYX convention)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_fields(nav: Navigation, units: Units) -> dict:
    """Odometry numbers in SI, ENU/FLU: east_m, north_m, quaternion (x, y, z, w),
    forward_m_per_s, left_m_per_s, yaw_rate_rad_per_s (the twist over ground)."""
    L, U = units.length_m, units.speed_m_per_s
    return {"east_m": nav.y_L * L, "north_m": nav.x_L * L,
            "quaternion": quaternion_of_yaw(yaw_enu(nav.psi_rad)),
            "forward_m_per_s": nav.u_ground_U * U, "left_m_per_s": -nav.v_ground_U * U,
            "yaw_rate_rad_per_s": -nav.r_rad_per_T * U / L}


def navigation_of(east_m, north_m, quaternion, forward_m_per_s, left_m_per_s,
                  yaw_rate_rad_per_s, water_forward_m_per_s, water_left_m_per_s,
                  units: Units) -> Navigation:
    """:class:`Navigation` from the odometry and the water-relative twist (SI, ENU/FLU)."""
    L, U = units.length_m, units.speed_m_per_s
    return Navigation(x_L=north_m / L, y_L=east_m / L,
                      psi_rad=psi_of_yaw(yaw_of_quaternion(*quaternion)),
                      r_rad_per_T=-yaw_rate_rad_per_s * L / U,
                      u_ground_U=forward_m_per_s / U, v_ground_U=-left_m_per_s / U,
                      u_water_U=water_forward_m_per_s / U, v_water_U=-water_left_m_per_s / U)


# --- bags ---------------------------------------------------------------------------------

def require_rosbags():
    """(Reader, Writer, StoragePlugin, typestore) of rosbags; ConfigError naming the extra
    when it is missing."""
    try:
        from rosbags.rosbag2 import Reader, StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError(f"rosbag2 files need the rosbags package: {EXTRA_HINT}") from None
    return Reader, Writer, StoragePlugin, get_typestore(Stores.ROS2_KILTED)


def _header(ts, ns: int, frame: str):
    sec, nanosec = split_ns(ns)
    return ts.types["std_msgs/msg/Header"](
        stamp=ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id=frame)


def _vector3(ts, x, y, z):
    return ts.types["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _joint_state(ts, ns, names, position, velocity=(), effort=()):
    f8 = np.float64
    return ts.types["sensor_msgs/msg/JointState"](
        header=_header(ts, ns, FRAME_BASE), name=list(names),
        position=np.asarray(position, f8), velocity=np.asarray(velocity, f8),
        effort=np.asarray(effort, f8))


def _odometry(ts, ns, nav: Navigation, units: Units):
    T = ts.types
    o = odometry_fields(nav, units)
    qx, qy, qz, qw = o["quaternion"]
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=o["east_m"], y=o["north_m"], z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
    twist = T["geometry_msgs/msg/Twist"](
        linear=_vector3(ts, o["forward_m_per_s"], o["left_m_per_s"], 0.0),
        angular=_vector3(ts, 0.0, 0.0, o["yaw_rate_rad_per_s"]))
    zeros = np.zeros(36)
    return T["nav_msgs/msg/Odometry"](
        header=_header(ts, ns, FRAME_ODOM), child_frame_id=FRAME_BASE,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zeros.copy()))


def _water_twist(ts, ns, nav: Navigation, units: Units):
    T = ts.types
    U = units.speed_m_per_s
    return T["geometry_msgs/msg/TwistStamped"](
        header=_header(ts, ns, FRAME_BASE),
        twist=T["geometry_msgs/msg/Twist"](linear=_vector3(ts, nav.u_water_U * U,
                                                           -nav.v_water_U * U, 0.0),
                                           angular=_vector3(ts, 0.0, 0.0, 0.0)))


def result_navigation(result) -> list[Navigation]:
    """The saved samples of a run as :class:`Navigation` (true state; the velocity over
    ground adds the scenario's mean current, rotated into the body frame)."""
    sc = result.scenario
    cx, cy = (float(c) for c in sc.current.velocity_U())
    u = float(sc.vehicle.coefficients.u)
    x = result.plant_states
    out = []
    for k in range(x.shape[0]):
        psi, v = float(x[k, 2]), float(x[k, 3])
        c, s = math.cos(psi), math.sin(psi)
        out.append(Navigation(x_L=float(x[k, 0]), y_L=float(x[k, 1]), psi_rad=psi,
                              r_rad_per_T=float(x[k, 4]), u_ground_U=u + cx * c + cy * s,
                              v_ground_U=v - cx * s + cy * c, u_water_U=u, v_water_U=v))
    return out


def write_result_bag(result, directory) -> Path:
    """The saved samples of ``result`` as a rosbag2 (MCAP) in ``directory``: one message a
    sample on the odometry, water velocity, rudders (command), rudder angles (applied) and
    reference topics, each stamped (header and bag time) t_T·L/U s. Written beside
    ``directory`` and moved into place whole; an earlier bag there is replaced, anything
    else there is refused (ConfigError)."""
    Reader, Writer, StoragePlugin, ts = require_rosbags()
    directory = Path(directory)
    if directory.exists() and not is_bag(directory):
        raise ConfigError(f"--rosbag {directory}: exists and is not a rosbag2 folder "
                          "(choose a new folder)")
    units = Units.of(result.scenario.vehicle)
    parent = directory.parent if str(directory.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{directory.name}.", suffix=".part", dir=parent))
    bag = staging / directory.name
    try:
        with BagWriter(bag, units) as w:
            deg = math.pi / 180.0
            ref = result.references
            rud = result.rudders
            for k, nav in enumerate(result_navigation(result)):
                ns = units.stamp_ns(float(result.t[k]))
                w.navigation(ns, nav)
                w.rudders(ns, rud[k, 0] * deg, rud[k, 1] * deg)
                w.rudder_angles(ns, rud[k, 2] * deg, rud[k, 3] * deg)
                w.reference(ns, ref[k] * np.array([1, 1, 1, deg, deg, deg]))
        if directory.exists():
            old = staging / ".old"
            os.replace(directory, old)
        os.replace(bag, directory)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return directory


def is_bag(path) -> bool:
    """A rosbag2 folder (metadata.yaml) or a lone .mcap file."""
    path = Path(path)
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or (
        path.is_file() and path.suffix == ".mcap")


class BagWriter:
    """A rosbag2 (MCAP) being written on the auvtrack topics; a context manager whose exit
    closes the bag whole (metadata written), on Ctrl-C too."""

    def __init__(self, path, units: Units):
        _, Writer, StoragePlugin, self._ts = require_rosbags()
        self.units = units
        self._writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
        self._connections = {}
        self._open = False

    def __enter__(self) -> BagWriter:
        self._writer.open()
        self._open = True
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()

    def _write(self, topic: str, ns: int, msg) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._connections[topic] = self._writer.add_connection(
                topic, MESSAGE_TYPES[topic], typestore=self._ts)
        self._writer.write(conn, int(ns), self._ts.serialize_cdr(msg, MESSAGE_TYPES[topic]))

    def navigation(self, ns: int, nav: Navigation) -> None:
        """The odometry and the water-relative twist of one sample."""
        self._write(TOPIC_ODOMETRY, ns, _odometry(self._ts, ns, nav, self.units))
        self._write(TOPIC_WATER_VELOCITY, ns, _water_twist(self._ts, ns, nav, self.units))

    def rudders(self, ns: int, stern_rad: float, bow_rad: float) -> None:
        self._write(TOPIC_RUDDERS, ns, _joint_state(self._ts, ns, JOINTS, (stern_rad, bow_rad)))

    def rudder_angles(self, ns: int, stern_rad: float, bow_rad: float) -> None:
        self._write(TOPIC_RUDDER_ANGLES, ns,
                    _joint_state(self._ts, ns, JOINTS, (stern_rad, bow_rad)))

    def reference(self, ns: int, ref) -> None:
        """The reference (core.reference layout in rad: y_d, ẏ_d, ÿ_d, ψ_d, ψ̇_d, ψ̈_d) as
        a JointState: position (east m, ENU yaw rad), velocity and effort (their rates)."""
        L, U = self.units.length_m, self.units.speed_m_per_s
        T = self.units.time_s
        pos = (ref[0] * L, yaw_enu(ref[3]))
        vel = (ref[1] * U, -ref[4] / T)
        acc = (ref[2] * U / T, -ref[5] / T ** 2)
        self._write(TOPIC_REFERENCE, ns, _joint_state(self._ts, ns, REFERENCE_JOINTS, pos, vel,
                                                      acc))


def read_bag(path) -> dict[str, list[tuple[int, int, object]]]:
    """Every message of the auvtrack topics in a bag: {topic: [(bag time ns, header stamp
    ns, message)]}, in bag order. ConfigError (one line) for a folder that is not a bag."""
    Reader, _, _, ts = require_rosbags()
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    out: dict[str, list] = {}
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in MESSAGE_TYPES]
            for conn in conns:
                if conn.msgtype != MESSAGE_TYPES[conn.topic]:
                    raise ConfigError(f"{path}: topic {conn.topic} holds {conn.msgtype}, "
                                      f"expected {MESSAGE_TYPES[conn.topic]}")
            for conn, t_ns, raw in reader.messages(connections=conns):
                msg = ts.deserialize_cdr(raw, conn.msgtype)
                stamp = getattr(msg, "header", None)
                ns = joined_ns(stamp.stamp.sec, stamp.stamp.nanosec) if stamp else t_ns
                out.setdefault(conn.topic, []).append((int(t_ns), ns, msg))
    except ReaderError as e:
        raise ConfigError(f"{path}: not a readable rosbag2 ({e})") from None
    return out


def bag_log_columns(path, vehicle) -> dict[str, np.ndarray]:
    """A bag as the columns of a trial log in SI (``auvtrack.identify.logs``): t_s, x_m, y_m,
    psi_deg, r_deg_per_s, v_m_per_s (the sway through the water, when the bag has the
    water-relative twist) and the applied rudders delta_s_deg, delta_b_deg (the rudder
    angles topic, else the commands), matched to the odometry by stamp."""
    units = Units.of(vehicle)
    msgs = read_bag(path)
    odom = msgs.get(TOPIC_ODOMETRY, [])
    if not odom:
        raise ConfigError(f"{path}: no {TOPIC_ODOMETRY} messages in the bag")
    rudder_topic = TOPIC_RUDDER_ANGLES if TOPIC_RUDDER_ANGLES in msgs else TOPIC_RUDDERS
    if rudder_topic not in msgs:
        raise ConfigError(f"{path}: no {TOPIC_RUDDER_ANGLES} or {TOPIC_RUDDERS} messages in "
                          "the bag")
    rudders = {ns: m for _, ns, m in msgs[rudder_topic]}
    water = {ns: m for _, ns, m in msgs.get(TOPIC_WATER_VELOCITY, [])}
    cols = {k: [] for k in ("t_s", "x_m", "y_m", "psi_deg", "r_deg_per_s", "v_m_per_s",
                            "delta_s_deg", "delta_b_deg")}
    for _, ns, m in odom:
        r = rudders.get(ns)
        if r is None:
            continue
        p, q = m.pose.pose.position, m.pose.pose.orientation
        tw = m.twist.twist
        names = list(r.name)
        angles = dict(zip(names, np.asarray(r.position, float)))
        w = water.get(ns)
        nav = navigation_of(p.x, p.y, (q.x, q.y, q.z, q.w), tw.linear.x, tw.linear.y,
                            tw.angular.z, w.twist.linear.x if w else tw.linear.x,
                            w.twist.linear.y if w else tw.linear.y, units)
        cols["t_s"].append(ns * 1e-9)
        cols["x_m"].append(nav.x_L * units.length_m)
        cols["y_m"].append(nav.y_L * units.length_m)
        cols["psi_deg"].append(math.degrees(nav.psi_rad))
        cols["r_deg_per_s"].append(math.degrees(nav.r_rad_per_T / units.time_s))
        cols["v_m_per_s"].append(nav.v_water_U * units.speed_m_per_s)
        cols["delta_s_deg"].append(math.degrees(angles.get(JOINTS[0], 0.0)))
        cols["delta_b_deg"].append(math.degrees(angles.get(JOINTS[1], 0.0)))
    if not cols["t_s"]:
        raise ConfigError(f"{path}: no odometry message has a rudder message of the same stamp")
    return {k: np.asarray(v, float) for k, v in cols.items()}


def bag_sha256(path) -> str:
    """SHA-256 of a bag's files (a folder's in name order), to record where a fit came from."""
    import hashlib

    path = Path(path)
    h = hashlib.sha256()
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()
