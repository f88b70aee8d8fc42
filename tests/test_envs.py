"""The Gymnasium environments: definitions checked against independent computations
(the seed's plant under DOP853, the reference's own evaluation), gymnasium's checker,
bit-identity of the vector env with SyncVectorEnv, and a short policy search that learns."""
import importlib.util
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import auvtrack.envs as E  # noqa: E402
import twins  # noqa: E402
from auvtrack.schema import ConfigError  # noqa: E402
from auvtrack.envs import task as T  # noqa: E402
from gymnasium.utils.env_checker import check_env, data_equivalence  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable

# A noise-free task where the zero action survives to t_final: the seed's vehicle heading
# straight at 30 deg drifts 0.5 L/T, within the 50 L bound for the 4 T horizon.
CALM = ["rudders.limit_deg=30", "settings.t_final=4", "settings.max_error_y=50",
        "settings.max_error_psi_deg=360"]


def calm(*extra):
    from auvtrack.config.scenarios import load_scenario

    return load_scenario("seed-ct", CALM + list(extra))


def test_registered_on_import_and_made_without_it():
    assert E.ENV_ID in gym.registry
    env = gym.make(E.ENV_ID)
    assert isinstance(env.unwrapped, E.TrackingEnv)
    vec = gym.make_vec(E.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(vec, E.TrackingVectorEnv) and vec.reset(seed=0)[0].shape == (2, 11)
    code = ("import gymnasium as g, numpy as np; e = g.make('auvtrack.envs:auvtrack/Tracking-v0');"
            "o, _ = e.reset(seed=3); print(type(e.unwrapped).__name__, o.shape, o.dtype)")
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["TrackingEnv", "(11,)", "float32"]


def test_missing_gymnasium_is_one_line():
    code = "import sys; sys.modules['gymnasium'] = None; import auvtrack.envs"
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last == ("ImportError: auvtrack.envs needs gymnasium >= 1.0: "
                    "pip install 'auvtrack[envs]'")


def test_check_env_passes_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(E.ENV_ID, render_mode="rgb_array").unwrapped)


@pytest.mark.parametrize("kwargs, message", [
    ({"scenario": "seed-ct"}, "the rudders have no limit (rudders.limit_deg = inf)"),
    ({"scenario": "seed-ct", "spec": "montecarlo-adaptive"}, "give scenario or spec, not both"),
    ({"control_period": 0.0125}, "control_period = 0.0125 T must be a positive whole number"),
    ({"control_period": 0.3}, "t_final = 25 T is not a whole number of control periods 0.3 T"),
    ({"reward": {"weight_x": 1}}, "reward: unknown key 'weight_x'"),
    ({"reward": {"weight_y": -1.0}}, "reward weight_y must be a finite number >= 0"),
])
def test_bad_arguments_are_one_clear_line(kwargs, message):
    with pytest.raises(ConfigError) as e:
        E.TrackingEnv(**kwargs)
    assert message in str(e.value) and "\n" not in str(e.value)


def _dop853_track(sc, commands_deg, period, steps_per_period):
    """The seed's plant (twins.plant: Eqs. 19-25, numpy.linalg.solve) under DOP853 with the
    rudders held at each period's (saturated) command."""
    from scipy.integrate import solve_ivp

    c = sc.vehicle.coefficients
    values = {n: getattr(c, n) for n in c.__dataclass_fields__}
    z = sc.initial.as_array()
    lim = sc.rudders.limit_deg
    out = []
    for k, (s, b) in enumerate(commands_deg):
        s, b = np.clip([s, b], -lim, lim)
        sol = solve_ivp(lambda t, x: twins.plant(values, 0.0, x, s, b)[0],
                        (k * period, (k + 1) * period), z, method="DOP853", rtol=1e-11,
                        atol=1e-12)
        z = sol.y[:, -1]
        out.append(z.copy())
    return np.array(out)


