"""Control periods per second of the closed loop through ROS 2 in lockstep: the plant node
in this process, the controller node (``auvtrack ros2 controller``) in another, over DDS
on localhost, flying ``physical-ct-current`` with ``settings.control_period = 0.01`` T.

The baseline, measured in the same run: the in-process ``simulate`` of the same scenario
(its control periods per second, after a warm-up call), and the ratio of the two. The
timing starts at the first command received (after discovery and the controller's law
compile) and ends at the last period. The load average is printed beside each figure (the
machine may be shared).

Usage: python bench/bench_ros2.py [--t-final T] [--quick]
"""
from __future__ import annotations

import argparse
import os
import random
import subprocess
import sys
import time
from pathlib import Path


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-final", type=float, default=30.0, help="run length (T)")
    ap.add_argument("--quick", action="store_true", help="a 5 T run")
    a = ap.parse_args()
    t_final = 5.0 if a.quick else a.t_final
    sets = ["settings.control_period=0.01", f"settings.t_final={t_final:g}"]
    os.environ["ROS_DOMAIN_ID"] = str(random.randint(120, 200))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

    from auvtrack.config.scenarios import load_scenario
    from auvtrack.engine.simulate import simulate
    import auvtrack.ros2 as ros

    scenario = load_scenario("physical-ct-current", sets)
    periods = int(round(t_final / 0.01))
    simulate(scenario)  # warm
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        simulate(scenario)
        best = min(best, time.perf_counter() - t0)
    sim_rate = periods / best
    print(f"simulate (in process): {sim_rate:,.0f} control periods/s "
          f"({best * 1e3:.1f} ms for {periods} periods)  [{load()}]")

    exe = Path(sys.executable).with_name("auvtrack")
    args = [str(exe), "ros2", "controller", "--scenario", "physical-ct-current"]
    for s in sets:
        args += ["--set", s]
    ctrl = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        with ros.ros_context() as context:
            node = ros.PlantNode(scenario, context)
            first = {}
            on_rudders = node.on_rudders

            def timed(msg):
                first.setdefault("t", time.perf_counter())
                on_rudders(msg)
            node.on_rudders = timed
            # the subscription holds the bound method: re-create it with the timed one
            for sub in list(node.node.subscriptions):
                if sub.topic_name == "/auvtrack/rudders":
                    node.node.destroy_subscription(sub)
            from auvtrack.ros2 import messages as msgs
            node.node.create_subscription(msgs.JointState, "/auvtrack/rudders", timed, msgs.QOS)
            ros.spin(node, context)
            elapsed = time.perf_counter() - first["t"]
            res = node.result()
    finally:
        try:
            ctrl.wait(timeout=10)
        except subprocess.TimeoutExpired:
            ctrl.kill()
    rate = periods / elapsed
    print(f"lockstep through ROS 2 (2 processes, DDS): {rate:,.0f} control periods/s "
          f"({elapsed:.2f} s for {periods} periods, verdict {res.verdict})  [{load()}]")
    print(f"ratio simulate / ROS 2 lockstep: {sim_rate / rate:,.0f}x  [{load()}]")
    print(f"real time needs {1 / (0.01 * scenario.vehicle.length_m / scenario.vehicle.speed_m_per_s):.1f} "
          f"periods/s: lockstep runs {rate * 0.01 * scenario.vehicle.length_m / scenario.vehicle.speed_m_per_s:.1f}x "
          "faster than real time")


if __name__ == "__main__":
    main()
