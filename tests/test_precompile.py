"""Compiling the loops in two processes into one disk cache (``auvtrack.engine.precompile``):
what the helper compiled is loaded (not compiled again) by the caller, with bit-for-bit the
same results, and the helper does not outlive its parent. Evidence from numba's counters,
not from timings."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

RUN = '''
import json, sys, warnings
from auvtrack.core import sim
from auvtrack.engine.precompile import precompile
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate
warnings.simplefilter("ignore")
names = ["seed-ct", "seed-sliding"]
scenarios = [load_scenario(n, ["settings.t_final=0.2"]) for n in names]
from auvtrack.engine.batch import simulate_batch
if sys.argv[1] == "precompile":
    precompile(scenarios)
loops = (sim.GENERIC_LOOP.single, sim.GENERIC_LOOP.rows)
def count(what):
    return [sum(getattr(d.stats, what).values()) for d in loops]
after = count("cache_misses")
ys = [simulate(sc).plant_states[-1].tolist() for sc in scenarios]
batch = [m["rms_error_y_L"] for m in simulate_batch(scenarios, loop="generic").metrics]
print(json.dumps({"misses": count("cache_misses"), "misses_in_runs":
                  sum(count("cache_misses")) - sum(after), "hits": count("cache_hits"),
                  "ys": ys, "batch": batch}))
'''


def run(tmp_path, mode, cache=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    if cache is not None:  # else the package's own cache
        env["AUVTRACK_CACHE_DIR"] = str(tmp_path / cache)
    out = subprocess.run([sys.executable, "-c", RUN, mode], env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow  # both loops compiled on an empty cache: a minute on two busy cores
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: no helper process")
def test_the_helper_compiles_for_the_caller_with_the_same_results(tmp_path):
    """An empty cache: this process compiles one loop (a run's or a batch's), the helper the
    other, which this process then loads from the cache; the runs give the results of a
    process on another cache, bit for bit, and compile nothing more."""
    shared = run(tmp_path, "precompile", "cache")
    alone = run(tmp_path, "alone")
    assert sorted(shared["misses"]) == [0, 1] and sorted(shared["hits"]) == [0, 1]
    assert shared["misses_in_runs"] == 0
    assert shared["ys"] == alone["ys"] and shared["batch"] == alone["batch"]


def helpers_of(pid):
    found = []
    for p in Path("/proc").iterdir():
        try:
            stat = (p / "stat").read_text()
            cmd = (p / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"_helper_main" in cmd:
            found.append(int(p.name))
    return found


def running(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc").is_dir() or (os.cpu_count() or 1) < 2,
                    reason="reads /proc; needs a helper process (two cores)")
def test_the_helper_leaves_when_its_parent_is_killed(tmp_path):
    """A parent killed outright (no clean-up of its own) while the helper compiles: the
    helper is gone within about a second (a deadline, not a speed figure: the bound of a
    few seconds leaves room for a loaded 2-core machine and stays well below the ~20 s
    compile a helper that missed its parent's death would go on with)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), AUVTRACK_CACHE_DIR=str(tmp_path))
    parent = subprocess.Popen([sys.executable, "-c", RUN, "precompile"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (helpers := helpers_of(parent.pid)):
        assert time.monotonic() < deadline and parent.poll() is None, "no helper started"
        time.sleep(0.1)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    t0 = time.monotonic()
    while any(map(running, helpers)):
        assert time.monotonic() - t0 < 5.0, "the helper outlived its parent"
        time.sleep(0.05)