def test_observation_and_dynamics_match_the_seed_plant_under_dop853():
    sc = calm()
    env = E.TrackingEnv(sc, control_period=0.05)
    obs, info = env.reset(seed=0)
    ref0 = sc.reference.evaluate(0.0)[0]
    x0 = sc.initial.as_array()
    ydot0 = math.sin(x0[2])
    assert obs[0] == pytest.approx(x0[1] - ref0[0], abs=1e-6)
    assert obs[1] == pytest.approx(ydot0 - ref0[1], abs=1e-6)
    assert obs[2] == pytest.approx(x0[2] - ref0[3], abs=1e-6)
    rng = np.random.default_rng(7)
    acts = rng.uniform(-0.1, 0.1, (40, 2))
    acts[5] = (1.3, 1.25)  # beyond ±1: clipped to the limit
    states = _dop853_track(sc, acts * 30.0, 0.05, 50)
    for k, a in enumerate(acts):
        obs, r, term, trunc, info = env.step(a.astype(np.float32))
        t = (k + 1) * 0.05
        assert info["t_T"] == pytest.approx(t, abs=1e-12)
        ref = sc.reference.evaluate(t)[0]
        x = states[k]
        ydot = math.sin(x[2]) + x[3] * math.cos(x[2])
        expect = [x[1] - ref[0], ydot - ref[1], x[2] - ref[3], x[4] - ref[4], ref[1], ref[2],
                  ref[3], ref[4], ref[5], *np.clip(a, -1, 1)]
        np.testing.assert_allclose(obs, expect, rtol=1e-6, atol=2e-6)
        # reward: -Δ (w_y y~² + w_psi psi~² + w_rudder |a|²) with the default weights
        cost = (x[1] - ref[0]) ** 2 + (x[2] - ref[3]) ** 2 + 0.01 * np.sum(np.clip(a, -1, 1) ** 2)
        assert r == pytest.approx(-0.05 * cost, rel=1e-7)
        assert not (term or trunc)


def test_truncated_exactly_at_t_final():
    env = E.TrackingEnv(calm(), control_period=0.1)
    env.reset(seed=1)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(40)]
    assert flags[:-1] == [(False, False)] * 39 and flags[-1] == (False, True)
    assert env.step(np.zeros(2))[4]["verdict"] == "stable"


def test_divergence_terminates_with_the_documented_penalty():
    env = E.TrackingEnv(E.DEFAULT_SCENARIO)  # no randomization
    env.reset(seed=0)
    c_max = 1.0 * 5.0 ** 2 + 1.0 * (math.pi / 2) ** 2 + 2 * 0.01
    for k in range(500):
        obs, r, term, trunc, info = env.step(np.zeros(2))
        if term or trunc:
            break
    assert term and not trunc and info["verdict"] == "diverged"
    t = info["t_T"]
    assert 5.0 <= abs(obs[0]) < 5.01  # the sway bound, crossed within the step
    ey, ep = np.clip(obs[0], -5, 5), obs[2]
    assert r == pytest.approx(-0.05 * (ey ** 2 + ep ** 2) - (25.0 - t) * c_max, rel=1e-5)


def test_singular_heading_terminates():
    env = E.TrackingEnv(calm("settings.t_final=20"))
    env.reset(seed=0)
    for _ in range(400):  # full opposite rudders: the vehicle turns through psi = 90 deg
        obs, r, term, trunc, info = env.step(np.array([1.0, -1.0]))
        if term or trunc:
            break
    assert term and info["verdict"] == "singular"
    assert r < -(20.0 - info["t_T"]) * (50.0 ** 2)  # the penalty at the 50 L, 360 deg bounds


