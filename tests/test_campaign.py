"""Campaigns: batch = single runs, results independent of how they are computed, nothing lost.

The default run uses the computed-torque kernel only (one compilation); the other kernels,
a process-based Dask cluster and the shipped specs are in the slow tests.
"""
import dataclasses
import importlib
import json
import math
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
from pathlib import Path

import numba
import numpy as np
import pytest
import xarray as xr

import auvtrack
from auvtrack.model.actuators import Rudders
from auvtrack.campaign import store
from auvtrack.core.rng import NOISE_STREAM_VERSION
from auvtrack.campaign import aggregate as agg
from auvtrack import load_spec, run_campaign, simulate_batch
from auvtrack.campaign import replay
from auvtrack.model import keys as paths
from auvtrack.campaign import chunks
from auvtrack.engine import packing
from auvtrack.campaign import run as campaign_run
from auvtrack.engine.batch import stack_inputs
from auvtrack.model.distributions import uniforms
from auvtrack.engine.progress import Progress
from auvtrack.config.spec import from_data
from auvtrack.campaign.store import read_netcdf
from auvtrack.cli import main
from auvtrack.schema import ConfigError
from auvtrack.control.laws import AdaptiveComputedTorque, ComputedTorque, SlidingMode
from auvtrack.model.disturbances import ParameterVariation, SensorNoise, StepDisturbance
from auvtrack.model.references import Sine, SumOfSines, Waypoints
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import Initial, KernelInputs, Scenario, Settings, simulate
from auvtrack.model.vehicle import Coefficients, CrossflowDrag, Vehicle

SPEC = """
name = "t"
scenario = "seed-ct-dist10"
set = ["settings.t_final=2"]
runs = 24
seed = 7
chunk_runs = 8
series_interval_T = 0.5

[failure]
tail_max_error_y_L = 0.05

[uncertain]
coefficients.Y_v = {dist = "normal", rel_std = 0.2}
u = {dist = "uniform", low = 0.8, high = 1.2}
disturbance.fraction = {dist = "uniform", low = 0.0, high = 0.6}
disturbance.t_start = {dist = "uniform", low = 0.2, high = 1.5}
disturbance.channel = {dist = "choice", values = ["bow", "stern", "both"]}
initial.psi_deg = {dist = "normal", mean = 30.0, std = 10.0}
noise.psi_deg = {dist = "uniform", low = 0.0, high = 0.2}
"""
# A longer campaign for the interruption tests: 50 chunks of 4 runs of 20 T.
LONG_SPEC = SPEC.replace('set = ["settings.t_final=2"]', 'set = ["settings.t_final=20"]') \
    .replace("runs = 24", "runs = 200").replace("chunk_runs = 8", "chunk_runs = 4") \
    .replace("series_interval_T = 0.5", "series_interval_T = 0") \
    .replace("high = 1.5}", "high = 15.0}")


