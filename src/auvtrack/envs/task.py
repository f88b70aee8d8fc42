"""The tracking task behind the environments, in numpy and two small compiled loops (no
gymnasium here).

What the agent sees, what it does and what it is paid, for one run or a stack of runs:
the single and the vector environment both call these functions, on (N, .) arrays with
N = 1 or N = num_envs, so a vector environment's row is the single environment's value to
the last bit (row by row, only +, -, ×, / and clipping act on the numbers; no
transcendental function whose SIMD and scalar versions might differ).

Units are the seed's normalized ones (L, U, T = L/U), angles in rad inside, rudders in deg.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from auvtrack.engine import packing
from auvtrack.engine.batch import stack_inputs
from auvtrack.config.spec import CampaignSpec, load_spec
from auvtrack.core import jit
from auvtrack.core import sim as core
from auvtrack.schema import ConfigError, check
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import KernelInputs, Scenario

DEFAULT_CONTROL_PERIOD = 0.05  # T
OBS_BOUND = 100.0  # every scaled entry is clipped to [-OBS_BOUND, OBS_BOUND]

# (name, quantity, unit, scale): entry = quantity / scale, then clipped. Errors follow the
# seed's Eqs. (26)-(27): y~ = y - y_d, psi~ = psi - psi_d, from the measurement (noise
# included); the feedforward terms are those of the computed-torque servo (Eqs. 5-6).
OBSERVATION = (
    ("error_y", "sway error y - y_d (measured)", "L", 1.0),
    ("error_ydot", "its rate ydot - ydot_d (measured)", "U", 1.0),
    ("error_psi", "heading error psi - psi_d (measured)", "rad", 1.0),
    ("error_psidot", "its rate r - psidot_d (measured)", "rad/T", 1.0),
    ("ydot_d", "reference sway speed", "U", 1.0),
    ("yddot_d", "reference sway acceleration", "U/T", 1.0),
    ("psi_d", "reference heading", "rad", 1.0),
    ("psidot_d", "reference turn rate", "rad/T", 1.0),
    ("psiddot_d", "reference turn acceleration", "rad/T^2", 1.0),
    ("delta_s", "stern rudder position / limit", "1", 1.0),
    ("delta_b", "bow rudder position / limit", "1", 1.0),
)
OBS_NAMES = tuple(o[0] for o in OBSERVATION)
N_OBS = len(OBSERVATION)
_SCALE = np.array([o[3] for o in OBSERVATION])
OBS_LOW = np.array([-OBS_BOUND] * (N_OBS - 2) + [-1.0, -1.0])
OBS_HIGH = -OBS_LOW

# Layouts of the engine's arrays (core.controllers.M*, core.reference, core.sim state).
MEAS_Y, MEAS_PSI, MEAS_R, MEAS_YDOT = 1, 2, 4, 5
REF_Y, REF_YDOT, REF_YDDOT, REF_PSI, REF_PSIDOT, REF_PSIDDOT = range(6)
X_Y, X_PSI, X_DS, X_DB = 1, 2, 5, 6
# observation 0-3 = measurement minus reference, 4-8 = reference
_MEAS_ERR = np.array([MEAS_Y, MEAS_YDOT, MEAS_PSI, MEAS_R])
_REF_ERR = np.array([REF_Y, REF_YDOT, REF_PSI, REF_PSIDOT])
_REF_FF = np.array([REF_YDOT, REF_YDDOT, REF_PSI, REF_PSIDOT, REF_PSIDDOT])


def _data_path(name: str) -> str:
    return str(resources.files("auvtrack") / "data" / "envs" / name)


DEFAULT_SCENARIO = _data_path("physical-tracking.toml")
MAX_EPISODE_COST = 1e300  # the largest cost an episode may reach: rewards stay finite
DEFAULT_SPEC = _data_path("physical-tracking-spec.toml")


@dataclass(frozen=True)
class Reward:
    """r = -Δ · (w_y y~² + w_psi psi~² + w_rudder (a_s² + a_b²)) per step of length Δ (T),
    errors true (not measured) at the end of the step, a the action in [-1, 1]; at a
    termination (diverged, singular, non-finite) a further -(t_final - t)·c_max, c_max the
    cost rate at the divergence bounds with full rudders: ending an episode early never
    pays more than the worst state it could have stayed in."""

    weight_y: float = 1.0        # per L²
    weight_psi: float = 1.0      # per rad²
    weight_rudder: float = 0.01  # per (fraction of the limit)²

    def __post_init__(self):
        for name in ("weight_y", "weight_psi", "weight_rudder"):
            v = getattr(self, name)
            check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0,
                  f"reward {name} must be a finite number >= 0, got {v!r}")

    def failure_rate(self, scenario: Scenario) -> float:
        """c_max (per T): the cost rate at the divergence bounds, both rudders full."""
        s = scenario.settings
        return (self.weight_y * s.max_error_y ** 2
                + self.weight_psi * math.radians(s.max_error_psi_deg) ** 2
                + 2.0 * self.weight_rudder)


def as_reward(reward) -> Reward:
    if reward is None:
        return Reward()
    if isinstance(reward, Reward):
        return reward
    if isinstance(reward, dict):
        unknown = sorted(set(reward) - {f.name for f in dataclasses.fields(Reward)})
        if unknown:
            raise ConfigError(f"reward: unknown key {unknown[0]!r} (allowed: weight_y, "
                              "weight_psi, weight_rudder)")
        try:
            return Reward(**reward)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    raise ConfigError(f"reward must be a Reward or a mapping of weights, got {reward!r}")


@dataclass(frozen=True)
class Task:
    """A validated task: the base scenario (settings fixed for stepping), the randomization
    spec (or None), the control period in steps, the reward."""

    base: Scenario
    spec: CampaignSpec | None
    hold_steps: int
    reward: Reward
    label: str

    @property
    def control_period(self) -> float:
        return self.hold_steps * self.base.settings.dt

    @property
    def episode_steps(self) -> int:
        return self.base.settings.n_steps // self.hold_steps

    @property
    def failure_rate(self) -> float:
        return self.reward.failure_rate(self.base)

    @property
    def error_bounds(self) -> tuple[float, float]:
        """The divergence bounds (L, rad): the costs' errors are clipped to them."""
        s = self.base.settings
        return s.max_error_y, math.radians(s.max_error_psi_deg)

    def draw(self, run_ids) -> dict[str, np.ndarray]:
        """The spec's draws for runs ``run_ids`` (none without a spec). Every draw is
        elementwise in the run index: runs drawn together equal runs drawn one by one."""
        if self.spec is None:
            return {}
        return self.spec.draw(np.asarray(run_ids, dtype=np.int64))

    @functools.cached_property
    def _plan(self) -> packing.Plan | None:
        """The packing plan every run of the spec follows, if there is one: no categorical
        input (one plan), every input in a slot, and a first run packed by the slots
        exactly as by its scenario (``packing.stacked_inputs``'s own probe, made once)."""
        if any(u.categorical for u in self.spec.uncertain):
            return None
        p = packing.plan(self.spec, ())
        if p.slots is None:
            return None
        first = np.zeros(1, np.int64)
        return p if packing.stacked_inputs(self.spec, first, self.draw(first))[1] == 0 else None

    @functools.cached_property
    def _base_inputs(self) -> KernelInputs:
        return stack_inputs([self.base.kernel_inputs(0)])

    def scenario(self, run_id: int, values: dict[str, Any]) -> Scenario:
        """The episode's scenario: the base with run ``run_id``'s drawn ``values``."""
        if self.spec is None:
            return self.base
        sc = self.spec.scenario(int(run_id), values)
        sc = dataclasses.replace(sc, settings=self.base.settings)
        check_limited(sc, f"{self.label}: run {run_id}")
        return sc

    def inputs(self, run_ids, values: dict | None = None) -> KernelInputs:
        """The packed kernel inputs of runs ``run_ids`` (stacked on a leading axis; ``values``:
        ``draw(run_ids)``, drawn here if not given): what ``scenarios(run_ids)`` would pack,
        without a scenario per run; drawn values are refused (ConfigError) as the scenario
        refuses them."""
        run_ids = np.asarray(run_ids, dtype=np.int64)
        if self.spec is None:
            return KernelInputs(**{k: run_ids if k == "run_id" else
                                   np.repeat(a, run_ids.size, axis=0)
                                   for k, a in self._base_inputs._asdict().items()})
        values = self.draw(run_ids) if values is None else values
        packing.validate(self.spec, run_ids, values)
        if self._plan is None:  # packed as packing decides, call by call
            inputs, _ = packing.stacked_inputs(self.spec, run_ids, values)
        else:
            inputs = packing.fill(self._plan, run_ids, values)
        unlimited = np.flatnonzero(~np.isfinite(inputs.act[:, core.ACT_LIMIT]))
        if unlimited.size:  # the scenario's own message
            k = int(unlimited[0])
            self.scenario(int(run_ids[k]), {key: v[k] for key, v in values.items()})
        return inputs

    def scenarios(self, run_ids) -> list[Scenario]:
        values = self.draw(run_ids)
        return [self.scenario(r, {k: v[i] for k, v in values.items()})
                for i, r in enumerate(run_ids)]


