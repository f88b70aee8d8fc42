"""The multivariate normal of Monte Carlo specs: correlated draws with the stated covariance,
reproducible by seed, one-line errors, and a spec with one runs under ``auvtrack montecarlo``."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy import stats

from auvtrack.campaign.store import read_netcdf
from auvtrack.cli import main
from auvtrack.config.spec import from_data, load_spec
from auvtrack.schema import ConfigError

KEYS = ["coefficients.Y_v", "coefficients.N_r", "coefficients.N_delta_s"]
MEAN = [-0.11, -0.004, -0.0035]
SD = np.array([0.01, 0.0004, 0.0003])
CORR = np.array([[1.0, 0.8, -0.3], [0.8, 1.0, -0.6], [-0.3, -0.6, 1.0]])
COV = (CORR * np.outer(SD, SD)).tolist()


def spec_data(**joint):
    table = copy.deepcopy({"dist": "mvnormal", "keys": KEYS, "mean": MEAN, "cov": COV, **joint})
    return {"scenario": "seed-ct", "set": ["settings.t_final=2"], "runs": 8, "seed": 11,
            "uncertain": {"identified": table,
                          "u": {"dist": "uniform", "low": 0.9, "high": 1.1}}}


def drawn(spec, runs):
    d = spec.draw(runs)
    return np.array([d[k] for k in KEYS])


def test_sample_covariance_converges_to_the_stated_one():
    """n draws: each sample covariance entry S_ij has standard deviation
    sqrt((Σ_ij² + Σ_ii Σ_jj)/(n - 1)) (Wishart), each sample mean σ_i/√n; all within 4.5 of
    them (a false alarm about 1 in 10⁴ for the nine numbers). The whitened draws
    C⁻¹(x - μ) are independent N(0, 1): Kolmogorov-Smirnov, and their correlations within
    4.5/√n of zero."""
    spec = from_data(spec_data(), "t")
    n = 40_000
    x = drawn(spec, np.arange(n))
    S = np.cov(x)
    Sigma = np.array(COV)
    sd_S = np.sqrt((Sigma ** 2 + np.outer(np.diag(Sigma), np.diag(Sigma))) / (n - 1))
    assert np.all(np.abs(S - Sigma) < 4.5 * sd_S), (S - Sigma) / sd_S
    assert np.all(np.abs(x.mean(1) - MEAN) < 4.5 * SD / math.sqrt(n))
    z = np.linalg.solve(np.linalg.cholesky(Sigma), x - np.array(MEAN)[:, None])
    for row in z:
        assert stats.kstest(row, "norm").pvalue > 1e-3
    R = np.corrcoef(z)
    assert np.all(np.abs(R - np.eye(3)) < 4.5 / math.sqrt(n))
    # the correlations are there: independent draws would have |r| < 0.03 here
    assert np.corrcoef(x)[0, 1] == pytest.approx(0.8, abs=4.5 * (1 - 0.64) / math.sqrt(n))


def test_draws_are_reproducible_by_seed_whatever_the_chunks_and_other_inputs():
    spec = from_data(spec_data(), "t")
    all_runs = drawn(spec, np.arange(100))
    assert np.array_equal(drawn(spec, np.arange(40, 60)), all_runs[:, 40:60])  # by run index
    assert np.array_equal(drawn(from_data(spec_data(), "t"), np.arange(100)), all_runs)
    other = spec_data()
    del other["uncertain"]["u"]  # another input leaves these draws as they were
    other["uncertain"]["initial.psi_deg"] = {"dist": "normal", "mean": 0.0, "std": 5.0}
    assert np.array_equal(drawn(from_data(other, "t"), np.arange(100)), all_runs)
    assert not np.any(drawn(spec.with_options(seed=12), np.arange(100)) == all_runs)
    # a drawn value is the run's plant
    sc = spec.scenarios(np.array([7]))[0]
    assert sc.vehicle.coefficients.N_r == all_runs[1, 7]
    assert sc.vehicle.coefficients.Y_v == all_runs[0, 7]


def test_the_mean_defaults_to_the_base_values():
    data = spec_data()
    del data["uncertain"]["identified"]["mean"]
    spec = from_data(data, "t")
    c = spec.base.vehicle.coefficients
    x = drawn(spec, np.arange(20_000))
    base = np.array([c.Y_v, c.N_r, c.N_delta_s])
    assert np.all(np.abs(x.mean(1) - base) < 4.5 * SD / math.sqrt(x.shape[1]))


def _bad(change):
    data = spec_data()
    table = data["uncertain"]["identified"]
    change(data, table)
    return data


@pytest.mark.parametrize("change, words", [
    (lambda d, t: t["cov"][0].__setitem__(1, t["cov"][0][1] * 1.5), "cov is not symmetric"),
    (lambda d, t: t.update(cov=(np.diag([1e-4, 1e-6, 1e-6]) + 1e-4 * (np.ones((3, 3)) - np.eye(3))).tolist()),
     "cov is not positive definite"),
    (lambda d, t: t.update(cov=[[1e-4, 0.0], [0.0, 1e-6]]), "cov must be a 3×3 matrix"),
    (lambda d, t: t["cov"].__setitem__(2, [0.0, 1e-6]), "cov row 3 must be a list of 3"),
    (lambda d, t: t.update(mean=[0.0, 0.0]), "mean must be a list of 3 finite numbers"),
    (lambda d, t: t.update(mean=[0.0, math.inf, 0.0]), "mean must be a list of 3 finite"),
    (lambda d, t: t.update(std=[1.0]), "unknown key 'std' for dist = 'mvnormal'"),
    (lambda d, t: t.update(keys=[*KEYS[:2], "coefficients.Q_r"]), "unknown key 'Q_r'"),
    (lambda d, t: t.update(keys=[KEYS[0], KEYS[0], KEYS[1]]), "names 'coefficients.Y_v' twice"),
    (lambda d, t: t.update(keys=[]), "keys must be a non-empty list"),
    (lambda d, t: d["uncertain"].update({"coefficients.N_r": {"dist": "normal", "rel_std": 0.1}}),
     "coefficients.N_r is drawn twice"),
    (lambda d, t: d["uncertain"].update({"vehicle.coefficients.N_r":
                                         {"dist": "normal", "rel_std": 0.1}}), "both set"),
    (lambda d, t: d["uncertain"].update({"x": {"dist": "mvnormal"}}), "[uncertain.x]: keys must"),
    (lambda d, t: d["uncertain"].update({"initial": {"psi_deg": dict(t)}}), "is drawn twice"),
])
def test_bad_joint_tables_are_one_line_errors(change, words):
    with pytest.raises(ConfigError) as e:
        from_data(_bad(change), "spec.toml")
    msg = str(e.value)
    assert words in msg and "\n" not in msg and msg.startswith("spec.toml: [uncertain"), msg


def test_a_group_is_overridden_by_the_joint_quantities():
    data = spec_data()
    data["uncertain"]["coefficients.hydrodynamic"] = {"dist": "normal", "rel_std": 0.05}
    spec = from_data(data, "t")
    kinds = {u.key: type(u.dist).__name__ for u in spec.uncertain}
    assert kinds["coefficients.N_r"] == "Component" and kinds["coefficients.Y_r"] == "Normal"


SPEC_TOML = """
name = "mvn"
scenario = "seed-ct"
set = ["settings.t_final=2"]
runs = 6
seed = 5
chunk_runs = 3

