"""Speed of auvtrack's Gymnasium environments (ratios against baselines in the same run).

    python bench/bench_envs.py [--quick]

For N = 1, 64, 1024 environments of the default task (physical-tracking with random starts,
control period 0.05 T, dt = 1e-3, uniform random actions, episodes ending and restarting as
they do): environment steps per second of TrackingVectorEnv, of gymnasium's SyncVectorEnv
over N TrackingEnv, and of the bare batch engine doing the same integration
(BatchSimulation.advance with the same held commands, ended runs restarted in place), so the
environment layer's cost is t_env / t_kernel - 1. Kernel and environment are timed in
turn ``--rounds`` times (default 2) and the best of each is kept, so a burst of load on a
shared machine weighs on neither alone; the load average is printed beside each figure.
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def load() -> str:
    return "{:.2f}".format(os.getloadavg()[0])


def vector_rate(env, steps: int, rng) -> float:
    env.reset(seed=0)
    acts = rng.uniform(-1, 1, (steps, env.num_envs, 2)).astype(np.float32)
    t0 = time.perf_counter()
    for a in acts:
        env.step(a)
    return steps * env.num_envs / (time.perf_counter() - t0)


def kernel_rate(n: int, steps: int, rng) -> float:
    """The batch engine alone: same scenarios, hold and commands, ended runs restarted."""
    from auvtrack.campaign.batch import BatchSimulation, thread_count
    from auvtrack.envs import TrackingVectorEnv

    env = TrackingVectorEnv(n)
    env.reset(seed=0)
    scenarios, hold = env.scenarios, env.task.hold_steps
    limit = np.array([sc.rudders.limit_deg for sc in scenarios])[:, None]
    bs = BatchSimulation(scenarios, save_every=0, workers=min(thread_count(None), n))
    acts = rng.uniform(-1, 1, (steps, n, 2)) * limit
    t0 = time.perf_counter()
    for a in acts:
        bs.advance(hold, hold_commands_deg=a)
        done = np.flatnonzero(bs.done)
        if done.size:
            bs.reset(done)
    return steps * n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    p.add_argument("--rounds", type=int, default=2,
                   help="kernel and environment timed in turn this many times, best kept")
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args(argv)
    import gymnasium as gym
    from auvtrack.envs import TrackingEnv, TrackingVectorEnv

    rng = np.random.default_rng(0)
    episode = TrackingVectorEnv(1).task.episode_steps
    for n in (1, 8):  # compile and warm the caches
        vector_rate(TrackingVectorEnv(n), 5, rng)
        kernel_rate(n, 5, rng)
    rows = []
    for n in (1, 64, 1024):
        # Vector env and kernel: at least one whole episode, so the restarts are counted.
        steps = max(episode + 1, 20_000 // n) if not args.quick else max(50, 2_000 // n)
        sync_steps = max(2, min(steps, 10_000 // n)) if not args.quick else max(2, 200 // n)
        row = {"N": n, "steps": steps}
        row["load_before"] = load()
        row["kernel"] = row["vector"] = 0.0
        for _ in range(max(1, args.rounds)):
            row["kernel"] = max(row["kernel"], kernel_rate(n, steps, rng))
            row["load_kernel"] = load()
            row["vector"] = max(row["vector"], vector_rate(TrackingVectorEnv(n), steps, rng))
            row["load_vector"] = load()
        sync = gym.vector.SyncVectorEnv([TrackingEnv for _ in range(n)])
        row["sync"] = vector_rate(sync, sync_steps, rng)
        row["load_sync"] = load()
        row["overhead"] = row["kernel"] / row["vector"] - 1.0
        rows.append(row)
        print(f"N = {n:5d}: vector env {row['vector']:10,.0f} steps/s (load {row['load_vector']}), "
              f"SyncVectorEnv {row['sync']:9,.0f} (load {row['load_sync']}), "
              f"speed-up {row['vector'] / row['sync']:6.1f}x; bare kernel {row['kernel']:10,.0f} "
              f"(load {row['load_kernel']}), env layer {100 * row['overhead']:+.1f} %", flush=True)
    print("\n| N | TrackingVectorEnv (steps/s) | SyncVectorEnv | speed-up | bare kernel | env layer | load avg |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['N']} | {r['vector']:,.0f} | {r['sync']:,.0f} | {r['vector'] / r['sync']:.1f}x "
              f"| {r['kernel']:,.0f} | {100 * r['overhead']:+.1f} % | {r['load_before']}-"
              f"{r['load_sync']} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