class PackedBlock:
    """One refill's episodes: their drawn values, and their stacked kernel inputs kept as
    one (runs, width) array a dtype, the fields side by side, so the rows a reset needs
    are gathered in one operation a dtype (and block), not one a field."""

    def __init__(self, inputs: KernelInputs, values: dict[str, np.ndarray]):
        self.values = values
        self.layout = tuple((a.dtype, a.shape[1:]) for a in inputs)
        dtypes = sorted({a.dtype for a in inputs}, key=str)
        m = inputs.run_id.shape[0]
        widths = [math.prod(a.shape[1:]) for a in inputs]
        self.flat = [np.concatenate([a.reshape(m, w) for a, w in zip(inputs, widths)
                                     if a.dtype == d], axis=1) for d in dtypes]
        self._slices, used = [], [0] * len(dtypes)
        for a, w in zip(inputs, widths):
            d = dtypes.index(a.dtype)
            self._slices.append((d, slice(used[d], used[d] + w), a.shape[1:]))
            used[d] += w

    def unpack(self, flat: list[np.ndarray]) -> KernelInputs:
        """The stacked inputs of rows gathered from each of ``flat`` (views of them)."""
        m = flat[0].shape[0]
        return KernelInputs(*(flat[d][:, cols].reshape((m, *shape))
                              for d, cols, shape in self._slices))