[uncertain.identified]
dist = "mvnormal"
keys = ["coefficients.Y_v", "coefficients.N_r", "coefficients.N_delta_s"]
mean = [-0.11, -0.004, -0.0035]
cov = [[1e-4, 3.2e-6, -9e-7], [3.2e-6, 1.6e-7, -7.2e-8], [-9e-7, -7.2e-8, 9e-8]]
"""


def test_a_spec_with_a_multivariate_normal_runs_under_montecarlo(tmp_path, capsys):
    from auvtrack.campaign import replay

    path = tmp_path / "spec.toml"
    path.write_text(SPEC_TOML)
    spec = load_spec(str(path))
    assert np.allclose(np.array(spec.uncertain[0].dist.joint.cov), np.array(COV))
    out = tmp_path / "mc"
    assert main(["montecarlo", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    ds = read_netcdf(out / "results.nc")
    x = drawn(spec, np.arange(6))
    for i, k in enumerate(KEYS):
        assert np.array_equal(ds[f"input_{k}"].values, x[i])
    r = replay(spec, 4)  # the campaign's run is the scenario of its drawn plant
    assert r.metrics["rms_error_y_L"] == float(ds["rms_error_y_L"].sel(run=4))
    assert spec.scenarios(np.array([4]))[0].vehicle.coefficients.N_r == x[1, 4]
    # the spec's canonical content holds the joint table (its hash follows the covariance)
    changed = copy.deepcopy(spec.data)
    changed["uncertain"]["identified"]["cov"][0][0] = 2e-4
    assert from_data(changed, "t").hash != spec.hash
