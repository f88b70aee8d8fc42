"""Campaigns and sweeps in SI: the normalized results scaled by L and T = L/U, to 1e-12."""
import csv
import json

import numpy as np
import pytest

from auvtrack import load_spec, run_campaign
from auvtrack.campaign.store import read_netcdf
from auvtrack.cli import main
from auvtrack.model.vehicle import load_vehicle

V = load_vehicle("seed-physical")
L, T = V.length_m, V.time_unit_s
U = V.speed_m_per_s

SPEC = """
name = "si"
scenario = "seed-ct-dist10"
set = ['vehicle="seed-physical"', "controller.lambda=1", "reference.y.0.omega=0.2",
       "reference.psi.0.omega=0.2", "reference.psi.0.amplitude_rad=0.4",
       "initial.psi_deg=22.918311805232928", "rudders.limit_deg=30", "settings.t_final=3",
       "disturbances.0.fraction=0.02", "disturbances.0.max_input_deg=30"]
runs = 12
seed = 3
chunk_runs = 6
series_interval_T = 0.5

[failure]
tail_max_error_y_L = 0.004

[uncertain]
initial.y = {dist = "normal", mean = 0.0, std = 0.05}
current.speed_U = {dist = "uniform", low = 0.0, high = 0.03}
current.direction_deg = {dist = "uniform", low = 0.0, high = 360.0}
disturbance.t_start = {dist = "uniform", low = 0.5, high = 2.0}
disturbance.channel = {dist = "choice", values = ["bow", "stern"]}
"""

# Normalized name → (SI name, factor) of what a campaign writes.
EXPECTED = {"t_end_T": ("t_end_s", T), "rms_error_y_L": ("rms_error_y_m", L),
            "y_L": ("y_m", L), "v_U": ("v_m_per_s", U), "r_deg_per_T": ("r_deg_per_s", 1 / T),
            "rms_error_psi_deg": ("rms_error_psi_deg", 1.0),
            "input_initial.y": ("input_initial.y", L),
            "input_current.speed_U": ("input_current.speed_m_per_s", U),
            "input_disturbance.t_start": ("input_disturbance.t_start", T),
            "input_current.direction_deg": ("input_current.direction_deg", 1.0)}


def close(a, b, err=""):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.nanmax(np.abs(b)) if np.isfinite(b).any() else 1.0
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * (scale or 1.0), err_msg=err)


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory):
    d = tmp_path_factory.mktemp("si")
    (d / "spec.toml").write_text(SPEC)
    spec = load_spec(str(d / "spec.toml"))
    norm = run_campaign(spec, d / "n", progress=False)
    assert main(["montecarlo", str(d / "spec.toml"), "--units", "si", "--out", str(d / "s"),
                 "--no-progress"]) == 0
    return d, norm


def test_si_campaign_is_the_normalized_campaign_scaled(campaigns):
    d, norm = campaigns
    n, s = read_netcdf(d / "n" / "results.nc"), read_netcdf(d / "s" / "results.nc")
    assert n.attrs["units"] == "normalized" and s.attrs["units"] == "si"
    assert s.attrs["length_m"] == L and s.attrs["speed_m_per_s"] == U
    assert 0 < int(n["failed"].sum()) < 12  # failures and passes: drivers are defined
    for name, (new, f) in EXPECTED.items():
        close(s[new].values, n[name].values * f, name)
    close(s["time"].values, n["time"].values * T, "time")
    assert s["time"].attrs["units"] == "s" and s["y_m"].attrs["units"] == "m"
    assert s["v_m_per_s"].attrs["units"] == "m s-1"
    assert s["r_deg_per_s"].attrs["units"] == "degree s-1"
    assert s["input_current.speed_m_per_s"].attrs["units"] == "m s-1"
    assert "metres" in s["rms_error_y_m"].attrs["long_name"]
    assert set(s["input"].values) == {"initial.y", "current.speed_m_per_s", "current.direction_deg",
                                      "disturbance.t_start", "disturbance.channel"}
    np.testing.assert_array_equal(s["failed"].values, n["failed"].values)
    assert not any(k.endswith(("_L", "_U", "_T")) for k in s.variables)
    assert json.loads(s.attrs["failure"]) == {"tail_max_error_y_m": pytest.approx(0.004 * L)}