class EpisodeInputs:
    """The kernel inputs of each environment's next episodes, packed ahead.

    When environments run out, the spec's draws of their next episodes are drawn, packed
    (``campaign.packing``: the Monte Carlo's slots, no scenario per run) and checked (the
    scenario's own checks, a finite rudder limit) in one call for all of them, kept as one
    stacked block. A call costs about 1.5 ms and 50 µs a run (measured on a loaded
    machine, mostly the checks): an environment at its episode e gets episodes e to 2e + 1
    (at most ``block``), so calls become rare while no more than about half of what is
    packed goes unused; and a call also packs ahead for every other environment running
    the last episode packed for it (from that episode on), which would need a call of its
    own at its next reset."""

    def __init__(self, task: Task, n: int, block: int = 32):
        self.task, self.block = task, block
        self.start = [None] * n  # (seed, first episode) of each environment's block
        self.size = [0] * n      # episodes packed for it
        self.where: list = [None] * n  # (its PackedBlock, its first row there)
        self.current = np.full(n, -1, np.int64)  # the episode each one runs (-1: none yet)
        self.last = np.full(n, -1, np.int64)     # the last episode packed for it

    def inputs(self, rows, seeds, episodes) -> KernelInputs:
        """The stacked inputs of episode ``episodes[k]`` of seed ``seeds[k]`` for each
        environment ``rows[k]``, in that order."""
        stale = [k for k, (i, s, e) in enumerate(zip(rows, seeds, episodes))
                 if self.start[i] is None or self.start[i][0] != s
                 or not 0 <= e - self.start[i][1] < self.size[i]]
        if stale:
            due = np.flatnonzero((self.current == self.last) & (self.current >= 0))
            due = sorted(set(due.tolist()) - set(rows))
            self._refill([rows[k] for k in stale] + due,
                         [seeds[k] for k in stale] + [self.start[i][0] for i in due],
                         [episodes[k] for k in stale] + self.current[due].tolist())
        self.current[rows] = episodes
        blocks: dict[int, tuple] = {}  # id → (block, positions, its rows)
        for k, (i, e) in enumerate(zip(rows, episodes)):
            block, first = self.where[i]
            entry = blocks.setdefault(id(block), (block, [], []))
            entry[1].append(k)
            entry[2].append(first + e - self.start[i][1])
        parts = [(block, np.array(pos), np.array(at)) for block, pos, at in blocks.values()]
        head = parts[0][0]
        if len(parts) == 1:
            return head.unpack([f[parts[0][2]] for f in head.flat])
        if all(p[0].layout == head.layout for p in parts):  # one gather a block and dtype
            order = np.concatenate([pos for _, pos, _ in parts])
            flat = []
            for d in range(len(head.flat)):
                got = np.concatenate([block.flat[d][at] for block, _, at in parts])
                flat.append(np.empty_like(got))
                flat[-1][order] = got
            return head.unpack(flat)
        fields = []  # blocks padded differently: field by field, zero-padded
        whole = [p[0].unpack(p[0].flat) for p in parts]
        for f in range(len(KernelInputs._fields)):
            arrays = [w[f] for w in whole]
            shape = tuple(max(s) for s in zip(*(a.shape[1:] for a in arrays)))
            out = np.zeros((len(rows), *shape), dtype=arrays[0].dtype)
            for a, (_, pos, at) in zip(arrays, parts):  # as stack_inputs pads
                out[(pos, *(slice(0, m) for m in a.shape[1:]))] = a[at]
            fields.append(out)
        return KernelInputs(*fields)

    def scenario(self, i: int, seed: int | None, episode: int) -> Scenario:
        """The scenario of environment ``i``'s episode (built on request: the same inputs;
        before its first episode, the task's base)."""
        if self.start[i] is None:
            return self.task.base
        block, first = self.where[i]
        j = first + episode - self.start[i][1]
        return self.task.scenario(episode_run_id(seed, episode),
                                  {key: v[j] for key, v in block.values.items()})

    def _refill(self, rows, seeds, episodes) -> None:
        sizes = [min(self.block, e + 2) for e in episodes]
        ids = np.array([episode_run_id(s, e + j) for s, e, m in zip(seeds, episodes, sizes)
                        for j in range(m)], dtype=np.int64)
        values = self.task.draw(ids)
        block = PackedBlock(self.task.inputs(ids, values), values)
        first = 0
        for i, s, e, m in zip(rows, seeds, episodes, sizes):
            self.start[i], self.size[i], self.where[i] = (s, e), m, (block, first)
            self.last[i] = e + m - 1
            first += m


