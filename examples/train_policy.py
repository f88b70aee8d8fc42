"""Train a linear-feedback rudder policy on auvtrack's vector environment, then fly it.

The task is the seed's §4.1 reference [y_d, psi_d] = [2 sin t, cos 2t] with the 30 deg
rudder limit of §4.4 (the seed's vehicle, control period 0.05 T, 20 T), starting from a
random sway offset and heading around the seed's x0 = [0, 30 deg]. With the limit active the
seed's laws leave the trajectory in the transient; the policy here is

    a = clip(K obs[:9] + k0, -1, 1),   rudders = a x 30 deg,

20 numbers (K: 2 x 9 on the errors, their rates and the reference's terms of the
observation of ``auvtrack.envs``, k0: 2; the rudder positions are left out, so the same law
runs as a plain-Python law of ``auvtrack run``: ``examples/learned_policy.py``), found by augmented
random search (Mania et al. 2018, "ARS V1-t") in plain numpy: each iteration perturbs the
parameters along ``directions`` random directions, flies both signs on the same
``episodes`` seeds (common random numbers) in one TrackingVectorEnv, and steps along the
best directions' return differences.

    python examples/train_policy.py --workers 1 --out policy/   # trained in 85 s at a load of 13
    python examples/train_policy.py --iterations 5 --out /tmp/p

It writes policy.json (the gains) and evaluation.json: the learned policy's mean return over
32 evaluation episodes in the environment beside the zero policy's; the learned law
(``learned_policy.LearnedPolicy`` on policy.json) flown through auvtrack's plain-Python law
path (``auvtrack.engine.python_loop.simulate_python``) beside the seed's three compiled laws on the
same 32 scenarios, each scored with the environment's reward; and ``auvtrack run
--python-law examples/learned_policy.py:LearnedPolicy`` from the seed's x0 beside
``auvtrack run`` of the seed's three laws with the same settings.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from auvtrack.envs import TrackingVectorEnv
from auvtrack.envs.task import OBS_NAMES

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from learned_policy import LearnedPolicy  # noqa: E402  (examples/learned_policy.py)

N_FEATURES = 9  # obs[:9]: errors, rates, reference terms (not the rudder positions)

# The §4.1 task: seed-ct's reference and vehicle, 30 deg rudders, the env's control period.
# The divergence bounds (5 L, 90 deg) set the task's region and its termination penalty.
SPEC = {
    "name": "seed-4.1-limited",
    "description": "seed §4.1 reference, 30 deg rudders, random start around x0 = [0, 30 deg]",
    "scenario": "seed-ct",
    "set": ["rudders.limit_deg=30", "settings.t_final=20", "settings.control_period=0.05",
            "settings.max_error_y=5", "settings.max_error_psi_deg=90"],
    "seed": 0,
    "uncertain": {
        "initial": {"y": {"dist": "uniform", "low": -0.2, "high": 0.2},
                    "psi_deg": {"dist": "uniform", "low": 20.0, "high": 40.0}},
    },
}
TRAIN_SEED = 1_000      # training episodes use seeds TRAIN_SEED + ...
EVAL_SEED = 9_000_000   # evaluation episodes: EVAL_SEED + 0 .. 31, never trained on
EVAL_EPISODES = 32


def spec():
    from auvtrack.config.spec import from_data

    return from_data(json.loads(json.dumps(SPEC)), "train_policy.SPEC")


def actions(params: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """(N, 2) actions of N linear policies ``params`` (N, 2, N_FEATURES + 1) on (N, 11) observations."""
    a = np.einsum("nij,nj->ni", params[:, :, :N_FEATURES], obs[:, :N_FEATURES])
    return np.clip(a + params[:, :, N_FEATURES], -1.0, 1.0)


def returns(env: TrackingVectorEnv, params: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """The return of one episode per environment: env i flies ``params[i]`` from
    ``reset(seed=seeds[i])`` to its first termination or truncation."""
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    total = np.zeros(env.num_envs)
    running = np.ones(env.num_envs, dtype=bool)
    while running.any():
        obs, r, term, trunc, _ = env.step(actions(params, obs))
        total += np.where(running, r, 0.0)
        running &= ~(term | trunc)
    return total


class Search:
    """Augmented random search (V1-t) over linear policies, on one vector environment of
    2 · directions · episodes copies of the task."""

    def __init__(self, directions: int = 8, episodes: int = 1, top: int | None = None,
                 step_size: float = 0.05, noise: float = 0.03, seed: int = 0,
                 workers: int | None = None):
        self.directions, self.episodes = directions, episodes
        self.top = top or max(1, directions // 2)
        self.step_size, self.noise = step_size, noise
        self.rng = np.random.default_rng(seed)
        self.env = TrackingVectorEnv(2 * directions * episodes, spec=spec(), workers=workers)
        self.theta = np.zeros((2, N_FEATURES + 1))
        self.iteration = 0

    def step(self) -> float:
        """One iteration; returns the mean return of the perturbed policies."""
        d, e = self.directions, self.episodes
        delta = self.rng.standard_normal((d, 2, N_FEATURES + 1))
        signs = np.repeat(np.array([1.0, -1.0]), d)
        params = self.theta + self.noise * signs[:, None, None] * np.tile(delta, (2, 1, 1))
        params = np.repeat(params, e, axis=0)           # (2 d e, 2, N_FEATURES + 1)
        base = TRAIN_SEED + self.iteration * e
        seeds = np.tile(base + np.arange(e), 2 * d)     # the same episodes for every policy
        r = returns(self.env, params, seeds).reshape(2, d, e).mean(axis=2)
        r_plus, r_minus = r
        best = np.argsort(-np.maximum(r_plus, r_minus))[:self.top]
        sigma = np.std(np.concatenate([r_plus[best], r_minus[best]])) or 1.0
        grad = np.tensordot(r_plus[best] - r_minus[best], delta[best], axes=1)
        self.theta = self.theta + self.step_size / (self.top * sigma) * grad
        self.iteration += 1
        return float(r.mean())

    def close(self):
        self.env.close()


def evaluate(theta: np.ndarray, episodes: int = EVAL_EPISODES, workers=None) -> np.ndarray:
    """Returns of policy ``theta`` on the evaluation episodes (seeds EVAL_SEED + i)."""
    env = TrackingVectorEnv(episodes, spec=spec(), workers=workers)
    try:
        params = np.broadcast_to(theta, (episodes, 2, N_FEATURES + 1)).copy()
        return returns(env, params, EVAL_SEED + np.arange(episodes))
    finally:
        env.close()


def evaluation_scenarios(episodes: int = EVAL_EPISODES) -> list:
    """The scenarios of the evaluation episodes (episode 0 of seeds EVAL_SEED + i)."""
    from auvtrack.envs.task import episode_run_id, load_task

    task = load_task(spec=spec())
    return task, task.scenarios([episode_run_id(EVAL_SEED + i, 0) for i in range(episodes)])


def score(result, task) -> float:
    """A run's return under the environment's reward: errors at the end of each control
    period, the held command as a fraction of the limit, the termination penalty."""
    tab, w = result.table(), task.reward
    y_max, psi_max = task.error_bounds
    lim = result.scenario.rudders.limit_deg
    ey = np.clip(tab["error_y_L"][1:], -y_max, y_max)
    ep = np.clip(np.radians(tab["error_psi_deg"][1:]), -psi_max, psi_max)
    a_s = np.clip(tab["delta_s_cmd_deg"][:-1] / lim, -1, 1)
    a_b = np.clip(tab["delta_b_cmd_deg"][:-1] / lim, -1, 1)
    r = -task.control_period * np.sum(w.weight_y * ey ** 2 + w.weight_psi * ep ** 2
                                      + w.weight_rudder * (a_s ** 2 + a_b ** 2))
    if result.verdict != "stable":
        r -= (result.scenario.settings.t_final - result.metrics["t_end_T"]) * task.failure_rate
    return float(r)


def run_with_cli(out: Path) -> dict:
    """``auvtrack run`` on the §4.1 task from the seed's x0 = [0, 30 deg]: the learned law
    through the plain-Python law path (``--python-law examples/learned_policy.py:
    LearnedPolicy``, reading ``out/policy.json``) and the seed's three compiled laws, with
    the same settings. Each run's record (``auvtrack run --json``) and how it was made."""
    import subprocess

    law = f"{HERE / 'learned_policy.py'}:LearnedPolicy"
    env = {**os.environ, "AUVTRACK_POLICY": str(out / "policy.json")}
    sets = [a for s in SPEC["set"] for a in ("--set", s)]
    records = {}
    for name, source, extra in (("learned linear policy", "seed-ct", ["--python-law", law]),
                                ("seed-ct law", "seed-ct", []),
                                ("seed-adaptive law", "seed-adaptive", []),
                                ("seed-sliding law", "seed-sliding", [])):
        cmd = [sys.executable, "-m", "auvtrack", "run", "--scenario", source, "--json",
               *sets, *extra]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd[1:])}: {done.stderr.strip()}")
        records[name] = json.loads(done.stdout)
        records[name]["made_with"] = " ".join(["auvtrack", *cmd[3:]])
    return records


