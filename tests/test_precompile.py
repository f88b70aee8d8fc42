"""Compiling kernels in two processes into one disk cache (``auvtrack.engine.precompile``): numba's
cache index stays whole under concurrent saves, what the helper compiled is loaded (not
compiled again) by the caller, with bit-for-bit the same results, and the helper does not
outlive its parent. Evidence from numba's counters and the cache files, not from timings."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvtrack.core import cache_shared

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not cache_shared(), reason="needs POSIX file locks")

SAVER = '''
import functools, sys
from numba.core.caching import IndexDataCacheFile
from auvtrack.core import _locked_save
cache, who, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
f = IndexDataCacheFile(cache, "shared", ("stamp",))
if sys.argv[4] == "locked":
    f.save = functools.partial(_locked_save, f)
for i in range(n):
    f.save((who, i), (who, i, "payload" * 50))
'''


def saves_in_two_processes(tmp_path, mode, n=300):
    from numba.core.caching import IndexDataCacheFile

    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    procs = [subprocess.Popen([sys.executable, "-c", SAVER, str(tmp_path), who, str(n), mode],
                              env=env) for who in ("a", "b")]
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    f = IndexDataCacheFile(str(tmp_path), "shared", ("stamp",))
    keys = [(who, i) for who in ("a", "b") for i in range(n)]
    return sum(f.load(k) == (*k, "payload" * 50) for k in keys), len(keys)


def test_concurrent_saves_keep_every_entry_with_its_own_data(tmp_path):
    """Two processes each save 300 entries into one index at once: every entry is found
    afterwards, with its own data (numba's unlocked save loses entries and can give two
    keys one data file)."""
    found, total = saves_in_two_processes(tmp_path, "locked")
    assert found == total


RUN = '''
import json, sys, warnings
from auvtrack.core import sim
from auvtrack.engine.precompile import precompile
from auvtrack.config.scenarios import load_scenario
from auvtrack.engine.simulate import simulate
warnings.simplefilter("ignore")
names = ["seed-ct", "seed-sliding"]
scenarios = [load_scenario(n, ["settings.t_final=0.2"]) for n in names]
if sys.argv[1] == "precompile":
    precompile(scenarios)
after = sum(sim.advance.stats.cache_misses.values())
ys = [simulate(sc).plant_states[-1].tolist() for sc in scenarios]
st = sim.advance.stats
print(json.dumps({"misses": sum(st.cache_misses.values()), "misses_in_runs":
                  sum(st.cache_misses.values()) - after, "hits": sum(st.cache_hits.values()),
                  "ys": ys}))
'''


def run(tmp_path, mode, cache):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(tmp_path / cache))
    out = subprocess.run([sys.executable, "-c", RUN, mode], env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="one core: no helper process")
def test_the_helper_compiles_for_the_caller_with_the_same_results(tmp_path):
    """Two laws on an empty cache: this process compiles one, the helper the other, which
    this process then loads from the cache; the runs give the results of a process that
    compiled both itself, bit for bit, and compile nothing more."""
    shared = run(tmp_path, "precompile", "cache")
    alone = run(tmp_path, "alone", "other")
    assert alone["misses"] == 2
    assert shared["misses"] == 1 and shared["hits"] == 1 and shared["misses_in_runs"] == 0
    assert shared["ys"] == alone["ys"]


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
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(tmp_path))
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