CLI = "from auvtrack.__main__ import run; run()"  # the installed command
# Ctrl-C stops a command within about a second (a requirement, not a speed figure); the
# bound is a few seconds so that a loaded 2-core machine does not fail it.
STOP_DEADLINE_S = 5.0


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def cli(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def results(folder) -> xr.Dataset:
    return read_netcdf(Path(folder) / "results.nc")


def ct(lam=5.0, **kw) -> Scenario:
    s = dict(settings=Settings(t_final=3.0, save_every=50), rudders=Rudders(limit_deg=math.inf))
    s.update(kw)
    s.setdefault("controller", ComputedTorque(lam=(lam, lam)))
    return Scenario(**s)


# --- batch engine -----------------------------------------------------------------

def mixed_ct_scenarios() -> list[Scenario]:
    """Computed torque with every per-run input varied, in several kernel groups."""
    wrong = Coefficients().scaled({"Y_v": 1.3, "N_r": 0.7})
    two_sines = SumOfSines(y=(Sine(amplitude=1.0, omega=0.5), Sine(amplitude=0.5, omega=1.5)),
                           psi=(Sine(amplitude_rad=0.5, omega=1.0),))
    return [
        ct(),
        ct(controller=ComputedTorque(lam=(3.0, 4.0), design=wrong)),
        ct(vehicle=Vehicle(coefficients=Coefficients().scaled({"Y_v": 0.8, "u": 1.1}))),
        ct(disturbances=(StepDisturbance("both", 0.2, 0.5, 2.0),)),
        ct(disturbances=(StepDisturbance("bow", 0.1, 0.2, 1.0),
                         StepDisturbance("yaw", -0.1, 1.0, 2.5),
                         StepDisturbance("sway", 0.3, 1.5, 3.0))),
        ct(initial=Initial(y=0.3, psi_deg=-20.0, v=0.1, r_deg_per_T=5.0)),
        ct(reference=two_sines),
        ct(vehicle=Vehicle(drag=CrossflowDrag(enabled=True, nodes=8))),
        ct(noise=SensorNoise(y=0.01, psi_deg=0.3)),
        ct(variations=(ParameterVariation("hydrodynamic", 0.3, 2.0),)),
        ct(rudders=Rudders(limit_deg=20.0, rate_limit_deg_per_T=200.0)),
        ct(disturbances=(StepDisturbance("bow", 5.0, 0.5, 3.0),)),  # fails: not stable
        ct(settings=Settings(t_final=2.0, save_every=20, control_period=0.01)),  # another group
        ct(settings=Settings(t_final=1.5, save_every=50, tail_fraction=0.5)),    # another group
        ct(noise=SensorNoise(psi_deg=0.3, seed=5)),                              # another group
    ]


def assert_same_as_simulate(scenarios, batch):
    for i, sc in enumerate(scenarios):
        single = simulate(sc)
        assert batch.metrics[i] == single.metrics, i
        got, want = batch.result(i).table(), single.table()
        assert list(got) == list(want)
        for name in want:
            np.testing.assert_array_equal(got[name], want[name], err_msg=f"run {i}: {name}")


def test_batch_equals_simulate_for_every_kind_of_variation():
    scenarios = mixed_ct_scenarios()
    batch = simulate_batch(scenarios, save_every=None)
    assert batch.metrics[11]["verdict"] != "stable"
    assert sum(m["verdict"] == "stable" for m in batch.metrics) >= 10
    assert_same_as_simulate(scenarios, batch)


def test_batch_does_not_depend_on_threads_or_order():
    scenarios = mixed_ct_scenarios()
    one = simulate_batch(scenarios, workers=1)
    two = simulate_batch(scenarios, workers=2)
    rev = simulate_batch(scenarios[::-1], workers=2)
    np.testing.assert_array_equal(one.accumulators, two.accumulators)
    np.testing.assert_array_equal(one.accumulators, rev.accumulators[::-1])
    assert one.metrics == two.metrics
    with pytest.raises(ValueError, match="save_every=0"):
        one.result(0)


def test_run_ids_select_the_noise_stream():
    sc = ct(noise=SensorNoise(psi_deg=0.5))
    b = simulate_batch([sc, sc, sc], run_ids=[0, 1, 0])
    assert b.metrics[0] == b.metrics[2] == simulate(sc).metrics
    assert b.metrics[1]["rms_error_psi_deg"] != b.metrics[0]["rms_error_psi_deg"]


@pytest.mark.slow
def test_batch_equals_simulate_across_controllers_and_references():
    waypoints = Waypoints(t=(0.0, 1.0, 2.5), y=(0.0, 0.5, 0.2), psi_deg=(30.0, 10.0, 0.0))
    scenarios = [
        ct(controller=SlidingMode()), ct(controller=SlidingMode(switching="sgn")),
        ct(controller=AdaptiveComputedTorque(phi=(5.0, 5.0))), ct(reference=waypoints),
        ct(controller=AdaptiveComputedTorque(phi=(5.0, 5.0), acceleration="filtered"),
           reference=waypoints),
        ct(), ct(controller=SlidingMode(), disturbances=(StepDisturbance("both", 0.2, 0.5, 2.0),)),
    ]
    assert_same_as_simulate(scenarios, simulate_batch(scenarios, save_every=None, workers=2))


# --- keys and distributions -------------------------------------------------------

def test_paths_set_values_through_aliases_and_reject_bad_ones():
    base = load_scenario("seed-ct-dist10")
    sc = paths.apply(base, {paths.canonical("u"): 1.1, paths.canonical("disturbance.fraction"): 0.3,
                            "controller.lambda": 4.0, "initial.psi_deg": 10.0})
    assert sc.vehicle.coefficients.u == 1.1 and sc.disturbances[0].fraction == 0.3
    assert sc.controller.lam == (4.0, 4.0) and sc.initial.psi_deg == 10.0
    assert sc.controller.design.u == 1.0  # the design model is not the truth
    assert paths.targets(base, "omega", "x") == ("reference.y.0.omega", "reference.psi.0.omega")
    for bad, msg in ((("vehicle.coefficients.Yv", 1.0), "unknown key 'Yv'"),
                     (("vehicle.coefficients.u", -1.0), "u must be a positive number"),
                     (("disturbances.2.fraction", 0.1), "no entry '2'"),
                     (("disturbances.0.channel", "up"), "'up' is not allowed")):
        with pytest.raises(ConfigError, match=msg):
            paths.apply(base, dict([bad]))


def test_the_draw_stream_is_the_one_recorded_campaigns_were_made_with():
    """Values of the counter-based uniforms as they were first computed (a change of the
    stream would change every stored campaign's inputs); the table of many quantities at
    once gives each quantity's own row."""
    from auvtrack.model.distributions import uniform_table
    runs = np.array([0, 1, 2 ** 40 + 3, 2 ** 63 - 1], dtype=np.int64)
    want = [float.fromhex(h) for h in ("0x1.b478fb7fb35d3p-2", "0x1.bc57f66eeb274p-1",
                                      "0x1.3d0de39fa8d52p-1", "0x1.bc6bad59b33eap-3")]
    assert uniforms(3, "u", runs).tolist() == want
    assert uniforms(9, "initial.y", np.array([5]), draw=2).tolist() == \
        [float.fromhex("0x1.1ec9474541ac4p-1")]
    table = uniform_table(3, ("v", "u", "initial.y"), runs)
    assert table.shape == (3, 4) and table[1].tolist() == want
    for row, key in zip(table, ("v", "u", "initial.y")):
        assert row.tobytes() == uniforms(3, key, runs).tobytes()


def test_draws_depend_only_on_seed_key_and_run():
    u = uniforms(3, "u", np.arange(1000))
    np.testing.assert_array_equal(u[100:110], uniforms(3, "u", np.arange(100, 110)))
    assert 0 < u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.03
    assert abs(np.corrcoef(u, uniforms(3, "v", np.arange(1000)))[0, 1]) < 0.1
    assert not np.array_equal(u, uniforms(4, "u", np.arange(1000)))
    data = {"scenario": "seed-ct-dist10", "seed": 7,
            "uncertain": {"u": {"dist": "uniform", "low": 0.8, "high": 1.2}}}
    one = from_data(data, "a").draw(np.arange(50))
    more = dict(data, uncertain={**data["uncertain"], "initial.y": {"dist": "normal", "mean": 0,
                                                                    "std": 1}})
    two = from_data(more, "b").draw(np.arange(50))
    np.testing.assert_array_equal(one["u"], two["u"])  # adding a quantity keeps the others


def test_distributions_have_their_moments_and_bounds():
    base = {"scenario": "seed-ct-dist10", "seed": 1, "uncertain": {
        "coefficients.Y_v": {"dist": "normal", "rel_std": 0.1},
        "initial.psi_deg": {"dist": "normal", "mean": 30, "std": 10, "min": 20, "max": 35},
        "u": {"dist": "loguniform", "low": 0.5, "high": 2.0},
        "disturbance.t_start": {"dist": "uniform", "rel_low": -0.5, "rel_high": 0.5},
        "disturbance.channel": {"dist": "choice", "values": ["bow", "stern"], "weights": [3, 1]}}}
    v = from_data(base, "x").draw(np.arange(20000))
    y_v = Coefficients().Y_v
    assert v["coefficients.Y_v"].mean() == pytest.approx(y_v, rel=0.01)
    assert v["coefficients.Y_v"].std() == pytest.approx(0.1 * abs(y_v), rel=0.03)
    assert 20 <= v["initial.psi_deg"].min() and v["initial.psi_deg"].max() <= 35
    assert np.log(v["u"]).mean() == pytest.approx(0.0, abs=0.02)
    assert 5.0 <= v["disturbance.t_start"].min() and v["disturbance.t_start"].max() <= 15.0
    assert (v["disturbance.channel"] == 0).mean() == pytest.approx(0.75, abs=0.01)


def test_hydrodynamic_group_is_one_input_per_coefficient():
    for key in ("coefficients.Y_v", "vehicle.coefficients.Y_v"):  # overrides its group entry
        spec = from_data({"scenario": "seed-ct", "uncertain": {
            "coefficients.hydrodynamic": {"dist": "normal", "rel_std": 0.1},
            key: {"dist": "uniform", "rel_low": 0, "rel_high": 0.1}}}, "x")
        assert len(spec.uncertain) == 12
        (y_v,) = [u for u in spec.uncertain if u.paths == ("vehicle.coefficients.Y_v",)]
        assert y_v.key == key and y_v.dist.high == Coefficients().Y_v < 0


# --- aggregate --------------------------------------------------------------------

def test_cvar_quantiles_auc_cramers_v_against_direct_computation():
    rng = np.random.default_rng(0)
    x = rng.normal(size=1000)
    assert agg.cvar(x, 0.95) == pytest.approx(np.sort(x)[-50:].mean())
    assert agg.cvar(np.arange(10.0), 0.95) == 9.0
    stats = agg.summary_stats(x)
    assert stats["q05"] == np.quantile(x, 0.05) and stats["q95"] == np.quantile(x, 0.95)
    y = rng.normal(size=300)
    pos = rng.random(300) < 0.3
    y[pos] += 1.0
    a, b = y[pos], y[~pos]
    wins = (a[:, None] > b[None, :]).sum() + 0.5 * (a[:, None] == b[None, :]).sum()
    pairwise = wins / (a.size * b.size)
    assert agg.auc(y, pos) == pytest.approx(pairwise)
    codes = rng.integers(0, 3, 300)
    pos2 = rng.random(300) < np.array([0.1, 0.5, 0.2])[codes]
    table = np.array([[np.sum((codes == c) & (pos2 == f)) for f in (0, 1)] for c in range(3)],
                     float)
    expected = table.sum(1, keepdims=True) * table.sum(0, keepdims=True) / table.sum()
    v = math.sqrt(((table - expected) ** 2 / expected).sum() / table.sum())
    assert agg.cramers_v(codes, pos2, 3) == pytest.approx(v)


def test_failure_drivers_rank_the_input_that_decides():
    rng = np.random.default_rng(1)
    n = 2000
    inputs = np.column_stack([rng.random(n), rng.random(n), rng.integers(0, 2, n)])
    failed = (inputs[:, 1] > 0.8) | ((inputs[:, 2] == 1) & (rng.random(n) < 0.05))
    d = agg.failure_drivers(inputs, ["noise", "gain", "side"], failed, {"side": ["a", "b"]})
    assert [x["input"] for x in d][:2] == ["gain", "side"]
    noise = [x for x in d if x["input"] == "noise"][0]
    assert d[0]["auc"] > 0.9 and abs(noise["cliffs_delta"]) < 0.1
    assert d[1]["failure_rate_by_value"]["a"] < d[1]["failure_rate_by_value"]["b"]
    assert agg.failure_drivers(inputs, ["a", "b", "c"], np.zeros(n, bool), {}) == []


# --- campaigns --------------------------------------------------------------------

def test_campaign_is_identical_whatever_the_chunks_and_threads(tmp_path):
    spec = load_spec(str(write(tmp_path, SPEC)))
    a = run_campaign(spec, tmp_path / "a", workers=2, progress=False)
    run_campaign(spec.with_options(chunk_runs=5), tmp_path / "b", workers=1, progress=False)
    xr.testing.assert_identical(results(tmp_path / "a"), results(tmp_path / "b"))
    ds = a.results
    assert ds["y_L"].dims == ("run", "time") and ds.sizes["time"] == 5
    assert 0 < int(ds["failed"].sum()) < 24 and a.aggregate["failures"] == int(ds["failed"].sum())
    assert (tmp_path / "a" / "summary.csv").read_text().count("\n") == 25
    assert json.loads((tmp_path / "a" / "aggregate.json").read_text())["runs"] == 24
    assert (tmp_path / "a" / "figure.png").read_bytes()[:4] == b"\x89PNG"
    # a run of the campaign is the same as simulating its scenario alone
    for run in (0, 5, 23):
        r = replay(spec, run)
        assert r.metrics["rms_error_y_L"] == float(ds["rms_error_y_L"].sel(run=run))
        assert r.verdict == str(ds["verdict"].sel(run=run).values)
    sc = spec.scenarios(np.array([5]))[0]
    drawn = float(ds["input_disturbance.fraction"].sel(run=5))
    assert sc.disturbances[0].fraction == drawn
    # the aggregate is that of the per-run numbers
    ok = ~ds["failed"].values
    perf = a.aggregate["performance_over_non_failed_runs"]["rms_error_y_L"]
    assert perf["q50"] == np.quantile(ds["rms_error_y_L"].values[ok], 0.5)
    assert a.aggregate["failure_rate_ci95"] == list(agg.wilson(a.aggregate["failures"], 24))
    # growing the campaign reuses the finished chunks
    c = run_campaign(spec.with_options(runs=32), tmp_path / "a", progress=False)
    assert (c.reused_chunks, c.computed_chunks) == (3, 1)
    xr.testing.assert_identical(c.results.isel(run=slice(0, 24)).drop_attrs(), ds.drop_attrs())
    # chunks read back and chunks kept in memory combine alike
    xr.testing.assert_identical(c.results, results(tmp_path / "a"))
    xr.testing.assert_identical(campaign_run.combine(spec.with_options(runs=32), tmp_path / "a"),
                                campaign_run.combine(spec.with_options(runs=32), tmp_path / "a", {
                                    (24, 32): chunks.compute_chunk(spec.with_options(
                                        runs=32).transport(), 24, 32)}))


def test_every_run_is_bit_identical_to_simulating_its_replayed_scenario(tmp_path):
    spec = load_spec(str(write(tmp_path, SPEC)))
    runs = np.arange(spec.runs)
    values = spec.draw(runs)
    _, built = packing.stacked_inputs(spec, runs, values)
    assert built == 0  # every input of SPEC has a slot: no scenario per run
    ds = run_campaign(spec, tmp_path / "o", progress=False).results
    assert 0 < int(ds["failed"].sum()) < spec.runs
    for run in runs:
        sc = dataclasses.replace(replay(spec, int(run)).scenario, settings=dataclasses.replace(
            spec.base.settings, save_every=spec.save_every))
        single = simulate(sc, run_id=int(run))
        for name, value in single.metrics.items():
            if name not in ("verdict", "reason"):
                got = float(ds[name].sel(run=run))
                assert got == value or (value is None and math.isnan(got)), (run, name)
        assert str(ds["verdict"].sel(run=run).values) == single.verdict
        table = single.table()
        k = table["t_T"].size
        for name in chunks.SIGNALS:
            got = ds[name].sel(run=run).values
            np.testing.assert_array_equal(got[:k], table[name], err_msg=f"{run} {name}")
            assert np.isnan(got[k:]).all()


@pytest.mark.parametrize("name", ["montecarlo-adaptive", "montecarlo-sliding",
                                  "montecarlo-physical-adaptive"])
def test_stacked_inputs_equal_a_scenario_per_run(name):
    """The slot packing, the controller's initial state from x0 and u included, against
    building and packing every run's scenario."""
    spec = load_spec(name, runs=300)
    runs = np.arange(100, 300)
    values = spec.draw(runs)
    fast, built = packing.stacked_inputs(spec, runs, values)
    assert built == 0
    slow = stack_inputs([sc.kernel_inputs(int(r)) for sc, r in
                         zip(spec.scenarios(runs, values), runs)])
    for field in KernelInputs._fields:
        a, b = np.asarray(getattr(fast, field)), np.asarray(getattr(slow, field))
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b), field