def test_si_summary_and_aggregate_are_scaled(campaigns):
    d, _ = campaigns
    rows = {u: list(csv.DictReader(open(d / u / "summary.csv"))) for u in ("n", "s")}
    for a, b in zip(rows["n"], rows["s"]):
        assert float(b["rms_error_y_m"]) == pytest.approx(float(a["rms_error_y_L"]) * L, rel=1e-10)
        assert float(b["current.speed_m_per_s"]) == pytest.approx(
            float(a["current.speed_U"]) * U, rel=1e-10)
        assert b["disturbance.channel"] == a["disturbance.channel"]
    meta = json.loads((d / "s" / "summary.csv-metadata.json").read_text())
    units = {c["name"]: c.get("units") for c in meta["tableSchema"]["columns"]}
    assert units["t_end_s"] == "s" and units["initial.y"] == "m"
    an, as_ = (json.loads((d / u / "aggregate.json").read_text()) for u in ("n", "s"))
    assert (an["units"], as_["units"]) == ("normalized", "si")
    assert as_["failure_rate"] == an["failure_rate"]
    pn, ps = an["performance_over_non_failed_runs"], as_["performance_over_non_failed_runs"]
    for q in ("q05", "q50", "q95", "cvar95", "mean", "max"):
        close(ps["rms_error_y_m"][q], pn["rms_error_y_L"][q] * L, q)
        close(ps["max_abs_rudder_cmd_deg"][q], pn["max_abs_rudder_cmd_deg"][q], q)
    dn = {x["input"]: x for x in an["failure_drivers"]}
    ds = {x["input"]: x for x in as_["failure_drivers"]}
    assert ds["current.speed_m_per_s"]["strength"] == dn["current.speed_U"]["strength"]
    close(ds["current.speed_m_per_s"]["mean_failed"], dn["current.speed_U"]["mean_failed"] * U)
    assert as_["failure_definition"]["tail_max_error_y_m"] == pytest.approx(0.004 * L)
    worst = as_["worst_runs"][0]
    assert "t_end_s" in worst and "rms_error_y_m" in worst
    assert (d / "s" / "figure.png").read_bytes()[:4] == b"\x89PNG"


def test_sweep_in_si_reads_and_writes_si(tmp_path, capsys):
    """A sweep of the current's speed against λ: SI axes and metrics are the normalized
    sweep's scaled; on an SI scenario the axis is given in m/s."""
    base = ["--scenario", "seed-ct", "--set", "settings.t_final=1", "--set",
            'vehicle="seed-physical"', "--set", "current.direction_deg=90", "--set",
            "current.velocity=\"ground\"", "--x", "controller.lambda=2,4", "--no-progress"]
    assert main(["sweep", *base, "--y", "current.speed_U=0,0.02", "--out",
                 str(tmp_path / "n")]) == 0
    assert main(["sweep", *base, "--y", "current.speed_U=0,0.02", "--units", "si",
                 "--metric", "rms_error_y_m", "--out", str(tmp_path / "s")]) == 0
    n, s = read_netcdf(tmp_path / "n" / "sweep.nc"), read_netcdf(tmp_path / "s" / "sweep.nc")
    assert s["rms_error_y_m"].dims == ("controller.lambda", "current.speed_m_per_s")
    close(s["current.speed_m_per_s"].values, [0.0, 0.02 * U])
    close(s["rms_error_y_m"].values, n["rms_error_y_L"].values * L)
    close(s["t_end_s"].values, n["t_end_T"].values * T)
    assert s.attrs["heatmap_metric"] == "rms_error_y_m"
    assert s["rms_error_y_m"].attrs["units"] == "m"
    header = (tmp_path / "s" / "sweep.csv").read_text().splitlines()[0]
    assert header.startswith("controller.lambda,current.speed_m_per_s,verdict,t_end_s")
    # the current matters here (ground-track sway velocity): the comparison is not trivial
    assert float(n["rms_error_y_L"][0, 1]) != float(n["rms_error_y_L"][0, 0])
    si_scenario = tmp_path / "si.toml"
    si_scenario.write_text('name = "si"\nvehicle = "seed-physical"\n'
                           '[controller]\nkind = "computed_torque"\nlambda = 1.0\n'
                           f'[settings]\nunits = "si"\ndt = {0.001 * T!r}\nt_final = {T!r}\n')
    assert main(["sweep", "--scenario", str(si_scenario), "--x",
                 "current.speed_m_per_s=0,0.03", "--no-progress", "--out",
                 str(tmp_path / "f")]) == 0
    f = read_netcdf(tmp_path / "f" / "sweep.nc")
    close(f["current.speed_m_per_s"].values, [0.0, 0.03])
    assert main(["sweep", "--scenario", str(si_scenario), "--x", "current.speed_U=0,0.02",
                 "--no-progress", "--out", str(tmp_path / "g")]) == 2
    assert "give current.speed_m_per_s" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()
