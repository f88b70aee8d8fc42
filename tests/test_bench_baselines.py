"""The C loops the benchmarks measure auvtrack against compute the same closed loop.

``bench/closed_loop_adaptive_batch.c`` follows the kernels' order of operations, so its run
0 ends bit for bit where ``simulate`` does; ``bench/closed_loop_batch.c`` (seed §4.1, its
own order of operations) agrees to rounding.
"""
import shutil
import subprocess
from pathlib import Path

import pytest

from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate

BENCH = Path(__file__).resolve().parents[1] / "bench"
GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="needs gcc")
N_STEPS = 2000


def _c_final(source: str, tmp_path) -> tuple[float, float]:
    exe = tmp_path / Path(source).stem
    subprocess.run([GCC, "-O3", "-o", str(exe), str(BENCH / source), "-lm"], check=True)
    out = subprocess.run([str(exe), "1e-3", str(N_STEPS), "3", "1"], capture_output=True,
                         text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def _auvtrack_final(name: str) -> tuple[float, float]:
    sc = load_scenario(name, [f"settings.t_final={N_STEPS * 1e-3}", "settings.dt=0.001",
                              f"settings.save_every={N_STEPS}", "initial.psi_deg=30.0"])
    x = simulate(sc).plant_states[-1]
    return x[1], x[2]


@pytest.mark.filterwarnings("ignore:adaptive gains violate the SPR condition")  # the seed's gains
def test_c_adaptive_loop_ends_bit_for_bit_where_simulate_ends(tmp_path):
    assert _c_final("closed_loop_adaptive_batch.c", tmp_path) == _auvtrack_final("seed-adaptive")


def test_c_computed_torque_loop_agrees_with_simulate_to_rounding(tmp_path):
    (y_c, psi_c), (y, psi) = _c_final("closed_loop_batch.c", tmp_path), _auvtrack_final("seed-ct")
    assert abs(y_c - y) < 1e-12 and abs(psi_c - psi) < 1e-12
    assert abs(y) > 0.1  # the runs went somewhere: not a comparison of initial states