def test_inputs_without_a_slot_build_a_scenario_per_run():
    spec = from_data({"scenario": "seed-ct-dist10", "seed": 3, "uncertain": {
        "controller.lambda": {"dist": "uniform", "low": 3, "high": 6},
        "u": {"dist": "uniform", "low": 0.9, "high": 1.1}}}, "x", runs=20)
    runs = np.arange(20)
    values = spec.draw(runs)
    fast, built = packing.stacked_inputs(spec, runs, values)
    assert built == 20
    slow = stack_inputs([sc.kernel_inputs(int(r)) for sc, r in
                         zip(spec.scenarios(runs, values), runs)])
    for field in KernelInputs._fields:
        np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field))


def test_a_refused_draw_names_its_run_whichever_path_checks_it():
    for extra in ({}, {"controller.lambda": {"dist": "uniform", "low": 3, "high": 6}}):
        spec = from_data({"scenario": "seed-ct-dist10", "seed": 3, "uncertain": {
            "u": {"dist": "normal", "mean": 1.0, "std": 0.5}, **extra}}, "x", runs=200)
        bad = int(np.flatnonzero(spec.draw(np.arange(200))["u"] <= 0)[0])
        with pytest.raises(ConfigError, match=f"^x: run {bad}: vehicle.coefficients: u must "
                                              "be a positive number"):
            campaign_run.validate_draws(spec)


