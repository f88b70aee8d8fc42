"""Speed of auvtrack's Gymnasium environments (ratios against baselines in the same run).

    python bench/bench_envs.py [--quick]

For N = 1, 64, 1024 environments of the default task (physical-tracking with random starts,
control period 0.05 T, dt = 1e-3, uniform random actions, episodes ending and restarting as
they do): environment steps per second of TrackingVectorEnv, of gymnasium's SyncVectorEnv
over N TrackingEnv, and of the bare batch engine doing the same integration
(BatchSimulation.advance with the same held commands, ended runs restarted in place), so the
environment layer's cost is t_env / t_kernel - 1. The vector environment and the bare engine
run side by side, timed in alternating pieces of a few tens of milliseconds, so a burst of
load on a shared machine weighs on both alike; the load average is printed beside each
figure.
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


def layer_rates(n: int, steps: int, rng, piece: int) -> tuple[float, float]:
    """(bare engine, TrackingVectorEnv) steps per second over ``steps`` steps each, run
    in turn ``piece`` steps at a time. The engine alone: the same scenarios, hold and
    commands, ended runs restarted in place."""
    from auvtrack.engine.batch import BatchSimulation, thread_count
    from auvtrack.envs import TrackingVectorEnv

    env = TrackingVectorEnv(n)
    env.reset(seed=0)
    scenarios, hold = env.scenarios, env.task.hold_steps
    limit = np.array([sc.rudders.limit_deg for sc in scenarios])[:, None]
    bs = BatchSimulation(scenarios, save_every=0, workers=min(thread_count(None), n))
    env_acts = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    acts = rng.uniform(-1, 1, (steps, n, 2)) * limit
    t_kernel = t_env = 0.0
    for start in range(0, steps, piece):
        t0 = time.perf_counter()
        for a in acts[start:start + piece]:
            bs.advance(hold, hold_commands_deg=a)
            done = np.flatnonzero(bs.done)
            if done.size:
                bs.reset(done)
        t1 = time.perf_counter()
        for a in env_acts[start:start + piece]:
            env.step(a)
        t_kernel, t_env = t_kernel + t1 - t0, t_env + time.perf_counter() - t1
    return steps * n / t_kernel, steps * n / t_env


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    p.add_argument("--json", help="also write the figures to this file")
    args = p.parse_args(argv)
    import gymnasium as gym
    from auvtrack.envs import TrackingEnv, TrackingVectorEnv

    rng = np.random.default_rng(0)
    episode = TrackingVectorEnv(1).task.episode_steps
    for n in (1, 8):  # compile and warm the caches
        layer_rates(n, 5, rng, 5)
    rows = []
    for n in (1, 64, 1024):
        # Vector env and kernel: at least one whole episode, so the restarts are counted.
        steps = max(episode + 1, 20_000 // n) if not args.quick else max(50, 2_000 // n)
        sync_steps = max(2, min(steps, 10_000 // n)) if not args.quick else max(2, 200 // n)
        row = {"N": n, "steps": steps}
        row["load_before"] = load()
        row["kernel"], row["vector"] = layer_rates(n, steps, rng, max(5, 2_000 // n))
        row["load_layer"] = load()
        sync = gym.vector.SyncVectorEnv([TrackingEnv for _ in range(n)])
        row["sync"] = vector_rate(sync, sync_steps, rng)
        row["load_sync"] = load()
        row["overhead"] = row["kernel"] / row["vector"] - 1.0
        rows.append(row)
        print(f"N = {n:5d}: vector env {row['vector']:10,.0f} steps/s, bare kernel "
              f"{row['kernel']:10,.0f}, env layer {100 * row['overhead']:+6.1f} % (load "
              f"{row['load_layer']}); SyncVectorEnv {row['sync']:9,.0f} (load "
              f"{row['load_sync']}), speed-up {row['vector'] / row['sync']:6.1f}x", flush=True)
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
