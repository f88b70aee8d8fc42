"""The compiled loop's disk cache, in fresh processes: compiled once for every law, found
again by a new process whatever law it runs, compiled again when a helper or a constant of
another module of ``core`` changes, and NUMBA_DISABLE_JIT=1 runs the loop as plain Python
(for debugging a law), tracking as the closed form says. Evidence from numba's own counters
(``dispatcher.stats``), not from timings."""
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Computed torque as a user's own law class: the built-in kernel, its own class (so it is
# compiled alone, as any user's law).
USER_LAW = '''
from dataclasses import dataclass
from typing import ClassVar

from auvtrack import Kernels
from auvtrack.control.laws import ComputedTorque
from auvtrack.core import controllers as kc


@dataclass(frozen=True)
class MyLaw(ComputedTorque):
    kind: ClassVar[str] = "mylaw:MyLaw"
    kernels: ClassVar[Kernels] = Kernels(kc.ct_command)
'''

RUN = '''
import json, math, sys
from auvtrack.control.laws import ComputedTorque
from auvtrack.core import sim
from auvtrack.engine.simulate import Scenario, Settings, simulate
from auvtrack.model.actuators import Rudders
law = ComputedTorque() if sys.argv[1:] == ["builtin"] else __import__("mylaw").MyLaw()
r = simulate(Scenario(controller=law, rudders=Rudders(limit_deg=math.inf),
                      settings=Settings(t_final=0.05, save_every=10)))
st = getattr(sim.GENERIC_LOOP.single, "stats", None)  # None: NUMBA_DISABLE_JIT
print(json.dumps({"hits": st and sum(st.cache_hits.values()),
                  "misses": st and sum(st.cache_misses.values()), "compiled": st is not None,
                  "y": r.plant_states[-1, 1], "psi": r.plant_states[-1, 2],
                  "verdict": r.verdict}))
'''


def run(tmp, src, cache, env_extra=None, *args):
    env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{tmp}", **(env_extra or {}))
    if cache is not None:  # else the package's own cache
        env["AUVTRACK_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", RUN, *args], env=env, capture_output=True,
                         text=True, cwd=tmp, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def test_the_loop_compiles_once_for_every_law_and_loads_in_a_new_process(tmp_path):
    """The package's cache: the built-in law's process compiles the loop or loads it (and
    says so, once, only when it compiles); a user's law in the next process loads it (no
    miss, nothing said) and gives the built-in law's numbers bit for bit."""
    from auvtrack.core import COMPILE_NOTICE

    (tmp_path / "mylaw.py").write_text(USER_LAW)
    first, err1 = run(tmp_path, ROOT / "src", None, None, "builtin")
    second, err2 = run(tmp_path, ROOT / "src", None)
    assert err1.count(COMPILE_NOTICE) == (1 if first["misses"] else 0), err1
    assert second["misses"] == 0 and second["hits"] >= 1 and COMPILE_NOTICE not in err2, err2
    assert (second["y"], second["psi"]) == (first["y"], first["psi"])
    assert second["verdict"] == "stable"


def test_disable_jit_runs_the_loop_in_python_and_it_tracks_as_eq_8_says(tmp_path):
    """Pure Python (no compilation at all): the built-in law and a user's law built from
    its kernels, on the exact model without a rudder limit, end where the closed-form error
    of Eq. (8) puts them, ỹ and ψ̃ solving ë + 2λė + λ²e = 0 (λ = 5, the seed's §4.1 run:
    ẏ(0) = sin 30°, ẏ_d(0) = 2, ψ_d(0) = 1 rad), to RK4's error over 50 steps."""
    def closed_form(e0, ed0, lam, t):
        return (e0 + (ed0 + lam * e0) * t) * math.exp(-lam * t)

    t, lam, psi0 = 0.05, 5.0, math.radians(30.0)
    y = 2.0 * math.sin(t) + closed_form(0.0, math.sin(psi0) - 2.0, lam, t)
    psi = math.cos(2.0 * t) + closed_form(psi0 - 1.0, 0.0, lam, t)
    (tmp_path / "mylaw.py").write_text(USER_LAW)
    for law in ("builtin", "user"):
        plain, _ = run(tmp_path, ROOT / "src", tmp_path / "cache", {"NUMBA_DISABLE_JIT": "1"},
                       law)
        assert not plain["compiled"] and plain["verdict"] == "stable"
        assert abs(plain["y"] - y) < 1e-10 and abs(plain["psi"] - psi) < 1e-10, (law, plain)