def test_metric_table_is_metrics_from_of_each_run():
    from auvtrack.core import sim as core
    from auvtrack.engine.simulate import metric_table, metrics_from
    rng = np.random.default_rng(3)
    n = 400
    acc = rng.normal(size=(n, core.N_METRICS)) * 10
    acc[:, [core.M_SSE_Y, core.M_SSE_PSI, core.M_TSSE_Y, core.M_TSSE_PSI]] **= 2
    acc[:, core.M_N] = rng.integers(0, 4, n) * rng.integers(1, 1000, n)  # some without samples
    acc[:, core.M_TN] = np.where(rng.random(n) < 0.3, 0.0, acc[:, core.M_N] // 2)
    acc[::7, core.M_MAX_CS] = -acc[::7, core.M_MIN_CS]  # ties of the largest command
    acc[::11, core.M_MAX_CB] = np.nan
    status = rng.integers(0, len(core.STATUS_NAMES), n)
    t_end = rng.random(n) * 3
    settings = Settings(t_final=3.0)
    table = metric_table(acc, status, t_end, settings)
    rows = [metrics_from(a, int(s), float(t), settings) for a, s, t in zip(acc, status, t_end)]
    assert list(table) == [k for k in rows[0] if k not in ("verdict", "reason")]
    for name, col in table.items():
        want = np.array([np.nan if m[name] is None else float(m[name]) for m in rows])
        np.testing.assert_array_equal(col, want, err_msg=name)  # bit for bit, NaN where None
    from auvtrack.control.guidance import Path as PathReference
    path = PathReference(waypoints=((0.0, 0.0), (4.0, 0.0), (6.0, 2.0)), fillet_radius=0.5)
    acc[:, core.M_MAX_PROGRESS] = rng.random(n)
    table = metric_table(acc[:20], status[:20], t_end[:20], settings, path)
    rows = [metrics_from(a, int(s), float(t), settings, reference=path)
            for a, s, t in zip(acc[:20], status[:20], t_end[:20])]
    assert np.isfinite(table["path_length_L"]).any()
    for name, col in table.items():
        want = np.array([np.nan if m[name] is None else float(m[name]) for m in rows])
        np.testing.assert_array_equal(col, want, err_msg=name)


@pytest.mark.parametrize("unit", ["deg", "rad"])
def test_coefficients_refused_at_once_as_one_by_one(unit):
    rng = np.random.default_rng(5)
    base = Coefficients(rudder_unit=unit)
    n = 300
    cols = {name: getattr(base, name) * rng.normal(1.0, 1.5, n)
            for name in ("m", "Y_vdot", "I_z", "N_rdot", "Y_delta_s", "N_delta_s", "u")}
    cols["Y_delta_b"] = np.where(rng.random(n) < 0.3, 0.0, base.Y_delta_b)
    cols["N_delta_b"] = np.where(rng.random(n) < 0.3, 0.0, base.N_delta_b)
    cols["N_delta_s"][:5] = cols["Y_delta_s"][:5] * base.N_delta_b / base.Y_delta_b  # b singular
    cols["u"][5:8] = (np.nan, np.inf, 2e3)
    cols["m"][8] = -np.inf
    refused = Coefficients.refused(base, cols)
    for i in range(n):
        try:
            dataclasses.replace(base, **{k: float(v[i]) for k, v in cols.items()})
            ok = True
        except ValueError:
            ok = False
        assert refused[i] == (not ok), i
    assert 0.2 < refused.mean() < 0.9


def test_initial_states_at_once_equal_initial_state_run_by_run():
    rng = np.random.default_rng(2)
    y0, ydot0, psi0, r0 = rng.normal(size=(4, 50))

    @dataclasses.dataclass(frozen=True)
    class Shifted(AdaptiveComputedTorque):  # its own initial_state: taken run by run
        def initial_state(self, y0, ydot0, psi0, r0):
            return AdaptiveComputedTorque.initial_state(self, y0 + 1.0, ydot0, psi0, r0)

    laws = [AdaptiveComputedTorque(lam=(10.0, 15.0), phi=(5.0, 5.0)),
            AdaptiveComputedTorque(lam=(10.0, 15.0), phi=(5.0, 5.0), acceleration="filtered",
                                   design=Coefficients().scaled({"Y_v": 1.2})),
            Shifted(lam=(10.0, 15.0), phi=(5.0, 5.0)), ComputedTorque()]
    for law in laws:
        many = law.initial_states(y0, ydot0, psi0, r0)
        one = np.array([law.initial_state(*a) for a in zip(y0, ydot0, psi0, r0)]).reshape(
            50, len(law.state_names))
        np.testing.assert_array_equal(many, one)
    with pytest.raises(ValueError, match="non-finite"):
        laws[0].initial_states(y0, ydot0 * np.inf, psi0, r0)


def test_design_numbers_are_computed_once_per_coefficient_set_bit_for_bit():
    from auvtrack.control import laws as controllers
    from auvtrack.control.laws import parameter_functions
    from auvtrack.core import controllers as core_controllers

    def fresh(d):
        m = d.model_matrices()
        return np.asarray(core_controllers.parameter_functions(*m["a"].ravel(),
                                                               *m["b"].ravel(), d.u))

    designs = [Coefficients(), Coefficients(x_G=0.0), Coefficients(x_G=-0.0),
               Coefficients().scaled({"Y_v": 1.1}), Coefficients(rudder_unit="rad")]
    for d in designs * 2:
        got = parameter_functions(d)
        np.testing.assert_array_equal(got, fresh(d))
        assert np.signbit(got).tolist() == np.signbit(fresh(d)).tolist()
        got[:] = 0.0  # the caller's copy
    keys = {k[3] for k in controllers._DESIGN}
    assert len(keys) >= 4  # -0.0 and 0.0 kept apart


def test_a_draw_refused_by_any_piece_is_found_as_by_building_its_scenario():
    spec = from_data({"scenario": "seed-ct-dist10", "seed": 4, "uncertain": {
        "u": {"dist": "normal", "mean": 1.0, "std": 0.5},
        "initial.psi_deg": {"dist": "uniform", "low": 89.5, "high": 90.5},
        "noise.y": {"dist": "normal", "mean": 0.04, "std": 0.02},
        "disturbance.t_start": {"dist": "uniform", "low": 0.0, "high": 21.0}}}, "x", runs=300)
    runs = np.arange(spec.runs)
    values = spec.draw(runs)
    seen = set()
    for start in range(0, 300, 3):  # blocks whose first refused run differs
        block = runs[start:start + 30]
        sub = {k: v[block] for k, v in values.items()}
        want = None
        for j, r in enumerate(block):
            try:
                spec.scenarios(block[j:j + 1], {k: v[j:j + 1] for k, v in sub.items()})
            except ConfigError as e:
                want = (int(r), str(e))
                break
        if want is None:
            packing.validate(spec, block, sub)
            continue
        with pytest.raises(ConfigError) as e:
            packing.validate(spec, block, sub)
        assert str(e.value).startswith(f"x: run {want[0]}: "), (str(e.value), want)
        seen.add(want[1].split(": ")[2])  # the piece that refused it
    assert len(seen) >= 3  # several kinds of piece refused something


def test_resume_after_kill_gives_the_uninterrupted_results(tmp_path):
    spec_file = write(tmp_path, LONG_SPEC)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", CLI, "montecarlo", str(spec_file),
                             "--out", str(out), "--workers", "1", "--no-progress"],
                            stderr=subprocess.PIPE)
    chunks = out / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(chunks.glob("runs-*.nc"))) < 3:
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = sorted(chunks.glob("runs-*.nc"))
    assert 3 <= len(done) < 50 and not (out / "results.nc").exists()
    spec = load_spec(str(spec_file))
    resumed = run_campaign(spec, out, progress=False)
    assert resumed.reused_chunks >= len(done) - 1  # the last may lack its content hash
    assert resumed.computed_chunks == 50 - resumed.reused_chunks
    whole = run_campaign(spec, tmp_path / "whole", progress=False)
    assert whole.computed_chunks == 50
    xr.testing.assert_identical(results(out), results(tmp_path / "whole"))
    assert not [p for p in out.rglob(".*") if p.name != ".lock"]


def test_ctrl_c_keeps_finished_chunks_and_says_how_to_resume(tmp_path, capsys, monkeypatch):
    spec_file = write(tmp_path, SPEC)
    real, calls = campaign_run.compute_chunk, []

    def interrupted_on_third(*args):
        calls.append(args)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(campaign_run, "compute_chunk", interrupted_on_third)
    out = tmp_path / "o"
    code, _, err = cli(["montecarlo", spec_file, "--out", out], capsys)
    assert code == 130 and "Resume with: auvtrack montecarlo" in err and str(out) in err
    assert len(list((out / "chunks").glob("runs-*.nc"))) == 2 and not (out / "results.nc").exists()
    monkeypatch.setattr(campaign_run, "compute_chunk", real)
    code, stdout, _ = cli(["montecarlo", spec_file, "--out", out], capsys)
    assert code == 0 and "computed 1 chunks, reused 2" in stdout
    full = tmp_path / "full"
    assert cli(["montecarlo", spec_file, "--out", full], capsys)[0] == 0
    xr.testing.assert_identical(results(out), results(full))