def compare(theta: np.ndarray, episodes: int = EVAL_EPISODES) -> dict:
    """The learned law (plain-Python path, ``simulate_python``) and the seed's three laws
    (compiled, ``simulate_batch``) on the evaluation episodes' scenarios: mean return under
    the environment's reward, stable runs, mean RMS errors."""
    import dataclasses

    from auvtrack.engine.batch import simulate_batch
    from auvtrack.engine.python_loop import simulate_python
    from auvtrack.config.scenarios import load_scenario

    task, scenarios = evaluation_scenarios(episodes)
    saving = dataclasses.replace(task.base.settings, save_every=task.hold_steps)
    scenarios = [dataclasses.replace(sc, settings=saving) for sc in scenarios]
    law = LearnedPolicy(theta[:, :N_FEATURES], theta[:, N_FEATURES])
    results = {"learned linear policy": [simulate_python(sc, law) for sc in scenarios]}
    for name in ("seed-ct", "seed-adaptive", "seed-sliding"):
        with warnings.catch_warnings():  # the seed's adaptive gains: its SPR warning, known
            warnings.simplefilter("ignore")
            ctl = load_scenario(name).controller
        batch = simulate_batch([dataclasses.replace(sc, controller=ctl) for sc in scenarios],
                               save_every=task.hold_steps)
        results[f"{name} law"] = [batch.result(i) for i in range(len(scenarios))]
    out = {}
    for name, runs in results.items():
        stable = [r for r in runs if r.stable]
        out[name] = {
            "mean_return": float(np.mean([score(r, task) for r in runs])),
            "stable_runs": len(stable),
            "mean_rms_error_y_L_of_stable": (float(np.mean([r.metrics["rms_error_y_L"]
                                                            for r in stable]))
                                             if stable else None),
            "mean_rms_error_psi_deg_of_stable": (float(np.mean(
                [r.metrics["rms_error_psi_deg"] for r in stable])) if stable else None)}
    return out