def test_seed_makes_episodes_reproducible_and_draws_from_the_spec():
    a, b = E.TrackingEnv(), E.TrackingEnv()
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (30, 2))
    runs = []
    for env in (a, b, a):
        o, info = env.reset(seed=11)
        runs.append([o] + [env.step(x)[0] for x in acts])
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])
    o2, info2 = a.reset()  # the next episode of seed 11: another draw
    assert info2["run_id"] == T.episode_run_id(11, 1) != info["run_id"]
    assert not np.array_equal(o2, runs[0][0])
    # the episode's scenario is the campaign spec's run `run_id`, Monte Carlo draws included
    spec = a.task.spec
    values = {k: v[0] for k, v in spec.draw(np.array([info2["run_id"]])).items()}
    assert a.scenario.initial == spec.scenario(info2["run_id"], values).initial
    assert -0.2 <= a.scenario.initial.y <= 0.2 and 20 <= a.scenario.initial.psi_deg <= 40


NOISY_SPEC = {
    "scenario": "seed-ct", "seed": 4,
    "set": ["rudders.limit_deg=30", "settings.t_final=3", "settings.max_error_y=1",
            "noise.y=0.01", "noise.psi_deg=0.5", "rudders.rate_limit_deg_per_T=200"],
    "uncertain": {"initial": {"y": {"dist": "normal", "mean": 0.0, "std": 0.5}},
                  "u": {"dist": "loguniform", "low": 0.8, "high": 1.25}},
}


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_vector_env_is_bit_identical_to_sync_vector_env(mode):
    from auvtrack.config.spec import from_data

    spec = from_data(NOISY_SPEC, "noisy")
    n = 5
    sync = gym.vector.SyncVectorEnv([lambda: E.TrackingEnv(spec=spec) for _ in range(n)],
                                    autoreset_mode=mode)
    vec = E.TrackingVectorEnv(n, spec=spec, autoreset_mode=mode)
    vec._episodes.block = 2  # the inputs of every other episode come from a refill
    assert vec.metadata["autoreset_mode"] == gym.vector.AutoresetMode(mode)
    first = sync.reset(seed=100), vec.reset(seed=100)
    assert data_equivalence(*first, exact=True)
    rng = np.random.default_rng(3)
    ends = 0
    for k in range(130):
        act = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        one, two = sync.step(act), vec.step(act)
        for x, y in zip(one, two):
            assert data_equivalence(x, y, exact=True), (k, x, y)
        done = one[2] | one[3]
        ends += done.sum()
        if mode == "Disabled" and done.any():
            opts = {"reset_mask": done}
            assert data_equivalence(sync.reset(options=dict(opts)),
                                    vec.reset(options=dict(opts)), exact=True)
    assert ends >= 5  # terminations (1 L bound) and truncations (3 T) both happened


def test_render_is_a_top_down_image():
    env = E.TrackingEnv(render_mode="rgb_array")
    env.reset(seed=2)
    for _ in range(20):
        env.step(np.array([0.3, -0.2]))
    img = env.render()
    assert img.shape == (360, 640, 3) and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20  # lines and the hull, not blank
    assert E.TrackingEnv().render() is None


