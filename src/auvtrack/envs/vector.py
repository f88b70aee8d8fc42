"""``TrackingVectorEnv``: N tracking environments stepped in one compiled, multi-threaded
call of the batch engine."""
from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from auvtrack.core import sim as core
from auvtrack.envs import task as T
from auvtrack.engine.batch import thread_count
from auvtrack.envs.engine import BatchEngine
from auvtrack.envs.tracking import EpisodeSeeds, TrackingEnv, action_space, observation_space


class TrackingVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`TrackingEnv` (same arguments), stepped together.

    Bit for bit what gymnasium's ``SyncVectorEnv`` over ``num_envs`` single environments
    returns with the same ``autoreset_mode`` (observations, rewards, terminations,
    truncations, infos): ``reset(seed=s)`` seeds environment i with s + i, and every
    episode's draws and noise come from the counter-based generators keyed on (seed,
    episode). ``autoreset_mode``: "NextStep" (default), "SameStep" or "Disabled" (then
    reset ended environments with ``reset(options={"reset_mask": ...})``).
    ``workers``: threads of the batch engine (None: all cores).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int, scenario=None, spec=None,
                 control_period: float | None = None, reward=None,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 workers: int | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.task = T.load_task(scenario, spec, control_period, reward)
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        thread_count(workers)  # checked now, not at the first reset
        self._workers = workers
        self._seeds = EpisodeSeeds(self.num_envs)
        self._episodes = T.EpisodeInputs(self.task, self.num_envs)
        self._engine: BatchEngine | None = None
        self._limit = np.ones(self.num_envs)
        self._rate_limited = np.zeros(self.num_envs, dtype=bool)
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._t_final = self.task.base.settings.t_final
        self._period, self._bounds = self.task.control_period, self.task.error_bounds
        self._failure_rate = self.task.failure_rate

    # --- resets ---------------------------------------------------------------------
    def _start(self, rows: np.ndarray, seeds) -> dict[str, Any]:
        """New episodes in ``rows`` (``seeds``: a seed or None per row); their reset infos."""
        rng = self.np_random
        rows = [int(i) for i in rows]
        run_ids = np.array([self._seeds.next(i, s, rng) for i, s in zip(rows, seeds)],
                           dtype=np.int64)
        inputs = self._episodes.inputs(rows, [self._seeds.seed[i] for i in rows],
                                       [self._seeds.episode[i] for i in rows])
        self._limit[rows] = inputs.act[:, core.ACT_LIMIT]
        self._rate_limited[rows] = inputs.act[:, core.ACT_RATE] > 0
        if self._engine is None:
            self._engine = BatchEngine(self.task.base, self.num_envs, self._workers)
        self._engine.reset(rows, inputs)
        self._ended[rows] = False
        return {"t_T": 0.0, "run_id": run_ids}

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"reset(seed=...) needs {n} seeds, got {len(seeds)}")
        for s in seeds:  # each as the single environment's reset(seed=s) takes it
            if s is not None and (not isinstance(s, (int, np.integer)) or s < 0):
                raise gymnasium.error.Error(f"Seed must be a python integer >= 0, actual "
                                            f"value: {s!r}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            rows = np.arange(n)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},) "
                                 "with at least one True")
            rows = np.flatnonzero(mask)
        if self._engine is None and rows.size < n:
            raise ValueError("the first reset must reset every environment")
        reset_info = self._start(rows, [seeds[i] for i in rows])
        meas, ref, _ = self._engine.snapshot()
        obs = T.observe(meas, ref, np.zeros((n, 2)), self._limit)
        if mask is not None:
            obs = np.where(mask[:, None], obs, self._last_obs)
        self._last_obs = obs
        infos: dict[str, Any] = {}
        self._merge(infos, rows, reset_info)
        return obs.copy(), infos

    # --- steps ----------------------------------------------------------------------
    def step(self, actions):
        if self._engine is None:
            raise RuntimeError("call reset() before step()")
        n = self.num_envs
        a = T.clip_action(actions, n)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise ValueError("autoreset is disabled and environments "
                             f"{np.flatnonzero(self._ended).tolist()} have ended: reset them "
                             "with reset(options={'reset_mask': ...}) first")
        restart = np.flatnonzero(self._ended) if mode == AutoresetMode.NEXT_STEP else None
        cmd = a * self._limit[:, None]
        eng = self._engine
        eng.advance(self.task.hold_steps, cmd)  # ended runs do not move
        infos: dict[str, Any] = {}
        if restart is not None and restart.size:
            # next-step autoreset: these ended on the previous step and start again now
            # (their action is ignored; reward 0, not done: the engine's fresh run says so)
            self._merge(infos, restart, self._start(restart, [None] * restart.size))
            cmd[restart] = 0.0
        meas, ref, state = eng.snapshot()
        rudders = (np.where(self._rate_limited[:, None], state[:, T.X_DS:T.X_DB + 1], cmd)
                   if self._rate_limited.any() else cmd)
        obs = T.observe(meas, ref, rudders, self._limit)
        rewards = -T.step_cost(state, ref, a, self.task.reward, self._period, self._bounds)
        status, done, t = eng.status, eng.done, eng.t_T
        ok = status == core.STATUS_OK
        terminated = done & ~ok
        truncated = done & ok
        if terminated.any():  # (elsewhere, r - 0 is r: only these rows change)
            rewards[terminated] -= ((self._t_final - t) * self._failure_rate)[terminated]
        if restart is not None and restart.size:
            rewards[restart] = 0.0
        infos["t_T"], infos["_t_T"] = t, np.ones(n, dtype=bool)
        ended = np.flatnonzero(done)
        if ended.size:
            verdicts = np.full(n, None, dtype=object)
            verdicts[ended] = [core.STATUS_NAMES[s] for s in status[ended]]
            mask = np.zeros(n, dtype=bool)
            mask[ended] = True
            if mode == AutoresetMode.SAME_STEP:
                self._same_step_reset(infos, ended, obs, t, verdicts, mask)
            else:
                infos["verdict"], infos["_verdict"] = verdicts, mask
        self._ended = (terminated | truncated) if mode != AutoresetMode.SAME_STEP \
            else np.zeros(n, dtype=bool)
        self._last_obs = obs
        return obs.copy(), rewards, terminated, truncated, infos

    def _same_step_reset(self, infos, ended, obs, t, verdicts, mask):
        """SameStep autoreset: the final observation and info go to ``final_obs`` /
        ``final_info``, the environments start again at once."""
        n = self.num_envs
        final_obs = np.full(n, None, dtype=object)
        for i in ended:
            final_obs[i] = obs[i].copy()
        infos["final_obs"], infos["_final_obs"] = final_obs, mask.copy()
        t_final = np.zeros(n)
        t_final[ended] = t[ended]
        infos["final_info"] = {"t_T": t_final, "_t_T": mask.copy(),
                               "verdict": verdicts, "_verdict": mask.copy()}
        infos["_final_info"] = mask.copy()
        reset_info = self._start(ended, [None] * ended.size)
        meas, ref, _ = self._engine.snapshot()
        obs[ended] = T.observe(meas[ended], ref[ended], np.zeros((ended.size, 2)),
                               self._limit[ended])
        self._merge(infos, ended, reset_info)

    def _merge(self, infos: dict, rows: np.ndarray, reset_info: dict) -> None:
        """Reset infos of ``rows`` into the vector infos, as SyncVectorEnv's ``_add_info``."""
        n = self.num_envs
        t = infos.setdefault("t_T", np.zeros(n))
        t_mask = infos.setdefault("_t_T", np.zeros(n, dtype=bool))
        t[rows] = reset_info["t_T"]
        t_mask[rows] = True
        ids = infos.setdefault("run_id", np.zeros(n, dtype=np.int64))
        ids_mask = infos.setdefault("_run_id", np.zeros(n, dtype=bool))
        ids[rows] = reset_info["run_id"]
        ids_mask[rows] = True

    @property
    def scenarios(self) -> list:
        """Each environment's current episode scenario (built on request)."""
        return [self._episodes.scenario(i, self._seeds.seed[i], self._seeds.episode[i])
                for i in range(self.num_envs)]

    def close_extras(self, **kwargs):
        self._engine = None


TrackingVectorEnv.__doc__ += f"\n    Observation, action and reward: see :class:`{TrackingEnv.__name__}`.\n"