SHIFT = '''
import json, math
from auvtrack.core import sim
from auvtrack.engine.simulate import Scenario, Settings, simulate
from auvtrack.model.actuators import Rudders
from auvtrack.model.references import Sine, SumOfSines
a = float(__import__("sys").argv[1])
sc = Scenario(reference=SumOfSines(y=(Sine(amplitude=a, omega=1.0),),
                                   psi=(Sine(amplitude_rad=a / 4, omega=2.0),)),
              rudders=Rudders(limit_deg=math.inf), settings=Settings(t_final=0.05))
st = sim.GENERIC_LOOP.single.stats
t = simulate(sc).table()
print(json.dumps({"y_d": [t["y_d_L"][-1].item(), t["psi_d_deg"][-1].item()],
                  "misses": sum(st.cache_misses.values())}))
'''


def shifted(src, cache, amplitude):
    env = dict(os.environ, PYTHONPATH=str(src))
    if cache is not None:
        env["AUVTRACK_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", SHIFT, str(amplitude)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


TABLE = '''
import json, math
import numpy as np
from auvtrack.core import sim
from auvtrack.engine.simulate import Scenario, Settings
from auvtrack.engine.batch import stack_inputs
from auvtrack.model.references import Sine, SumOfSines
a = float(__import__("sys").argv[1])
sc = Scenario(reference=SumOfSines(y=(Sine(amplitude=a, omega=1.0),),
                                   psi=(Sine(amplitude_rad=a / 4, omega=2.0),)),
              settings=Settings(t_final=0.05))
table = np.empty((51, 3, 6))
sim.reference_table(stack_inputs([sc.kernel_inputs()]), 0, sc.step_settings(), 0, 50, table)
print(json.dumps({"y_d": table[-1, 2].tolist(),
                  "misses": sum(sim.reference_table.stats.cache_misses.values())}))
'''


def tabled(src, cache, amplitude):
    env = dict(os.environ, PYTHONPATH=str(src))
    if cache is not None:
        env["AUVTRACK_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", TABLE, str(amplitude)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _scale_amplitudes(src):
    """Edit core/reference.py's helper to scale every amplitude by a new constant, 2."""
    helper = src / "auvtrack" / "core" / "reference.py"
    text = helper.read_text()
    assert "        a = sines[ch, k, 0]\n" in text
    helper.write_text(text.replace("        a = sines[ch, k, 0]\n",
                                   "        a = AMPLITUDE_SCALE * sines[ch, k, 0]\n")
                      + "\nAMPLITUDE_SCALE = 2.0\n")


def _copy_package(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "auvtrack", src / "auvtrack",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return src


def test_an_edited_helper_and_constant_of_another_module_recompile_a_kernel(tmp_path):
    """A cached kernel of core/sim.py (``reference_table``) inlines the reference helpers of
    core/reference.py. In a copy of the package: run it (compiled into a cache), then
    edit the helper there to scale every amplitude by a new module constant, 2: the next
    process compiles again and gives exactly the reference of doubled amplitudes (numba
    alone checks only sim.py, and would have loaded the stale kernel)."""
    src = _copy_package(tmp_path)
    cache = tmp_path / "cache"
    before = tabled(src, cache, 1.5)
    again = tabled(src, cache, 1.5)
    assert before["misses"] >= 1 and again["misses"] == 0  # the cache works at all
    _scale_amplitudes(src)
    after = tabled(src, cache, 1.5)
    doubled = tabled(ROOT / "src", None, 3.0)  # the package's own cache
    assert after["misses"] >= 1
    assert after["y_d"] == doubled["y_d"] != before["y_d"]


@pytest.mark.slow
def test_an_edited_helper_and_constant_of_another_module_give_the_new_result(tmp_path):
    """The loop of core/sim.py inlines the reference helpers of core/reference.py. In a copy
    of the package: run (the loop compiled into a cache), then edit the helper there to
    scale every amplitude by a new module constant, 2: the next process compiles again
    and gives exactly the reference of doubled amplitudes, as the unedited package computes
    it (numba alone checks only sim.py, and would have loaded the stale loop)."""
    src = _copy_package(tmp_path)
    cache = tmp_path / "cache"
    before = shifted(src, cache, 1.5)
    assert before["misses"] >= 1
    _scale_amplitudes(src)
    after = shifted(src, cache, 1.5)
    doubled = shifted(ROOT / "src", None, 3.0)  # the package's own cache
    assert after["misses"] >= 1
    assert after["y_d"] == doubled["y_d"] != before["y_d"]


def test_a_batch_and_a_single_run_call_one_compiled_rk4_loop(tmp_path):
    """simulate, then simulate_batch of the same law: the batch's rows call the very
    ``_steps`` the single run compiled (one signature), so the numbers agree by construction."""
    code = ("import json; from auvtrack.engine.simulate import Scenario, Settings, simulate; "
            "from auvtrack.engine.batch import simulate_batch; from auvtrack.core import sim; "
            "sc = Scenario(settings=Settings(t_final=0.05)); simulate(sc); "
            "simulate_batch([sc, sc], workers=1); "
            "print(json.dumps([str(s) for s in sim.GENERIC_LOOP.single.overloads]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=900, check=True).stdout
    assert len(json.loads(out.strip().splitlines()[-1])) == 1


@pytest.mark.slow
def test_every_command_that_compiles_announces_it(tmp_path):
    """Each command in a fresh process with an empty kernel cache says it compiles, once;
    run again on the warm cache it says nothing."""
    from auvtrack.core import COMPILE_NOTICE

    spec = tmp_path / "mc.toml"
    spec.write_text('name = "t"\nscenario = "seed-ct"\nset = ["settings.t_final=0.2"]\n'
                    'runs = 4\nseed = 1\n[uncertain]\n'
                    'u = {dist = "uniform", low = 0.9, high = 1.1}\n')
    commands = {
        "run": ["run", "--scenario", "seed-ct", "--set", "settings.t_final=0.2"],
        "montecarlo": ["montecarlo", str(spec), "--out", str(tmp_path / "mc")],
        "sweep": ["sweep", "--scenario", "seed-ct", "--set", "settings.t_final=0.2", "--x",
                  "u=0.9:1.1:2", "--no-progress", "--out", str(tmp_path / "sw")],
        "reproduce": ["reproduce", "--only", "table2", "--horizon", "1", "--quiet", "--out",
                      str(tmp_path / "rp")],
        "feasibility": ["feasibility", "--scenario", "seed-ct"],
        "maneuver": ["maneuver", "turning-circle", "--vehicle", "seed-physical"],
    }
    for name, argv in commands.items():
        env = dict(os.environ, PYTHONPATH=str(ROOT / "src"),
                   AUVTRACK_CACHE_DIR=str(tmp_path / f"cache-{name}"))
        for warm in (False, True):
            p = subprocess.run([sys.executable, "-m", "auvtrack", *argv], env=env, cwd=tmp_path,
                               capture_output=True, text=True, timeout=900)
            assert p.returncode == 0, (name, p.stderr)
            assert p.stderr.count(COMPILE_NOTICE) == (0 if warm else 1), (name, warm, p.stderr)
            if "--out" in argv:  # the second run writes its results afresh
                shutil.rmtree(argv[argv.index("--out") + 1], ignore_errors=True)