def _example():
    spec = importlib.util.spec_from_file_location("train_policy",
                                                  ROOT / "examples" / "train_policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_policy_search_improves_on_the_zero_policy():
    import dataclasses

    from auvtrack.engine.python_loop import simulate_python

    tp = _example()
    # one thread: 16 small runs gain nothing from two, and lose much on a busy machine
    theta, history = tp.train(10, directions=8, episodes=1, seed=0, workers=1)
    learned = tp.evaluate(theta, workers=1)
    zero = tp.evaluate(np.zeros_like(theta), workers=1)
    # Measured with this seed: zero policy -398.8, after these 10 iterations -39.8 (an
    # improvement of 359). The margin, 150, leaves room for a different but still working
    # search path (e.g. another machine's last bits) and is far above what chance gives:
    # the zero policy's returns over the 32 episodes have a standard error of the mean ~6.
    assert learned.mean() > zero.mean() + 150.0
    # The same policy as a plain-Python law (examples/learned_policy.py, what `auvtrack run
    # --python-law` flies), scored with the environment's reward: the environment's returns
    # (the environment rounds its observation to float32, the law does not: 1e-8 measured).
    task, scenarios = tp.evaluation_scenarios(4)
    saving = dataclasses.replace(task.base.settings, save_every=task.hold_steps)
    law = tp.LearnedPolicy(theta[:, :tp.N_FEATURES], theta[:, tp.N_FEATURES])
    flown = [tp.score(simulate_python(dataclasses.replace(sc, settings=saving), law), task)
             for sc in scenarios]
    np.testing.assert_allclose(flown, learned[:4], rtol=1e-6)


def test_learned_policy_reads_the_trained_gains(tmp_path, monkeypatch):
    spec = importlib.util.spec_from_file_location("learned_policy",
                                                  ROOT / "examples" / "learned_policy.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    gain = np.arange(18.0).reshape(2, 9) / 100
    (tmp_path / "policy.json").write_text('{"gain": %s, "bias": [0.25, -0.5]}' % gain.tolist())
    monkeypatch.setenv("AUVTRACK_POLICY", str(tmp_path / "policy.json"))
    law = mod.LearnedPolicy()  # the zero-argument factory `auvtrack run --python-law` calls
    assert np.array_equal(law.gain, gain) and np.array_equal(law.bias, [0.25, -0.5])
    monkeypatch.setenv("AUVTRACK_POLICY", str(tmp_path / "missing.json"))
    with pytest.raises(ValueError, match="missing.json.*train_policy.py"):
        mod.LearnedPolicy()


def test_readme_documents_the_observation_as_defined():
    readme = (ROOT / "docs" / "tutorials" / "gymnasium.md").read_text()
    for i, name, quantity, unit, scale in (d.values() for d in T.describe()):
        row = next((ln for ln in readme.splitlines() if ln.startswith(f"| {i} | `{name}` |")),
                   None)
        assert row is not None, name
        assert row.rstrip().endswith(f"| {unit.replace('^2', '²')} | {scale:g} |"), row
    assert E.TrackingEnv().observation_space.shape == (len(T.OBSERVATION),)


def test_readme_documents_the_action_and_reward_as_defined():
    readme = (ROOT / "docs" / "tutorials" / "gymnasium.md").read_text()
    env, w = E.TrackingEnv(), T.Reward()
    a = env.action_space
    assert (a.shape, a.dtype, a.low.tolist(), a.high.tolist()) == ((2,), np.float32,
                                                                    [-1, -1], [1, 1])
    assert "**Action**: `Box(-1, 1, (2,), float32)`" in readme
    assert f"**Observation**: `Box(float32, ({len(T.OBSERVATION)},))`" in readme
    assert f"w_y = {w.weight_y:g} per L², w_ψ = {w.weight_psi:g} per rad²" in readme
    assert f"| w_δ = {w.weight_rudder:g} |" in readme
    # c_max at the default task's bounds (5 L, 90 deg) with both rudders full
    c_max = env.task.failure_rate
    assert math.isclose(c_max, 5.0 ** 2 + (math.pi / 2) ** 2 + 2 * w.weight_rudder)
    assert f"({c_max:.1f} per T on the default task)" in readme


# A spec with every kind of distribution (a truncated and a fixed normal, a relative
# uniform, a log-uniform, a choice) and a disturbance the choice picks the channel of.
ALL_DISTS_SPEC = {
    "scenario": "seed-ct-dist10", "seed": 9,
    "set": ["rudders.limit_deg=30", "settings.t_final=2"],
    "uncertain": {
        "initial.y": {"dist": "normal", "mean": 0.0, "std": 0.5, "min": -0.3, "max": 0.9},
        "initial.psi_deg": {"dist": "normal", "mean": 3.0, "std": 0.0},
        "rudders.limit_deg": {"dist": "uniform", "rel_low": -0.1, "rel_high": 0.2},
        "u": {"dist": "loguniform", "low": 0.8, "high": 1.25},
        "coefficients.hydrodynamic": {"dist": "normal", "rel_std": 0.05},
        "disturbance.channel": {"dist": "choice", "values": ["bow", "stern"]},
    },
}


@pytest.mark.parametrize("spec", [None, ALL_DISTS_SPEC])
def test_task_draws_all_inputs_at_once_as_each_input_draws_alone(spec):
    """The task's draws (all inputs in one pass of ``uniform_table``) are each input's own
    ``uniforms`` sampled by its distribution, to the last bit."""
    from auvtrack.model.distributions import uniforms
    from auvtrack.config.spec import from_data

    task = T.load_task(spec=None if spec is None else from_data(spec, "all"))
    runs = np.array([0, 1, 7, 2 ** 40 + 3, 2 ** 63 - 1], dtype=np.int64)
    want = {u.key: u.dist.sample(uniforms(task.spec.seed, u.key, runs))
            for u in task.spec.uncertain}
    got = task.draw(runs)
    assert list(got) == list(want)
    for key in want:
        assert got[key].dtype == want[key].dtype and got[key].tobytes() == want[key].tobytes()


@pytest.mark.parametrize("spec", [None, NOISY_SPEC, ALL_DISTS_SPEC])
def test_packed_episodes_are_the_monte_carlo_packing(spec):
    """The task's packing (its plan filled directly once probed, or packing's own call by
    call with a choice) and the episodes' blocks, gathered across refills and packed ahead,
    give campaign.packing's stacked inputs bit for bit."""
    from auvtrack.engine import packing
    from auvtrack.config.spec import from_data

    task = T.load_task(spec=None if spec is None else from_data(spec, "x"))
    assert (task._plan is None) == (spec is ALL_DISTS_SPEC)
    ids = np.array([T.episode_run_id(5, e) for e in range(6)], dtype=np.int64)
    want, _ = packing.stacked_inputs(task.spec, ids, task.spec.draw(ids))
    got = task.inputs(ids)
    for name, a, b in zip(want._fields, want, got):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
    episodes = T.EpisodeInputs(task, 3, block=2)
    calls = [(rows, seeds, eps, episodes.inputs(rows, seeds, eps)) for rows, seeds, eps in (
        ([0, 1, 2], [5, 6, 7], [0, 0, 0]),  # one block: episodes 0 and 1 of each
        ([1], [6], [1]),                    # env 1 on its last packed episode
        ([2, 0], [7, 5], [1, 2]),  # env 2's first block, env 0's second (env 1's too)
        ([1], [6], [2]))]          # packed ahead by the previous call
    assert episodes.start[1] == (6, 1)
    for rows, seeds, eps, got in calls:
        ids = np.array([T.episode_run_id(s, e) for s, e in zip(seeds, eps)], dtype=np.int64)
        want, _ = packing.stacked_inputs(task.spec, ids, task.spec.draw(ids))
        for name, a, b in zip(want._fields, want, got):
            assert a.dtype == b.dtype and np.array_equal(a, b), name


def test_observation_and_cost_on_rows_worked_by_hand():
    """The compiled observation and step cost on rows whose values are worked out by hand
    (exact binary fractions): errors measured minus reference, feedforward, rudder /
    limit; an entry beyond the bound clipped to it; an ended run's NaN an entry of 0 and
    its ±inf the bound; errors in the cost clipped to the divergence bounds, a non-finite
    cost 0. Each row's numbers do not depend on the rows beside it. (Finite rows from a
    real run: test_observation_and_dynamics_match_the_seed_plant_under_dop853.)"""
    nan, inf = math.nan, math.inf
    meas, ref = np.zeros((4, 8)), np.zeros((4, 6))
    rud, lim = np.zeros((4, 2)), np.full(4, 30.0)
    # row 0: plain numbers
    meas[0, [T.MEAS_Y, T.MEAS_YDOT, T.MEAS_PSI, T.MEAS_R]] = 1.5, 0.75, 0.25, -0.5
    ref[0] = 0.5, 0.25, -2.0, 0.125, 0.5, 3.0  # y, ẏ, ÿ, ψ, ψ̇, ψ̈ desired
    rud[0] = 15.0, -30.0
    # row 1: beyond the bounds
    meas[1, [T.MEAS_Y, T.MEAS_YDOT]] = 250.0, -1e5
    ref[1, T.REF_PSIDDOT] = 1000.0
    rud[1] = 45.0, -60.0
    # row 2: an ended run (non-finite entries)
    meas[2, [T.MEAS_Y, T.MEAS_PSI, T.MEAS_R]] = nan, inf, -inf
    ref[2, T.REF_YDOT] = nan
    rud[2] = nan, inf
    # row 3: 0.1 is no float32: rounded to the nearest
    meas[3, T.MEAS_Y] = 0.1
    want = np.array([
        [1.0, 0.5, 0.125, -1.0, 0.25, -2.0, 0.125, 0.5, 3.0, 0.5, -1.0],
        [100.0, -100.0, 0, 0, 0, 0, 0, 0, 100.0, 1.0, -1.0],
        [0, 0, 100.0, -100.0, 0, 0, 0, 0, 0, 0, 1.0],
        [0.1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]], dtype=np.float32)
    got = T.observe(meas, ref, rud, lim)
    assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
    space = E.TrackingEnv().observation_space
    assert all(space.contains(row) for row in got)
    for k in range(4):
        assert T.observe(meas[k:k + 1], ref[k:k + 1], rud[k:k + 1], lim[k:k + 1]).tobytes() \
            == want[k:k + 1].tobytes()

    w, bounds, period = T.Reward(2.0, 3.0, 0.5), (5.0, 1.5), 0.05
    state, ref, act = np.zeros((5, 7)), np.zeros((5, 6)), np.zeros((5, 2))
    state[0, [T.X_Y, T.X_PSI]], ref[0, [T.REF_Y, T.REF_PSI]] = (1.5, 0.75), (0.5, 0.25)
    act[0] = 0.5, -1.0  # 2·1² + 3·0.5² + 0.5·(0.5² + 1²) = 3.375
    state[1, [T.X_Y, T.X_PSI]] = 12.0, -4.0  # clipped to (5, -1.5): 2·25 + 3·2.25 = 56.75
    state[2, [T.X_Y, T.X_PSI]] = 5.0, -1.5  # at the bounds: the same cost
    state[3, T.X_Y] = inf  # the bound: 2·25 = 50
    state[4, T.X_PSI] = nan  # an ended run: no cost (its penalty is paid instead)
    cost = T.step_cost(state, ref, act, w, period, bounds)
    np.testing.assert_allclose(cost, period * np.array([3.375, 56.75, 56.75, 50.0, 0.0]),
                               rtol=1e-15, atol=0)
    for k in range(5):
        assert T.step_cost(state[k:k + 1], ref[k:k + 1], act[k:k + 1], w, period,
                           bounds)[0] == cost[k]


def test_episodes_of_blocks_padded_differently_are_padded_as_packing_pads():
    """A choice between a bow and a both-rudders disturbance: seed 2's first episodes
    draw one disturbance row, seed 1's two; their rows, gathered together, are zero-padded
    as the Monte Carlo's packing pads them."""
    from auvtrack.engine import packing
    from auvtrack.config.spec import from_data

    spec = {"scenario": "seed-ct-dist10", "seed": 9,
            "set": ["rudders.limit_deg=30", "settings.t_final=2"],
            "uncertain": {"disturbance.channel": {"dist": "choice", "values": ["bow", "both"]}}}
    task = T.load_task(spec=from_data(spec, "x"))
    episodes = T.EpisodeInputs(task, 2, block=2)
    assert episodes.inputs([0], [2], [0]).dist.shape[1] == 1
    assert episodes.inputs([1], [1], [0]).dist.shape[1] == 2
    got = episodes.inputs([1, 0], [1, 2], [1, 1])
    ids = np.array([T.episode_run_id(1, 1), T.episode_run_id(2, 1)], dtype=np.int64)
    want, _ = packing.stacked_inputs(task.spec, ids, task.spec.draw(ids))
    for name, a, b in zip(want._fields, want, got):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), name