def check_limited(sc: Scenario, label: str) -> None:
    if not math.isfinite(sc.rudders.limit_deg):
        raise ConfigError(
            f"{label}: the rudders have no limit (rudders.limit_deg = inf); an environment's "
            "action is a fraction of the limit: give one (e.g. --set rudders.limit_deg=30)")


def load_task(scenario=None, spec=None, control_period: float | None = None,
              reward=None) -> Task:
    """Resolve the environment's arguments (see :class:`auvtrack.envs.TrackingEnv`)."""
    if scenario is not None and spec is not None:
        raise ConfigError("give scenario or spec, not both (a spec names its base scenario; "
                          "change it there, or with the spec's `set` list)")
    if scenario is None and spec is None:
        spec = DEFAULT_SPEC
    if spec is not None:
        spec = spec if isinstance(spec, CampaignSpec) else load_spec(str(spec))
        base, label = spec.base, spec.label
        if not spec.uncertain:
            spec = None
    else:
        base = scenario if isinstance(scenario, Scenario) else load_scenario(str(scenario))
        label = base.name
    check_limited(base, label)
    if base.estimator is not None:  # the observation would be the true state
        raise ConfigError(f"{label}: [estimator]: the Gymnasium environment observes the true "
                          "state, not the filter's estimate (not supported); remove "
                          "[estimator] and [[sensors]]")
    s = base.settings
    period = control_period
    if period is None:
        period = s.control_period if s.control_period > 0 else DEFAULT_CONTROL_PERIOD
    h = period / s.dt
    if not (math.isfinite(period) and period > 0 and abs(h - round(h)) < 1e-9 * max(1, h)):
        raise ConfigError(f"{label}: control_period = {period!r} T must be a positive whole "
                          f"number of steps dt = {s.dt:g}")
    hold = int(round(h))
    if s.n_steps % hold:
        raise ConfigError(f"{label}: t_final = {s.t_final:g} T is not a whole number of "
                          f"control periods {period:g} T")
    settings = dataclasses.replace(s, control_period=hold * s.dt, save_every=0)
    base = dataclasses.replace(base, settings=settings)
    task = Task(base, spec, hold, as_reward(reward), label)
    # every step's cost is at most c_max·Δ and a termination's penalty at most c_max·t_final:
    # finite, so that no reward overflows (to -inf, or to a cost of 0, the best possible)
    worst = task.failure_rate * s.t_final
    if not (math.isfinite(worst) and worst <= MAX_EPISODE_COST):
        raise ConfigError(f"{label}: the reward weights are too large: an episode could cost "
                          f"{worst:.3g}, more than {MAX_EPISODE_COST:g} (the cost rate at the "
                          "divergence bounds times t_final); scale them down")
    return task


# --- episode seeding ------------------------------------------------------------------
_MASK64 = (1 << 64) - 1


