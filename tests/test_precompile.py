"""Compiling ahead (``auvtrack.engine.precompile``): after it, runs and batches of the
scenarios compile nothing more, and give the numbers of a process that did not precompile,
bit for bit. Evidence from numba's counters, not from timings."""
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

RUN = '''
import json, sys, warnings
from auvtrack.core import sim
from auvtrack.engine.precompile import precompile
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate
from auvtrack.engine.batch import simulate_batch
warnings.simplefilter("ignore")
names = ["seed-ct", "seed-sliding", "path-straight-los"]
scenarios = [load_scenario(n, ["settings.t_final=0.2"]) for n in names]
laws = precompile(scenarios) if sys.argv[1] == "precompile" else 0
loops = (sim.GENERIC_LOOP.single, sim.GENERIC_LOOP.rows)
def count():
    return sum(sum(d.stats.cache_misses.values()) + sum(d.stats.cache_hits.values())
               for d in loops)
before = count()
ys = [simulate(sc).plant_states[-1].tolist() for sc in scenarios]
batch = [m["rms_error_y_L"] for m in simulate_batch(scenarios, loop="generic").metrics]
print(json.dumps({"laws": laws, "loaded_in_runs": count() - before, "ys": ys, "batch": batch}))
'''


def run(tmp_path, mode, cache=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    if cache is not None:  # else the package's own cache
        env["AUVTRACK_CACHE_DIR"] = str(tmp_path / cache)
    out = subprocess.run([sys.executable, "-c", RUN, mode], env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_after_precompile_the_runs_compile_and_load_nothing_and_agree(tmp_path):
    """Three scenarios, three laws (computed torque, sliding, heading-only computed torque on
    a path): precompile counts 3; the runs and the batch after it neither compile nor load
    a loop, and give a plain process's numbers bit for bit."""
    ahead = run(tmp_path, "precompile")
    plain = run(tmp_path, "plain")
    assert ahead["laws"] == 3 and ahead["loaded_in_runs"] == 0
    assert plain["loaded_in_runs"] > 0
    assert ahead["ys"] == plain["ys"] and ahead["batch"] == plain["batch"]
