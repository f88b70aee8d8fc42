"""``TrackingEnv``: one auvtrack scenario as a Gymnasium environment."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from auvtrack.core import sim as core
from auvtrack.envs import task as T
from auvtrack.envs.engine import SingleEngine


def observation_space() -> spaces.Box:
    return spaces.Box(T.OBS_LOW.astype(np.float32), T.OBS_HIGH.astype(np.float32),
                      dtype=np.float32)


def action_space() -> spaces.Box:
    return spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)


class EpisodeSeeds:
    """(seed, episode) of each environment: ``reset(seed=s)`` starts episode 0 of seed s,
    ``reset()`` the next episode (a first ``reset()`` draws a seed from the environment's
    ``np_random``). The episode's run index is ``task.episode_run_id(seed, episode)``."""

    def __init__(self, n: int):
        self.seed = [None] * n
        self.episode = [0] * n

    def next(self, i: int, seed: int | None, np_random: np.random.Generator) -> int:
        if seed is not None:
            self.seed[i], self.episode[i] = int(seed), 0
        elif self.seed[i] is None:
            self.seed[i], self.episode[i] = int(np_random.integers(0, 2**63 - 1)), 0
        else:
            self.episode[i] += 1
        return T.episode_run_id(self.seed[i], self.episode[i])


class TrackingEnv(gym.Env):
    """Track the reference of an auvtrack scenario with the two rudders.

    ``scenario``: a built-in name, a scenario file or a :class:`~auvtrack.engine.simulate.Scenario`
    (its rudders need a finite ``limit_deg``); or ``spec``: a campaign spec (shipped name,
    file or :class:`~auvtrack.config.spec.CampaignSpec`) whose ``[uncertain]`` inputs are
    drawn anew at every reset, from the Monte Carlo's own distributions and counter-based
    generator, on its base scenario. Neither: the default task (``DEFAULT_SPEC``, the
    physical-tracking scenario with a random start and ±5 % coefficients).

    One step holds the commands ``action × limit_deg`` (action in [-1, 1]², stern then bow)
    over ``control_period`` T (default: the scenario's ``settings.control_period``, else
    0.05 T), integrated by the engine's RK4 with the scenario's dt. The observation, the
    reward and the episode's end are those of :mod:`auvtrack.envs.task` (tables in the docs'
    Gymnasium tutorial): ``terminated`` when the engine's verdict is diverged, singular
    (cos ψ = 0) or non-finite, ``truncated`` at the scenario's t_final. ``reset(seed=s)`` makes the
    episodes that follow reproducible: episode k of seed s is the same wherever it runs.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scenario=None, spec=None, control_period: float | None = None,
                 reward=None, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = T.load_task(scenario, spec, control_period, reward)
        self.render_mode = render_mode
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._seeds = EpisodeSeeds(1)
        self._engine: SingleEngine | None = None
        self._scenario = self.task.base
        self._limit = np.ones(1)
        self._track: list[tuple[float, ...]] = []

    @property
    def scenario(self):
        """The current episode's scenario (with the draws of a spec)."""
        return self._scenario

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        run_id = self._seeds.next(0, seed, self.np_random)
        self._scenario = self.task.scenarios([run_id])[0]
        self._limit = np.array([self._scenario.rudders.limit_deg])
        if self._engine is None:
            self._engine = SingleEngine(self._scenario, run_id)
        else:
            self._engine.reset(self._scenario, run_id)
        meas, ref, state = self._engine.snapshot()
        obs = T.observe(meas, ref, np.zeros((1, 2)), self._limit)[0]
        self._track = [self._pose(state, ref)] if self.render_mode else []
        return obs, {"t_T": 0.0, "run_id": run_id}

    def step(self, action):
        if self._engine is None:
            raise RuntimeError("call reset() before step()")
        a = T.clip_action(action, 1)
        cmd = a * self._limit[:, None]
        eng = self._engine
        eng.advance(self.task.hold_steps, cmd)
        meas, ref, state = eng.snapshot()
        rudders = state[:, T.X_DS:T.X_DB + 1] if self._rate_limited else cmd
        obs = T.observe(meas, ref, rudders, self._limit)[0]
        reward = -T.step_cost(state, ref, a, self.task.reward, self.task.control_period,
                              self.task.error_bounds)[0]
        status, t = int(eng.status[0]), float(eng.t_T[0])
        done = bool(eng.done[0])
        terminated = done and status != core.STATUS_OK
        truncated = done and status == core.STATUS_OK
        if terminated:
            reward -= (self.task.base.settings.t_final - t) * self.task.failure_rate
        info = {"t_T": t}
        if done:
            info["verdict"] = core.STATUS_NAMES[status]
        if self.render_mode:
            self._track.append(self._pose(state, ref))
        return obs, float(reward), terminated, truncated, info

    @property
    def _rate_limited(self) -> bool:
        return self._scenario.rudders.rate_limit_deg_per_T > 0

    @staticmethod
    def _pose(state, ref) -> tuple[float, ...]:
        return (float(state[0, 0]), float(state[0, T.X_Y]), float(state[0, T.X_PSI]),
                float(ref[0, T.REF_Y]))

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if not self._track:  # as gymnasium's OrderEnforcing wrapper says it
            raise gym.error.ResetNeeded("Cannot call `env.render()` before calling "
                                        "`env.reset()`")
        from auvtrack.plotting.top_down import top_down

        return top_down(self._track, self._scenario, self.task.control_period)