def _mix64(z: int) -> int:
    """splitmix64's finalizer (as core.rng and campaign.distributions), on Python ints."""
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def episode_run_id(seed: int, episode: int) -> int:
    """The run index of episode ``episode`` of an environment seeded ``seed``, in
    [0, 2⁶³): the counter both the spec's draws and the sensor noise are keyed on (so the
    episode is a function of (seed, episode) alone, whichever environment object runs it)."""
    z = _mix64((seed * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & _MASK64)
    return _mix64((z ^ (episode * 0xD1B54A32D192ED03)) & _MASK64) >> 1


# --- observation and reward on stacked arrays ---------------------------------------------
def observe(meas: np.ndarray, ref: np.ndarray, rudders_deg: np.ndarray,
            limit_deg: np.ndarray) -> np.ndarray:
    """(N, N_OBS) float32 observations from the engine's (N, 8) measurements, (N, 6)
    references, (N, 2) applied rudders (deg) and (N,) rudder limits (deg)."""
    obs = np.empty((meas.shape[0], N_OBS), dtype=np.float32)
    _observe_rows(meas, ref, rudders_deg, limit_deg, obs)
    return obs


def step_cost(state: np.ndarray, ref: np.ndarray, action: np.ndarray, reward: Reward,
              period: float, bounds: tuple[float, float]) -> np.ndarray:
    """(N,) Δ · cost of a step: true errors of the (N, 7) plant states against the (N, 6)
    references at the end of the step, each clipped to its divergence bound (``bounds``:
    L, rad), and the (N, 2) actions in [-1, 1]; a non-finite cost (the run has ended,
    the penalty is paid instead) is 0."""
    cost = np.empty(state.shape[0])
    _cost_rows(state, ref, action, float(reward.weight_y), float(reward.weight_psi),
               float(reward.weight_rudder), float(period), float(bounds[0]),
               float(bounds[1]), cost)
    return cost


def clip_action(action, n: int) -> np.ndarray:
    """(n, 2) float64 copy of ``action`` clipped to [-1, 1]: ``np.clip``'s numbers (max,
    then min) without its wrapper's cost on small arrays. The one rule for a non-finite
    action, in both environments: ±inf is a full rudder (clipped to ±1, as any number past
    the limit), NaN is refused (ValueError): it is no command, and no reward can be given
    for it."""
    a = np.array(action, dtype=np.float64).reshape(n, 2)
    a = np.minimum(np.maximum(a, -1.0, out=a), 1.0, out=a)
    if np.isnan(a).any():
        rows = np.flatnonzero(np.isnan(a).any(axis=1)).tolist()
        where = "" if n == 1 else f" of environment{'s' if len(rows) > 1 else ''} {rows}"
        raise ValueError(f"the action{where} holds NaN: an action is two numbers in [-1, 1] "
                         "(stern, bow; ±inf is clipped to ±1)")
    return a


# One compiled pass over the rows each (a few µs a call, where a dozen numpy operations
# cost ~1 µs each at small N); row by row, so a row's numbers do not depend on N.
@jit(inline="always")
def _clip1(v, low, high):
    """``np.clip`` of one number (NaN stays NaN)."""
    if v < low:
        return low
    if v > high:
        return high
    return v


@jit(inline="always")
def _entry(v, j):
    """Observation entry ``j`` from its quantity: scaled, a non-finite value (the run has
    ended) to 0 (NaN) or the bound (±inf), clipped, rounded to float32."""
    v = v / _SCALE[j]
    if np.isnan(v):
        v = 0.0
    return np.float32(_clip1(v, OBS_LOW[j], OBS_HIGH[j]))


@jit
def _observe_rows(meas, ref, rudders_deg, limit_deg, obs):
    for r in range(meas.shape[0]):
        for j in range(4):
            obs[r, j] = _entry(meas[r, _MEAS_ERR[j]] - ref[r, _REF_ERR[j]], j)
        for j in range(5):
            obs[r, 4 + j] = _entry(ref[r, _REF_FF[j]], 4 + j)
        for j in range(2):
            obs[r, 9 + j] = _entry(rudders_deg[r, j] / limit_deg[r], 9 + j)


@jit
def _cost_rows(state, ref, action, weight_y, weight_psi, weight_rudder, period, bound_y,
               bound_psi, cost):
    for r in range(state.shape[0]):
        ey = _clip1(state[r, X_Y] - ref[r, REF_Y], -bound_y, bound_y)
        ep = _clip1(state[r, X_PSI] - ref[r, REF_PSI], -bound_psi, bound_psi)
        a_s, a_b = action[r, 0], action[r, 1]
        c = (weight_y * (ey * ey) + weight_psi * (ep * ep)
             + weight_rudder * (a_s * a_s + a_b * a_b))
        cost[r] = period * c if np.isfinite(c) else 0.0


def describe() -> list[dict[str, Any]]:
    """The observation table (the Gymnasium tutorial, docstrings, tests)."""
    return [{"index": i, "name": n, "quantity": q, "unit": u, "scale": s}
            for i, (n, q, u, s) in enumerate(OBSERVATION)]
