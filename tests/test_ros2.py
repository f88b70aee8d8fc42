"""auvtrack through ROS 2: the conventions, the loop split in two (in one process, and as two
nodes in two processes over DDS on localhost, lockstep and real time) against ``simulate``,
the bags written by ``run --rosbag`` and read back, and the refusals of bad input.

Every test runs on a ROS_DOMAIN_ID of its own session (random) with discovery kept on
localhost."""
from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the ros extra is not installed")
pytest.importorskip("rosbags", reason="the ros extra is not installed")

from auvtrack.config import rosbag as conv  # noqa: E402
from auvtrack.config.scenarios import load_scenario  # noqa: E402
from auvtrack.engine.simulate import simulate  # noqa: E402
from auvtrack.engine.stepping import Navigation, lockstep  # noqa: E402

AUVTRACK = str(Path(sys.executable).with_name("auvtrack"))
PERIOD = ["settings.control_period=0.01"]


@pytest.fixture(scope="module", autouse=True)
def ros_domain():
    """A domain of this session's own, discovery on localhost only."""
    old = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _domain_env(offset: int = 0) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str((int(os.environ["ROS_DOMAIN_ID"]) + offset) % 101 + 100)
    return env


# --- conventions ---------------------------------------------------------------------------

def test_enu_flu_conventions_closed_forms():
    """Heading north (ψ = 0) is ENU yaw π/2, east (ψ = π/2) is yaw 0; sway to starboard is
    -left; a yaw rate to starboard is negative about z up; metres and seconds from L and U."""
    units = conv.Units(length_m=5.0, speed_m_per_s=2.0)
    nav = Navigation(x_L=3.0, y_L=-2.0, psi_rad=0.0, r_rad_per_T=0.1, u_ground_U=1.0,
                     v_ground_U=0.2, u_water_U=1.0, v_water_U=0.2)
    o = conv.odometry_fields(nav, units)
    assert o["east_m"] == -10.0 and o["north_m"] == 15.0
    assert o["quaternion"] == pytest.approx((0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert o["forward_m_per_s"] == 2.0 and o["left_m_per_s"] == -0.4
    assert o["yaw_rate_rad_per_s"] == pytest.approx(-0.1 * 2.0 / 5.0, abs=1e-16)
    east = conv.odometry_fields(Navigation(0, 0, math.pi / 2, 0, 1, 0, 1, 0), units)
    assert conv.yaw_of_quaternion(*east["quaternion"]) == pytest.approx(0.0, abs=1e-15)
    assert units.stamp_ns(1.0) == 2_500_000_000  # T = L/U = 2.5 s
    # and back: a round trip costs rounding only
    back = conv.navigation_of(o["east_m"], o["north_m"], o["quaternion"], o["forward_m_per_s"],
                              o["left_m_per_s"], o["yaw_rate_rad_per_s"], 2.0, -0.4, units)
    for a, b in zip(back.__dict__.values(), nav.__dict__.values()):
        assert a == pytest.approx(b, abs=1e-15)
    # ẏ = u sin ψ + v cos ψ (Eq. 24): at ψ = 30°, u = 1, v = 0.2
    n30 = Navigation(0, 0, math.radians(30), 0, 1.0, 0.2, 1.0, 0.2)
    assert n30.ydot_U() == pytest.approx(0.5 + 0.2 * math.sqrt(3) / 2, abs=1e-15)


@pytest.mark.parametrize("name", ["physical-ct-current", "path-straight-seed-ct"])
def test_split_loop_in_process_equals_simulate(name):
    """Plant and controller wired directly (engine.stepping) fly what simulate flies with
    the same control period: to rounding (1e-9 L asked)."""
    sc = load_scenario(name, PERIOD + ["settings.t_final=10"])
    ref = simulate(sc)
    res, commands, _ = lockstep(sc)
    assert res.verdict == ref.verdict == "stable"
    assert len(commands) == 1000
    np.testing.assert_allclose(res.plant_states[:, :2], ref.plant_states[:, :2], rtol=0,
                               atol=1e-9)
    # the commands applied (the last sample, at t_final, is applied to nothing: the split
    # loop saves the command it held there, simulate the law's fresh one)
    np.testing.assert_allclose(res.rudders[:-1], ref.rudders[:-1], rtol=0, atol=1e-9)


def _heading_pd(t, m, ref, act):
    """A plain-Python law: PD on the heading error by the stern rudder (deg)."""
    return (40.0 * (m.psi_rad - ref.psi_d_rad) + 20.0 * (m.r_rad_per_T - ref.psidot_d_rad_per_T),
            0.0)


def test_split_loop_flies_a_plain_python_law_as_simulate_python():
    """A plain-Python law on the controller's side of the split loop flies what
    ``simulate_python`` flies with the same control period."""
    from auvtrack.engine.python_loop import simulate_python
    from auvtrack.engine.stepping import PythonCommand

    sc = load_scenario("seed-ct", ["settings.control_period=0.05", "settings.t_final=10"])
    ref = simulate_python(sc, _heading_pd)
    res, commands, _ = lockstep(sc, PythonCommand(sc, _heading_pd))
    assert len(commands) == 200 and ref.verdict == res.verdict == "stable"
    np.testing.assert_allclose(res.plant_states[:, :3], ref.plant_states[:, :3], rtol=0,
                               atol=1e-9)


def test_split_loop_flies_the_nmpc_as_run_nmpc():
    """The NMPC baseline on the controller's side of the split loop flies what ``run_nmpc``
    flies (a 2 T run of ``baseline-nmpc``)."""
    pytest.importorskip("casadi")
    import dataclasses

    from auvtrack.config.scenarios import load_nmpc_scenario
    from auvtrack.engine.nmpc_loop import run_nmpc
    from auvtrack.engine.stepping import NMPCCommand

    sc, cfg = load_nmpc_scenario("baseline-nmpc")
    sc = dataclasses.replace(sc, settings=dataclasses.replace(
        sc.settings, t_final=2.0, control_period=cfg.control_period))
    ref = run_nmpc(sc, cfg).result
    res, commands, _ = lockstep(sc, NMPCCommand(sc, cfg))
    assert ref.verdict == res.verdict == "stable" and len(commands) == 20
    np.testing.assert_allclose(res.plant_states[:, :3], ref.plant_states[:, :3], rtol=0,
                               atol=1e-9)


# --- two processes over DDS -----------------------------------------------------------------

def _pair(scenario: str, sets: list[str], bag: Path, env: dict, plant_extra=(), ctrl_extra=()):
    s = sum((["--set", x] for x in sets), [])
    plant = subprocess.Popen([AUVTRACK, "ros2", "plant", "--scenario", scenario, *s,
                              "--rosbag", str(bag), *plant_extra], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctrl = subprocess.Popen([AUVTRACK, "ros2", "controller", "--scenario", scenario, *s,
                             *ctrl_extra], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return plant, ctrl


def _finish(procs, timeout=240):
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=timeout)
        assert p.returncode == 0, err
        outs.append(out)
    return outs


def _bag_track(bag: Path, sc):
    """(t_T, x, y in L) of the odometry in a bag, read with rosbags' own reader."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_KILTED)
    L, U = sc.vehicle.length_m, sc.vehicle.speed_m_per_s
    t, x, y = [], [], []
    with Reader(bag) as r:
        conns = [c for c in r.connections if c.topic == "/auvtrack/odometry"]
        for c, t_ns, raw in r.messages(connections=conns):
            m = ts.deserialize_cdr(raw, c.msgtype)
            t.append(t_ns * 1e-9 * U / L)
            x.append(m.pose.pose.position.y / L)  # ENU: y is north
            y.append(m.pose.pose.position.x / L)  # x is east
    return np.array(t), np.array(x), np.array(y)


def _compare_lockstep(bag, name, t_final):
    sc = load_scenario(name, PERIOD + [f"settings.t_final={t_final}", "settings.save_every=0"])
    ref = simulate(load_scenario(name, PERIOD + [f"settings.t_final={t_final}",
                                                 f"settings.save_every={sc.settings.hold_every}"]))
    t, x, y = _bag_track(bag, sc)
    assert t.size == ref.t.size  # one sample a control period, the last included
    np.testing.assert_allclose(t, ref.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(y, ref.plant_states[:, 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(x, ref.plant_states[:, 0], rtol=0, atol=1e-9)


def test_lockstep_over_dds_equals_simulate(tmp_path):
    """The controller node in another process, the plant node in this one, lockstep over
    DDS: ``physical-ct-current`` (a cross current, sway through the water) matches simulate
    with the same control period within 1e-9 L at every period (a 3 T run here; a path and
    the full runs, both nodes as commands, are in the slow profile)."""
    import auvtrack.ros2 as ros

    name, sets = "physical-ct-current", PERIOD + ["settings.t_final=3"]
    env = _domain_env(0)
    ctrl = subprocess.Popen([AUVTRACK, "ros2", "controller", "--scenario", name,
                             *sum((["--set", x] for x in sets), [])], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sc = load_scenario(name, sets + ["settings.save_every=10"])  # every control period
    old = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    try:
        with ros.ros_context() as context:
            plant = ros.PlantNode(sc, context)
            deadline = time.monotonic() + 120
            ros.spin(plant, context, until=lambda: time.monotonic() > deadline)
    finally:
        os.environ["ROS_DOMAIN_ID"] = old
        out, err = ctrl.communicate(timeout=30)
    assert ctrl.returncode == 0, err
    res, ref = plant.result(), simulate(sc)
    assert res.verdict == ref.verdict == "stable" and plant.periods == 300
    np.testing.assert_allclose(res.plant_states[:, :2], ref.plant_states[:, :2], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(res.rudders[:-1], ref.rudders[:-1], rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name, t_final", [("path-straight-seed-ct", 5), ("physical-ct-current", 5),
                                           ("physical-ct-current", None),
                                           ("path-straight-seed-ct", None)])
def test_lockstep_over_dds_paths_and_full_runs(tmp_path, name, t_final):
    """The same through DDS for a path (the guidance in the controller node), and both
    scenarios over their whole horizon (60 T, 70 T)."""
    sets = PERIOD + ([f"settings.t_final={t_final}"] if t_final else [])
    tf = load_scenario(name, sets).settings.t_final
    _finish(_pair(name, sets, tmp_path / "bag", _domain_env(7)), timeout=900)
    _compare_lockstep(tmp_path / "bag", name, tf)


@pytest.mark.slow
def test_real_time_within_a_thousandth_of_L_over_20_T(tmp_path):
    """On the wall clock (T = L/U = 3.5 s, 20 T = 71 s, from the controller's first answer)
    the loop stays within 1e-3 L of simulate; the plant says how many commands were late
    (it held the previous one over those periods)."""
    name, sets = "physical-ct-current", PERIOD + ["settings.t_final=20"]
    outs = _finish(_pair(name, sets, tmp_path / "bag", _domain_env(9), ("--real-time",),
                         ("--real-time",)), timeout=400)
    assert "stable" in outs[0] and " commands late" in outs[0]
    sc = load_scenario(name, sets + ["settings.save_every=10"])
    ref = simulate(sc)
    t, x, y = _bag_track(tmp_path / "bag", sc)
    n = min(t.size, ref.t.size)
    assert n >= ref.t.size - 1
    assert np.max(np.abs(y[:n] - ref.plant_states[:n, 1])) < 1e-3


# --- bags -----------------------------------------------------------------------------------

def test_run_rosbag_stamps_and_samples(tmp_path, capsys):
    """``run --rosbag``: one message a saved sample on each topic, bag time and header stamp
    both t_T·L/U s, positions in ENU metres, read back by rosbags' own reader."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from auvtrack.cli import main

    bag = tmp_path / "bag"
    sets = ["settings.t_final=4", "settings.save_every=50"]
    assert main(["run", "--scenario", "seed-ct", *sum((["--set", s] for s in sets), []),
                 "--rosbag", str(bag)]) == 0
    res = simulate(load_scenario("seed-ct", sets))
    T = res.scenario.vehicle.length_m / res.scenario.vehicle.speed_m_per_s
    ts = get_typestore(Stores.ROS2_KILTED)
    with Reader(bag) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        assert topics == {t: conv.MESSAGE_TYPES[t] for t in (
            "/auvtrack/odometry", "/auvtrack/water_velocity", "/auvtrack/rudders",
            "/auvtrack/rudder_angles", "/auvtrack/reference")}
        seen = {}
        for c, t_ns, raw in r.messages():
            m = ts.deserialize_cdr(raw, c.msgtype)
            stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            assert stamp == t_ns
            seen.setdefault(c.topic, []).append((t_ns, m))
    for topic, rows in seen.items():
        assert len(rows) == res.t.size == 81, topic
        want = np.rint(res.t * T * 1e9).astype(np.int64)
        np.testing.assert_array_equal([ns for ns, _ in rows], want)
    east = [m.pose.pose.position.x for _, m in seen["/auvtrack/odometry"]]
    np.testing.assert_allclose(east, res.plant_states[:, 1] * res.scenario.vehicle.length_m,
                               rtol=1e-15, atol=1e-15)
    stern = [m.position[0] for _, m in seen["/auvtrack/rudder_angles"]]
    np.testing.assert_allclose(np.degrees(stern), res.rudders[:, 2], rtol=1e-13, atol=1e-13)


def test_identify_reads_a_bag_as_its_log(tmp_path, capsys):
    """The log reader takes a bag (folder or .mcap) for a CSV log: the same columns as the
    run's own log table (``identify.logs.log_table``), to the CSV's 12 digits."""
    from auvtrack.cli import main
    from auvtrack.identify.logs import log_table, parse_log, read_log
    from auvtrack.config.files import csv_text

    bag = tmp_path / "bag"
    sets = ["settings.t_final=3"]
    assert main(["run", "--scenario", "seed-ct", "--set", sets[0], "--rosbag", str(bag)]) == 0
    res = simulate(load_scenario("seed-ct", sets))
    v = res.scenario.vehicle
    from_bag = read_log(bag, v)
    from_csv = parse_log(csv_text(log_table(res.t, res.plant_states[:, :5], res.rudders[:, 2],
                                            res.rudders[:, 3], v)), v, "run")
    assert read_log(next(bag.glob("*.mcap")), v).samples == from_bag.samples == res.t.size
    # stamps are whole nanoseconds: t_T to 0.5 ns / T
    T_s = v.length_m / v.speed_m_per_s
    np.testing.assert_allclose(from_bag.t_T, from_csv.t_T, rtol=0, atol=0.51e-9 / T_s)
    for q in ("x", "y", "psi", "v", "r"):
        np.testing.assert_allclose(from_bag.outputs[q], from_csv.outputs[q], rtol=1e-10,
                                   atol=1e-11)
    np.testing.assert_allclose(from_bag.stern_deg, res.rudders[:, 2], rtol=1e-10, atol=1e-10)


def test_rosbag_refuses_a_folder_that_is_not_a_bag(tmp_path, capsys):
    from auvtrack.cli import main

    (tmp_path / "notes.txt").write_text("mine")
    assert main(["run", "--scenario", "seed-ct", "--rosbag", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a rosbag2 folder" in err[0]
    assert (tmp_path / "notes.txt").read_text() == "mine"


# --- bad input --------------------------------------------------------------------------------

class _Probe:
    """A node of the test's own: publishes on the auvtrack topics, keeps what it hears."""

    def __init__(self, context):
        from rclpy.node import Node
        from std_msgs.msg import String

        from auvtrack.ros2 import messages as msgs

        self.msgs = msgs
        self.node = Node("auvtrack_test_probe", context=context)
        self.status, self.rudders = [], []
        self.node.create_subscription(String, conv.TOPIC_STATUS,
                                      lambda m: self.status.append(json.loads(m.data)), msgs.QOS)
        self.node.create_subscription(msgs.JointState, conv.TOPIC_RUDDERS,
                                      lambda m: self.rudders.append(m), msgs.QOS)
        self.odom = self.node.create_publisher(msgs.Odometry, conv.TOPIC_ODOMETRY, msgs.QOS)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def until(self, cond, timeout=30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
            if cond():
                return True
        return False

    def controller_status(self):
        return [s for s in self.status if s.get("node") == "controller"]


def test_controller_refuses_bad_input_and_zeroes_rudders_when_silent(tmp_path):
    """A silent odometry: zero rudders, said on status. A wrong-typed publisher on the
    odometry topic: refused, said. An odometry with a NaN: refused, the previous command
    held (stamped as the refused sample), said."""
    from std_msgs.msg import String

    import auvtrack.ros2 as ros

    import threading

    from auvtrack.ros2 import ControllerNode, spin

    env = _domain_env(20)
    old = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    sc = load_scenario("seed-ct", PERIOD)
    stop = threading.Event()

    def controller():  # the node in a thread of this process, a context of its own
        with ros.ros_context() as c:
            spin(ControllerNode(sc, context=c, odometry_timeout_s=0.3, exit_with_plant=False),
                 c, until=stop.is_set)
    worker = threading.Thread(target=controller, daemon=True)
    worker.start()
    try:
        with ros.ros_context() as context:
            p = _Probe(context)
            assert p.until(lambda: any(s.get("state") == "silent" for s in p.controller_status()))
            silent = [s for s in p.controller_status() if s.get("state") == "silent"][-1]
            assert "no odometry" in silent["message"] and "rudders held at zero" in silent["message"]
            assert p.until(lambda: len(p.rudders) > 0)
            assert list(p.rudders[-1].position) == [0.0, 0.0]
            # a publisher of another type on the odometry topic (a participant of its own)
            from rclpy.node import Node

            with ros.ros_context() as other:
                stranger = Node("auvtrack_test_stranger", context=other)
                stranger.create_publisher(String, conv.TOPIC_ODOMETRY, p.msgs.QOS)
                assert p.until(lambda: any(
                    "std_msgs/msg/String by node 'auvtrack_test_stranger'" in
                    " ".join(s.get("refused", [])) for s in p.controller_status()))
                stranger.destroy_node()
            # a good sample, then one with a NaN
            units = conv.Units.of(sc.vehicle)
            good = Navigation(0.0, 0.0, math.radians(30), 0.0, 1.0, 0.0, 1.0, 0.0)
            ns1, ns2 = units.stamp_ns(0.0), units.stamp_ns(0.01)
            p.rudders.clear()
            assert p.until(lambda: (p.odom.publish(p.msgs.odometry(ns1, good, units)) or
                                    any(p.msgs.stamp_ns(m) == ns1 for m in p.rudders)), 10)
            first = next(m for m in p.rudders if p.msgs.stamp_ns(m) == ns1)
            assert abs(first.position[0]) > 0.01  # the law's command at the seed's start
            bad = p.msgs.odometry(ns2, good, units)
            bad.pose.pose.position.x = float("nan")
            assert p.until(lambda: (p.odom.publish(bad) or
                                    any(p.msgs.stamp_ns(m) == ns2 for m in p.rudders)), 10)
            held = next(m for m in p.rudders if p.msgs.stamp_ns(m) == ns2)
            assert list(held.position) == list(first.position)
            assert p.until(lambda: any("non-finite" in " ".join(s.get("refused", []))
                                       for s in p.controller_status()))
            p.node.destroy_node()
    finally:
        os.environ["ROS_DOMAIN_ID"] = old
        stop.set()
        worker.join(timeout=10)
    assert not worker.is_alive()


@pytest.mark.slow
def test_ctrl_c_stops_both_nodes_and_closes_the_bag_whole(tmp_path):
    """Ctrl-C (SIGINT) during a real-time run: both processes end (within a second) and the
    plant's bag is whole (rosbags reads every message it lists)."""
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "bag"
    plant, ctrl = _pair("seed-ct", PERIOD + ["settings.t_final=200"], bag, _domain_env(30),
                        ("--real-time",), ("--real-time",))
    plant.stdout.readline()  # the plant node is up
    time.sleep(6.0)  # the controller compiles its law and joins
    for p in (plant, ctrl):
        p.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    stopped = []
    for p in (plant, ctrl):
        p.communicate(timeout=10)
        stopped.append(time.monotonic() - t0)
        assert p.returncode == 130
    assert max(stopped) < 1.0, stopped
    with Reader(bag) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        n = sum(1 for _ in r.messages())
    assert counts["/auvtrack/odometry"] > 10 and n == sum(counts.values())


def _in_thread(make_node, stop):
    """Spin the node ``make_node(context)`` in a thread of this process (a context of its
    own) until ``stop`` is set; returns (thread, box holding the node)."""
    import threading

    import auvtrack.ros2 as ros

    box = {}

    def run():
        with ros.ros_context() as c:
            box["node"] = make_node(c)
            ros.spin(box["node"], c, until=stop.is_set)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, box


def test_law_parameters_change_at_run_time():
    """The law's Params are ROS parameters: lam_y set to 3 through the parameter service
    gives the command of the scenario written with controller.lambda = [3, 5]; a
    non-finite value is refused. The first command is simulate's first (same state)."""
    import threading

    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    import auvtrack.ros2 as ros
    from auvtrack.engine.stepping import ControllerStepper, PlantStepper

    sc = load_scenario("seed-ct", PERIOD + ["settings.t_final=1"])
    env = _domain_env(40)
    old = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    stop = threading.Event()
    worker, _ = _in_thread(lambda c: ros.ControllerNode(sc, context=c, exit_with_plant=False),
                           stop)
    units = conv.Units.of(sc.vehicle)
    nav = PlantStepper(sc).navigation()
    try:
        with ros.ros_context() as context:
            p = _Probe(context)

            def answer(ns):
                p.rudders.clear()
                msg = p.msgs.odometry(ns, nav, units)
                assert p.until(lambda: (p.odom.publish(msg) or
                                        any(p.msgs.stamp_ns(m) == ns for m in p.rudders)), 20)
                m = next(m for m in p.rudders if p.msgs.stamp_ns(m) == ns)
                return np.degrees(list(m.position))

            first = answer(units.stamp_ns(0.0))
            np.testing.assert_allclose(first, simulate(sc).rudders[0, :2], rtol=0, atol=1e-9)
            client = p.node.create_client(SetParameters, "/auvtrack_controller/set_parameters")
            assert client.wait_for_service(timeout_sec=10)

            def set_lam_y(value):
                req = SetParameters.Request(parameters=[ParameterMsg(
                    name="lam_y", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                       double_value=value))])
                fut = client.call_async(req)
                assert p.until(fut.done, 10)
                return fut.result().results[0]

            assert set_lam_y(3.0).successful
            assert not set_lam_y(float("nan")).successful
            t1 = 0.01
            after = answer(units.stamp_ns(t1))
            want = ControllerStepper(load_scenario(
                "seed-ct", PERIOD + ["settings.t_final=1", "controller.lambda=[3.0, 5.0]"]))
            np.testing.assert_allclose(after, want.command(t1, nav), rtol=0, atol=1e-9)
            p.node.destroy_node()
    finally:
        os.environ["ROS_DOMAIN_ID"] = old
        stop.set()
        worker.join(timeout=10)


def test_plant_refuses_a_nan_command_and_holds_the_previous():
    """A rudder command with a NaN at the plant: refused, said on its status, the previous
    command (zero at the start) held over the period, and the next sample published."""
    import threading

    import auvtrack.ros2 as ros

    sc = load_scenario("seed-ct", PERIOD)
    env = _domain_env(50)
    old = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
    stop = threading.Event()
    worker, box = _in_thread(lambda c: ros.PlantNode(sc, context=c), stop)
    units = conv.Units.of(sc.vehicle)
    try:
        with ros.ros_context() as context:
            p = _Probe(context)
            pub = p.node.create_publisher(p.msgs.JointState, conv.TOPIC_RUDDERS, p.msgs.QOS)
            ns0, ns1 = units.stamp_ns(0.0), units.stamp_ns(0.01)
            heard = []
            p.node.create_subscription(p.msgs.Odometry, conv.TOPIC_ODOMETRY,
                                       lambda m: heard.append(p.msgs.stamp_ns(m)), p.msgs.QOS)
            assert p.until(lambda: ns0 in heard, 20)
            bad = p.msgs.joint_state(ns0, conv.JOINTS, (float("nan"), 0.1))
            assert p.until(lambda: pub.publish(bad) or ns1 in heard, 10)
            assert p.until(lambda: any("refused" in " ".join(s.get("refused", [])) and
                                       s.get("node") == "plant" for s in p.status), 10)
            plant = box["node"]
            assert plant.refused_commands >= 1 and plant.command == (0.0, 0.0)
            assert plant.periods == 1
            p.node.destroy_node()
    finally:
        os.environ["ROS_DOMAIN_ID"] = old
        stop.set()
        worker.join(timeout=10)


def test_without_the_extra_one_line_names_it(monkeypatch, capsys):
    """auvtrack.ros2 without rclpy: one ImportError line naming pip install 'auvtrack[ros]';
    the command line says it as its one-line error, exit status 2."""
    import importlib

    from auvtrack.cli import main

    for name in [m for m in sys.modules if m == "auvtrack.ros2" or m.startswith("auvtrack.ros2.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rclpy", None)
    with pytest.raises(ImportError) as e:
        importlib.import_module("auvtrack.ros2")
    assert str(e.value).count("\n") == 0 and "pip install 'auvtrack[ros]'" in str(e.value)
    assert main(["ros2", "plant", "--scenario", "seed-ct"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'auvtrack[ros]'" in err[0]