def train(iterations: int, log=None, **kwargs) -> tuple[np.ndarray, list[float]]:
    search = Search(**kwargs)
    history = []
    try:
        for k in range(iterations):
            history.append(search.step())
            if log:
                log(f"iteration {k + 1}/{iterations}: mean return of the perturbed policies "
                    f"{history[-1]:.2f}")
    finally:
        search.close()
    return search.theta, history


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=60)
    p.add_argument("--directions", type=int, default=8)
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    p.add_argument("--out", type=Path, default=Path("policy"))
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    theta, history = train(args.iterations, log=print, directions=args.directions,
                           episodes=args.episodes, seed=args.seed, workers=args.workers)
    print(f"trained in {time.perf_counter() - t0:.1f} s")
    learned = evaluate(theta, workers=args.workers)
    zero = evaluate(np.zeros_like(theta), workers=args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    policy = {"observation": list(OBS_NAMES[:N_FEATURES]),
              "gain": theta[:, :N_FEATURES].tolist(), "bias": theta[:, N_FEATURES].tolist(),
              "rudder_limit_deg": 30.0, "control_period_T": 0.05, "task": SPEC,
              "history": history}
    (args.out / "policy.json").write_text(json.dumps(policy, indent=1))
    laws = compare(theta)
    report = {"episodes": EVAL_EPISODES,
              "environment": {"learned linear policy": float(learned.mean()),
                              "zero policy": float(zero.mean())},
              "laws": laws}
    report["auvtrack_run"] = run_with_cli(args.out)
    (args.out / "evaluation.json").write_text(json.dumps(report, indent=1))
    print(f"mean return over {EVAL_EPISODES} evaluation episodes (30 deg rudders): learned "
          f"policy {learned.mean():.2f} in the environment, zero policy {zero.mean():.2f}")
    print(f"{'law':24s} {'mean return':>12s} {'stable':>7s} {'rms y~ [L]':>11s} "
          f"{'rms psi~ [deg]':>15s}   (runs of the plant with each law)")
    for name, m in laws.items():
        fmt = lambda v, f: format(v, f) if v is not None else "-"  # noqa: E731
        print(f"{name:24s} {m['mean_return']:12.2f} {m['stable_runs']:4d}/{EVAL_EPISODES} "
              f"{fmt(m['mean_rms_error_y_L_of_stable'], '11.4f')} "
              f"{fmt(m['mean_rms_error_psi_deg_of_stable'], '15.3f')}")
    print("auvtrack run, the seed's x0 = [0, 30 deg], 30 deg rudders:")
    for name, m in report["auvtrack_run"].items():
        fmt = lambda v, f: format(v, f) if v is not None else "-"  # noqa: E731
        print(f"  {name:24s} {m['verdict']:10s} rms y~ {fmt(m['rms_error_y_L'], '.4f')} L, "
              f"rms psi~ {fmt(m['rms_error_psi_deg'], '.3f')} deg, until t = "
              f"{m['t_end_T']:g} T")
    return 0


if __name__ == "__main__":
    sys.exit(main())