def test_ctrl_c_before_the_first_chunk_says_nothing_was_kept(tmp_path, capsys, monkeypatch):
    """Interrupted in its first chunk, a campaign keeps no chunk and does not say it does."""
    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(campaign_run, "compute_chunk", interrupted)
    out = tmp_path / "o"
    code, _, err = cli(["montecarlo", write(tmp_path, SPEC), "--out", out], capsys)
    assert code == 130 and "kept in" not in err, err
    assert err.strip().splitlines()[-1].startswith("auvtrack: interrupted; no chunk had "
                                                   "finished; nothing was kept")
    assert not list(out.glob("chunks/runs-*.nc"))


def test_too_many_workers_is_a_usage_error(tmp_path, capsys):
    out = tmp_path / "o"
    code, _, err = cli(["montecarlo", write(tmp_path, SPEC), "--out", out, "--workers", "100000"],
                       capsys)
    assert code == 2 and "workers must be between 1 and" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_a_changed_spec_is_refused_on_resume(tmp_path, capsys):
    spec_file = write(tmp_path, SPEC)
    out = tmp_path / "o"
    assert cli(["montecarlo", spec_file, "--out", out, "--runs", "8"], capsys)[0] == 0
    before = sorted(p.name for p in out.rglob("*"))
    code, _, err = cli(["montecarlo", spec_file, "--out", out, "--runs", "8", "--seed", "8"],
                       capsys)
    assert code == 2 and "belongs to another campaign" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.rglob("*")) == before


@pytest.mark.parametrize("change, message", [
    (("runs = 24", "runs = 24\nbogus = 1"), "unknown key 'bogus'"),
    (("u = {", "w = {"), "unknown key 'w'"),
    (('dist = "uniform", low = 0.8', 'dist = "gamma", low = 0.8'), "dist must be one of"),
    (("rel_std = 0.2", "rel_sd = 0.2"), "unknown key 'rel_sd'"),
    (("low = 0.8, high = 1.2", "low = 1.2, high = 0.8"), "need low <= high"),
    (("rel_std = 0.2}", "rel_std = 0.2}\nsettings.dt = {dist = \"uniform\", low = 0, high = 1}"),
     "cannot be uncertain"),
    (('u = {dist = "uniform", low = 0.8, high = 1.2}', 'u = {dist = "normal", mean = 1, std = 2}'),
     "run .*: vehicle.coefficients: u must be a positive number"),
    (("tail_max_error_y_L = 0.05", "tail_error = 0.05"), "unknown metric 'tail_error'"),
    (('scenario = "seed-ct-dist10"', 'scenario = "seed-ct"'), "has no disturbance to vary"),
    # non-finite numbers (TOML has inf and nan)
    (("series_interval_T = 0.5", "series_interval_T = inf"),
     "series_interval_T must be a finite number >= 0 .*got inf"),
    (("series_interval_T = 0.5", "series_interval_T = nan"), "series_interval_T must be a finite"),
    # finite, but more steps than the kernel's integers hold (found by the long fuzz profile)
    (("series_interval_T = 0.5", "series_interval_T = 1e300"),
     r"series_interval_T = 1e\+300 is out of range \(1e\+303 steps dt = 0.001"),
    (("series_interval_T = 0.5", "series_interval_T = 1e308"),
     r"series_interval_T = 1e\+308 is out of range \(inf steps"),
    (("low = 0.8, high = 1.2", "low = -inf, high = 1.2"), r"\] u: low must be a finite number"),
    (("low = 0.2, high = 1.5", "low = 0.2, high = inf"), "t_start: high must be a finite number"),
    (("mean = 30.0, std = 10.0", "mean = 30.0, std = 10.0, max = inf"),
     "max must be a finite number, got inf .leave it out for no bound"),
    (("mean = 30.0, std = 10.0", "mean = inf, std = 10.0"), "mean must be a finite number"),
    (("low = 0.8, high = 1.2", "low = -1e308, high = 1e308"),
     "low, high and high - low must be finite, got -1e.308, 1e.308, inf"),
    # a choice's values are checked when the spec is read, whether drawn or not
    (('values = ["bow", "stern", "both"]', 'values = ["bow", "stern", "up"], weights = [1, 1, 0]'),
     r"disturbance.channel: values\[2\]: 'up' is not allowed"),
    (('u = {dist = "uniform", low = 0.8, high = 1.2}', 'u = {dist = "choice", values = [1, "x"]}'),
     r"\] u: values\[1\]: expected a number, got 'x'"),
    (('u = {dist = "uniform", low = 0.8, high = 1.2}', 'u = {dist = "choice", values = [1, inf]}'),
     r"\] u: values\[1\]: expected a finite number"),
    (('"choice", values = ["bow", "stern", "both"]', '"uniform", low = 0, high = 1'),
     "disturbance.channel: drawn value: 0.5 is not allowed"),
    # two keys for one value
    (("u = {", 'vehicle.coefficients.u = {dist = "uniform", low = 0.9, high = 1.1}\nu = {'),
     r"\[uncertain\] u and vehicle.coefficients.u both set vehicle.coefficients.u"),
])
def test_a_bad_spec_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, change, message):
    assert SPEC.count(change[0]) == 1
    spec_file = write(tmp_path, SPEC.replace(*change))
    out = tmp_path / "o"
    code, stdout, err = cli(["montecarlo", spec_file, "--out", out], capsys)
    assert code == 2 and stdout == ""
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("auvtrack: error: ") and __import__("re").search(message, err), err
    assert not out.exists()


def test_a_spec_that_is_not_utf8_is_one_line_exit_2(tmp_path, capsys):
    spec_file = tmp_path / "latin1.toml"
    spec_file.write_bytes(SPEC.replace('name = "t"', 'name = "t\xe9"').encode("latin-1"))
    out = tmp_path / "o"
    code, stdout, err = cli(["montecarlo", spec_file, "--out", out], capsys)
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1
    assert err.startswith(f"auvtrack: error: {spec_file}: not UTF-8 text (byte 10)"), err
    assert not out.exists()


def _file_in_the_way(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep")
    return blocker


@pytest.mark.parametrize("argv", [
    ["montecarlo", "{spec}", "--out", "{out}"],
    ["montecarlo", "{spec}", "--out", "{out}", "--replay", "3"],
    ["montecarlo", "{spec}", "--out", "{file}", "--replay", "3"],
    ["sweep", "--scenario", "seed-ct", "--x", "controller.lambda=1,2", "--out", "{out}"],
])
def test_out_under_a_file_is_refused_before_computing(tmp_path, capsys, monkeypatch, argv):
    blocker = _file_in_the_way(tmp_path)
    spec_file = write(tmp_path, SPEC)

    def no_compute(*a, **k):
        raise AssertionError("computed before checking --out")

    for module, name in ((campaign_run, "validate_draws"), (campaign_run, "replay"),
                         (importlib.import_module("auvtrack.campaign.sweep"), "simulate_batch")):
        monkeypatch.setattr(module, name, no_compute)
    out = blocker / "sub"
    code, stdout, err = cli([a.format(spec=spec_file, out=out, file=blocker) for a in argv],
                            capsys)
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("auvtrack: error: --out ") and "is not a directory" in err, err
    assert blocker.read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == \
        ["file", "spec.toml"]


def test_replay_writes_the_run_files_of_that_run(tmp_path, capsys):
    spec_file = write(tmp_path, SPEC)
    out = tmp_path / "o"
    code, stdout, _ = cli(["montecarlo", spec_file, "--out", out, "--replay", "5"], capsys)
    folder = out / "replay-5"
    assert code == 0 and f"wrote {folder}/timeseries.csv" in stdout
    assert sorted(p.name for p in folder.iterdir()) == ["figure.png", "metrics.json",
                                                        "timeseries.csv"]
    metrics = json.loads((folder / "metrics.json").read_text())
    want = replay(load_spec(str(spec_file)), 5)
    assert metrics["scenario"] == "t run 5"
    assert metrics["rms_error_y_L"] == want.metrics["rms_error_y_L"]
    assert (folder / "timeseries.csv").read_text().count("\n") == want.t.size + 1


@pytest.mark.parametrize("x, y, both", [
    ("u=0.9,1.1", "vehicle.coefficients.u=1,1.2", "vehicle.coefficients.u"),
    ("omega=0.5,1", "reference.y.0.omega=1,2", "reference.y.0.omega"),
    ("controller.lambda=3,4", "controller.lambda.0=1,2", "controller.lambda"),
    ("disturbance.fraction=0,0.1", "disturbances.0.fraction=0.2,0.3", "disturbances.0.fraction"),
])
def test_sweep_axes_that_set_one_value_are_refused(tmp_path, capsys, x, y, both):
    out = tmp_path / "s"
    code, stdout, err = cli(["sweep", "--scenario", "seed-ct-dist10", "--x", x, "--y", y,
                             "--out", out], capsys)
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1, err
    assert err == f"auvtrack: error: --x {x.split('=')[0]} and --y {y.split('=')[0]} both set " \
                  f"{both}\n"
    assert not out.exists()


def test_the_spec_docstring_example_is_a_valid_spec():
    from auvtrack.config import spec as spec_module

    block = spec_module.__doc__.split("::\n\n", 1)[1].split("\n\nKeys of", 1)[0]
    spec = from_data(tomllib.loads(textwrap.dedent(block)), "docstring")
    assert (spec.name, spec.runs, spec.chunk_runs, spec.save_every) == ("mc-ct", 1000, 250, 500)
    assert len(spec.uncertain) == 14 and "disturbance.channel" in spec.input_names
    assert spec.failure == (("tail_rms_error_y_L", 0.5),)


def test_dask_local_cluster_gives_the_in_process_results(tmp_path):
    from distributed import Client, LocalCluster

    spec = load_spec(str(write(tmp_path, SPEC)))
    run_campaign(spec, tmp_path / "here", progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        r = run_campaign(spec, tmp_path / "dask", scheduler=client, progress=False)
    assert r.computed_chunks == 3
    xr.testing.assert_identical(results(tmp_path / "here"), results(tmp_path / "dask"))


@pytest.mark.slow
def test_dask_worker_processes_give_the_in_process_results(tmp_path):
    from distributed import LocalCluster

    spec = load_spec(str(write(tmp_path, SPEC)))
    run_campaign(spec, tmp_path / "here", progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        r = run_campaign(spec, tmp_path / "dask", scheduler=cluster.scheduler_address,
                         progress=False)
    assert r.computed_chunks == 3
    xr.testing.assert_identical(results(tmp_path / "here"), results(tmp_path / "dask"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["montecarlo-computed-torque", "montecarlo-adaptive",
                                  "montecarlo-sliding"])
def test_shipped_specs_run(tmp_path, capsys, name):
    code, out, _ = cli(["montecarlo", name, "--runs", "40", "--chunk-runs", "20", "--out",
                        tmp_path / name], capsys)
    assert code == 0 and "40 runs" in out
    ds = results(tmp_path / name)
    assert ds.sizes["run"] == 40 and ds.sizes["input"] == 20


# --- sweeps and progress ----------------------------------------------------------

def test_sweep_writes_a_map_equal_to_single_runs(tmp_path, capsys):
    out = tmp_path / "s"
    code, stdout, _ = cli(["sweep", "--scenario", "seed-ct-dist10", "--set", "settings.t_final=2",
                           "--set", "disturbances.0.t_start=0.5", "--x", "controller.lambda=2:8:3",
                           "--y", "disturbance.fraction=0,2.5",
                           "--metric", "rms_error_y_L", "--out", out], capsys)
    assert code == 0 and "grid points stable" in stdout
    ds = read_netcdf(out / "sweep.nc")
    assert ds["rms_error_y_L"].dims == ("controller.lambda", "disturbance.fraction")
    assert ds["stable"].shape == (3, 2) and not ds["stable"].values.all()
    sc = load_scenario("seed-ct-dist10", ["settings.t_final=2", "disturbances.0.t_start=0.5",
                                          "controller.lambda=8",
                                          "disturbances.0.fraction=2.5"])
    m = simulate(sc).metrics
    assert float(ds["rms_error_y_L"].sel({"controller.lambda": 8.0, "disturbance.fraction": 2.5})) \
        == m["rms_error_y_L"]
    assert (out / "heatmap.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "sweep.csv").read_text().count("\n") == 7
    code, _, err = cli(["sweep", "--scenario", "seed-ct", "--x", "controller.lamda=1:2:2",
                        "--out", tmp_path / "bad"], capsys)
    assert code == 2 and "unknown key 'lamda'" in err and not (tmp_path / "bad").exists()


def test_sweep_over_omega_sets_both_channels(tmp_path, capsys):
    out = tmp_path / "w"
    code, _, _ = cli(["sweep", "--scenario", "seed-ct", "--set", "settings.t_final=1",
                      "--x", "omega=0.5,1.0", "--out", out], capsys)
    assert code == 0
    ds = read_netcdf(out / "sweep.nc")
    sc = load_scenario("seed-ct", ["settings.t_final=1", "reference.y.0.omega=0.5",
                                   "reference.psi.0.omega=0.5"])
    want = simulate(sc).metrics["tail_rms_error_y_L"]
    assert float(ds["tail_rms_error_y_L"].sel(omega=0.5)) == want


class _Stream:
    def __init__(self, tty):
        self.tty, self.text = tty, ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


class _Clock:
    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t


def test_progress_final_line_leaves_resumed_work_out_of_the_rate():
    quiet, now = _Stream(tty=False), _Clock()
    with Progress(100, "mc", stream=quiet, done=20, timer=now) as p:
        now.t += 8.0
        p.advance(40)  # 40 new runs in 8 s: 5 runs/s (the 20 found done are not in the rate)
    line = quiet.text
    assert line.count("\n") == 1 and line.startswith("mc:  60%|")
    assert "60/100 [00:08<00:08,  5.00runs/s]" in line, line
    live = _Stream(tty=True)
    with Progress(10, "sweep", stream=live, interval_s=0.0) as q:
        for _ in range(10):
            q.advance(1)
    assert live.text.count("\r") >= 2 and live.text.endswith("\n")
    assert "10/10" in live.text.split("\r")[-1]


def test_progress_off_a_terminal_logs_a_line_every_interval_of_long_work():
    from auvtrack.engine.progress import LOG_INTERVAL_S
    quiet, now = _Stream(tty=False), _Clock()
    with Progress(100, "mc", stream=quiet, timer=now) as p:
        for _ in range(10):  # 10 pieces of 10 runs, each taking half an interval
            now.t += LOG_INTERVAL_S / 2
            p.advance(10)
    lines = quiet.text.splitlines()
    assert [ln.split("|")[0] for ln in lines] == ["mc:  20%", "mc:  40%", "mc:  60%", "mc:  80%",
                                                  "mc: 100%"]  # 4 logged, then the final line


def test_progress_as_context_ends_the_line_on_interrupt_and_error():
    s = _Stream(tty=False)
    with pytest.raises(KeyboardInterrupt):
        with Progress(10, "mc", stream=s, timer=_Clock()) as p:
            p.advance(3)
            raise KeyboardInterrupt
    assert "3/10" in s.text and s.text.endswith(" (interrupted)\n")
    live = _Stream(tty=True)
    with pytest.raises(ValueError):
        with Progress(10, "mc", stream=live, timer=_Clock()):
            raise ValueError("boom")
    assert "(interrupted)" not in live.text
    quiet = _Stream(tty=False)
    with pytest.raises(ValueError):
        with Progress(10, "mc", stream=quiet):
            raise ValueError("boom")
    assert quiet.text == ""


# --- faults: scheduler, disk, Ctrl-C, size, foreign folders, edited chunks -------

@pytest.mark.parametrize("scheduler, message", [
    ("foo", "--scheduler foo: cannot connect"),
    ("tcp://127.0.0.1:9", "--scheduler tcp://127.0.0.1:9: cannot connect"),
])
def test_a_bad_scheduler_writes_nothing(tmp_path, capsys, monkeypatch, scheduler, message):
    monkeypatch.setattr(campaign_run, "CONNECT_TIMEOUT", "1s")
    spec_file = write(tmp_path, SPEC)
    new = tmp_path / "new"
    code, stdout, err = cli(["montecarlo", spec_file, "--out", new, "--scheduler", scheduler],
                            capsys)
    assert code == 2 and stdout == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"auvtrack: error: {message}") and not new.exists()
    old = tmp_path / "old"  # a campaign's own folder is left exactly as it was
    code, _, err = cli(["montecarlo", spec_file, "--out", old, "--runs", "8"], capsys)
    assert code == 0, err
    before = {p: p.stat().st_mtime_ns for p in old.rglob("*")}
    code, _, err = cli(["montecarlo", spec_file, "--out", old, "--runs", "8",
                        "--scheduler", scheduler], capsys)
    assert code == 2 and message in err
    assert {p: p.stat().st_mtime_ns for p in old.rglob("*")} == before


@pytest.fixture
def not_a_scheduler():
    """tcp://HOST:PORT of a server that answers anything but Dask's protocol (an HTTP
    reply, read by Dask as a frame length of exabytes)."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))

    def answer():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:  # closed: the test is over
                return
            with conn:
                conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n" * 4)

    threading.Thread(target=answer, daemon=True).start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()


def test_a_server_that_is_no_scheduler_is_one_line(tmp_path, capsys, monkeypatch,
                                                    not_a_scheduler):
    monkeypatch.setattr(campaign_run, "CONNECT_TIMEOUT", "2s")
    new = tmp_path / "new"
    code, stdout, err = cli(["montecarlo", write(tmp_path, SPEC), "--out", new,
                             "--scheduler", not_a_scheduler], capsys)
    assert (code, stdout) == (2, "") and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"auvtrack: error: --scheduler {not_a_scheduler}: cannot connect")
    assert not new.exists()


def test_a_campaign_that_cannot_finish_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """Refused before any work: no drawn input is checked and no chunk computed (how long
    the refusal takes is measured in bench/bench_refusals.py)."""
    work = []

    def no_work(name):
        def refuse(*args, **kwargs):
            work.append(name)
            raise RuntimeError(f"{name} ran before the refusal")
        return refuse

    for name in ("validate_draws", "compute_chunk"):
        monkeypatch.setattr(campaign_run, name, no_work(name))
    spec_file = write(tmp_path, SPEC)
    code, _, err = cli(["montecarlo", spec_file, "--runs", "100000000000", "--out",
                        tmp_path / "o"], capsys)
    assert work == []
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "100,000,000,000 runs of 2,000 steps would take at least" in err and "days" in err
    assert not (tmp_path / "o").exists()
    spec = load_spec(str(spec_file), runs=10**8)  # 5 samples of 13 signals a run
    with pytest.raises(ConfigError, match=r"100,000,000 runs of \d{3} bytes of results each "
                                          r"would need \d\d\.\d GB, more than half"):
        campaign_run.check_feasible(spec, 2)


def test_out_holding_other_files_or_another_campaign_is_refused(tmp_path, capsys):
    spec_file = write(tmp_path, SPEC)
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = cli(["montecarlo", spec_file, "--out", out, "--runs", "8"], capsys)
    assert code == 2 and "holds 'notes.txt', which is not a file of a campaign" in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    (out / "notes.txt").unlink()
    assert cli(["montecarlo", spec_file, "--out", out, "--runs", "8"], capsys)[0] == 0
    other = write(tmp_path, SPEC.replace("seed = 7", "seed = 8"), "other.toml")
    code, _, err = cli(["montecarlo", other, "--out", out, "--runs", "8"], capsys)
    assert code == 2 and "belongs to another campaign" in err


def test_a_chunk_edited_into_another_valid_file_is_recomputed(tmp_path):
    spec = load_spec(str(write(tmp_path, SPEC)))
    out = tmp_path / "o"
    first = run_campaign(spec, out, progress=False).results
    path = out / "chunks" / "runs-0000008-0000016.nc"
    ds = read_netcdf(path)
    ds["metrics"][:, list(ds["metric"].values).index("rms_error_y_L")] = 0.0  # still a
    # valid chunk of this campaign, other numbers
    ds.to_netcdf(path)
    with pytest.warns(UserWarning, match="changed since it was written"):
        again = run_campaign(spec, out, progress=False)
    assert (again.computed_chunks, again.reused_chunks) == (1, 2)
    xr.testing.assert_identical(again.results, first)


def test_a_campaign_does_not_resume_across_noise_stream_versions(tmp_path, capsys):
    spec_file = write(tmp_path, SPEC)
    out = tmp_path / "o"
    assert cli(["montecarlo", spec_file, "--out", out, "--runs", "8"], capsys)[0] == 0
    record = json.loads((out / "spec.json").read_text())
    assert record["provenance"]["noise_stream_version"] == NOISE_STREAM_VERSION
    record["provenance"]["noise_stream_version"] = NOISE_STREAM_VERSION + 7
    (out / "spec.json").write_text(json.dumps(record))
    code, _, err = cli(["montecarlo", spec_file, "--out", out, "--runs", "16"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"computed with noise stream version {NOISE_STREAM_VERSION + 7}, this auvtrack " \
           f"draws version {NOISE_STREAM_VERSION}; a campaign cannot resume" in err


def test_outputs_record_provenance_and_hold_no_nan(tmp_path):
    spec = load_spec(str(write(tmp_path, SPEC)))
    out = tmp_path / "o"
    run_campaign(spec, out, progress=False)
    want = {"auvtrack_version": auvtrack.__version__, "numba_version": numba.__version__,
            "noise_stream_version": NOISE_STREAM_VERSION, "input_sha256": spec.sha256}
    attrs = results(out).attrs
    assert {k: attrs[k] for k in want} == want
    for name in ("aggregate.json", "summary.csv-metadata.json"):
        record = json.loads((out / name).read_text(),
                            parse_constant=lambda c: pytest.fail(f"{name} holds {c}"))
        assert {k: record["provenance"][k] for k in want} == want
    meta = json.loads((out / "summary.csv-metadata.json").read_text())
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert [c["name"] for c in meta["tableSchema"]["columns"]] == header
    units = {c["name"]: c.get("units") for c in meta["tableSchema"]["columns"]}
    assert units["rms_error_psi_deg"] == "degree" and units["rms_error_y_L"] == "1"
    text = (out / "summary.csv").read_text().lower()
    assert "nan" not in text and "inf" not in text


def test_results_follow_the_cf_conventions(tmp_path):
    cf_xarray = pytest.importorskip("cf_xarray")
    spec = load_spec(str(write(tmp_path, SPEC)))
    run_campaign(spec, tmp_path / "o", progress=False)
    ds = results(tmp_path / "o")
    assert ds.attrs["Conventions"] == "CF-1.10" and cf_xarray.__version__
    for name, var in ds.variables.items():
        assert var.attrs.get("long_name"), name
        if var.dtype.kind in "fiub" and "flag_values" not in var.attrs:
            assert var.attrs["units"] in ("1", "degree"), name  # UDUNITS, T described
            assert "T" not in var.attrs["units"]
        assert "standard_name" not in var.attrs, name
    assert "T = L/U" in ds["time"].attrs["long_name"] and "T = L/U" in ds["t_end_T"].attrs[
        "long_name"]
    assert ds.cf.axes["T"] == ["time"]
    assert "degrees per T" in ds["r_deg_per_T"].attrs["long_name"]
    stable = (ds["status"].cf == "stable").values
    np.testing.assert_array_equal(stable, ds["verdict"].values == "stable")
    assert ds["status"].cf.is_flag_variable and ds["failed"].cf.is_flag_variable
    import netCDF4
    with netCDF4.Dataset(tmp_path / "o" / "results.nc") as nc:
        assert math.isnan(nc["y_L"]._FillValue) and math.isnan(nc["rms_error_y_L"]._FillValue)
    ended = np.isnan(ds["y_L"].values)
    assert (ended == np.isnan(ds["psi_deg"].values)).all()


@pytest.fixture
def small_disk(tmp_path):
    """A 600 kB tmpfs (needs root; skipped where mounting is not permitted)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(disk)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_sweep_refuses_a_folder_holding_other_files_and_replaces_its_own(tmp_path, capsys):
    out = tmp_path / "map"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    argv = ["sweep", "--scenario", "seed-ct", "--set", "settings.t_final=1", "--x",
            "controller.lambda=1:2:2", "--no-progress", "--out", out]
    code, stdout, err = cli(argv, capsys)
    assert (code, stdout) == (2, "") and "holds 'notes.txt'" in err, err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    (out / "notes.txt").unlink()
    for _ in range(2):  # a sweep's own folder is written again
        code, stdout, err = cli(argv, capsys)
        assert code == 0, err
        assert sorted(p.name for p in out.iterdir()) == ["heatmap.png", "sweep.csv", "sweep.nc"]


def test_a_full_disk_is_one_line_for_run_and_sweep_and_keeps_previous_results(
        tmp_path, capsys, small_disk):
    previous = small_disk / "prev"
    previous.mkdir()
    (previous / "metrics.json").write_text("{}")
    (small_disk / "fill").write_bytes(b"\0" * 560_000)
    for argv, out in ((["run", "--scenario", "seed-ct", "--set", "settings.t_final=200"], "r"),
                      (["sweep", "--scenario", "seed-ct", "--x", "controller.lambda=1:10:200",
                        "--no-progress"], "s")):
        code, stdout, err = cli([*argv, "--out", small_disk / out], capsys)
        assert (code, stdout) == (1, "") and "Traceback" not in err, err
        line = err.strip().splitlines()[-1]  # after the sweep's progress bar
        assert line.startswith(f"auvtrack: error: the disk is full at {small_disk}"), err
        assert sorted(p.name for p in small_disk.iterdir()) == ["fill", "prev"]
    code, _, err = cli(["run", "--scenario", "seed-ct", "--set", "settings.t_final=200",
                        "--out", previous], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert [p.name for p in previous.iterdir()] == ["metrics.json"]
    assert (previous / "metrics.json").read_text() == "{}"
    assert not list(small_disk.rglob("*.part"))


def test_a_full_disk_is_one_line_and_the_campaign_resumes(tmp_path, capsys, small_disk):
    text = SPEC.replace("runs = 24", "runs = 200").replace("chunk_runs = 8", "chunk_runs = 20") \
        .replace("series_interval_T = 0.5", "series_interval_T = 0.01")
    spec_file = write(tmp_path, text)
    out = small_disk / "mc"
    code, stdout, err = cli(["montecarlo", spec_file, "--out", out], capsys)
    assert code == 1 and stdout == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"auvtrack: error: the disk is full at {out}") and \
        "run the same command again to resume" in err and "auvtrack montecarlo" in err
    kept = sorted((out / "chunks").glob("runs-*.nc"))
    assert 1 <= len(kept) < 10 and not list(small_disk.rglob("*.part"))
    assert all(store.chunk_intact(p) or not store.hash_path(p).exists() for p in kept)
    big = tmp_path / "big"
    shutil.copytree(out, big)
    spec = load_spec(str(spec_file))
    resumed = run_campaign(spec, big, progress=False)
    assert resumed.reused_chunks >= len(kept) - 1 and resumed.computed_chunks >= 1
    whole = run_campaign(spec, tmp_path / "whole", progress=False)
    xr.testing.assert_identical(results(big), results(tmp_path / "whole"))


def _wait_for(predicate, proc, seconds=120.0):
    deadline = time.monotonic() + seconds
    while not predicate():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.01)


@pytest.mark.slow  # repeats the Ctrl-C of test_ctrl_c_keeps_finished_chunks_and_says_how_to_resume
def test_sigint_stops_a_campaign_within_a_second_every_time(tmp_path):
    from filelock import FileLock

    spec_file = write(tmp_path, LONG_SPEC)
    out = tmp_path / "o"
    chunks_dir = out / "chunks"
    for attempt in range(3):
        n = len(list(chunks_dir.glob("runs-*.nc")))
        proc = subprocess.Popen([sys.executable, "-c", CLI, "montecarlo", str(spec_file),
                                 "--out", str(out), "--workers", "1", "--no-progress"],
                                stderr=subprocess.PIPE)
        _wait_for(lambda: len(list(chunks_dir.glob("runs-*.nc"))) >= n + 1 + attempt, proc)
        time.sleep(0.03 * attempt)  # at another moment of the chunk each time
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
        took = time.monotonic() - t0
        err = proc.stderr.read().decode()
        assert proc.returncode == 130 and took < STOP_DEADLINE_S, (attempt, took, err)
        assert f"Resume with: auvtrack montecarlo {spec_file} --out {out}" in err
        assert not [p for p in out.rglob("*") if p.name.endswith(".part")]
        with FileLock(out / ".lock", timeout=0):
            pass  # released
    resumed = run_campaign(load_spec(str(spec_file)), out, progress=False)
    assert resumed.computed_chunks + resumed.reused_chunks == 50
    assert resumed.reused_chunks >= 3


def test_sigint_stops_a_sweep_within_a_second(tmp_path):
    import threading

    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-c", CLI, "sweep", "--scenario", "seed-ct",
                             "--x", "controller.lambda=1:10:3000", "--out", str(out),
                             "--progress", "--workers", "1"], stderr=subprocess.PIPE)
    seen = []
    reader = threading.Thread(target=lambda: seen.append(proc.stderr.read(8)), daemon=True)
    reader.start()
    _wait_for(lambda: bool(seen), proc)
    time.sleep(0.5)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    took = time.monotonic() - t0
    rest = proc.stderr.read().decode()
    assert proc.returncode == 130 and took < STOP_DEADLINE_S, (took, rest)
    assert "auvtrack: interrupted; the sweep wrote nothing" in rest and not out.exists()


def test_a_campaign_begun_before_a_module_moved_is_refused_on_resume(tmp_path, capsys):
    """The code fingerprint names module paths: the same source under another layout is
    other code, and its chunks are refused in one line, neither recomputed nor mixed."""
    import shutil

    from auvtrack.campaign import chunks, store

    package = Path(chunks.__file__).resolve().parents[1]
    moved = tmp_path / "auvtrack"
    shutil.copytree(package, moved, ignore=shutil.ignore_patterns("__pycache__", "data"))
    (moved / "engine" / "simulate.py").rename(moved / "engine" / "simulation.py")
    old_code = chunks.source_fingerprint(moved)
    assert chunks.source_fingerprint(package) == chunks.code_fingerprint() != old_code

    spec_file = write(tmp_path, SPEC)
    out = tmp_path / "o"
    assert cli(["montecarlo", spec_file, "--out", out, "--runs", "8"], capsys)[0] == 0
    for path in sorted((out / "chunks").glob("runs-*.nc")):
        ds = store.read_netcdf(path)
        ds.attrs["code_fingerprint"] = old_code  # as the code before the move wrote it
        path.unlink()
        store.write_chunk(path, ds)
    before = {p.name: p.read_bytes() for p in (out / "chunks").iterdir()}
    code, _, err = cli(["montecarlo", spec_file, "--out", out, "--runs", "16"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"computed by other simulator code (fingerprint {old_code}" in err
    assert {p.name: p.read_bytes() for p in (out / "chunks").iterdir()} == before
