"""The compiled kernels' disk cache, in fresh processes: a user's law is found again (no
recompilation), a changed helper invalidates the cache, and NUMBA_DISABLE_JIT=1 runs the
loop as plain Python (for debugging a law), tracking as the closed form says. Evidence
from numba's own counters (``dispatcher.stats``), not from timings."""
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

USER_LAW = '''
from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from auvtrack.control.laws import ComputedTorque, Kernels
from auvtrack.core import controllers as kc


@njit
def my_command(t, meas, ref, cp, cs):
    """Computed torque written by a user, in the user's own module."""
    ey, eyd, ep, epd = kc.tracking_errors(meas, ref)
    mu, nu = kc.ct_servo(ref, ey, eyd, ep, epd, cp[kc.CT_LAM1], cp[kc.CT_LAM2])
    return kc.invert_model(mu, nu, meas, cp)


@dataclass(frozen=True)
class MyLaw(ComputedTorque):
    kernels: ClassVar[Kernels] = Kernels(my_command, kc.no_state_rate, kc.no_post_step)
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
st = getattr(sim.advance, "stats", None)  # None: NUMBA_DISABLE_JIT (a plain function)
print(json.dumps({"hits": st and sum(st.cache_hits.values()),
                  "misses": st and sum(st.cache_misses.values()), "compiled": st is not None,
                  "y": r.plant_states[-1, 1], "psi": r.plant_states[-1, 2],
                  "verdict": r.verdict}))
'''


def run(tmp, src, env_extra=None, *args):
    env = dict(os.environ, PYTHONPATH=f"{src}{os.pathsep}{tmp}",
               NUMBA_CACHE_DIR=str(tmp / "cache"), **(env_extra or {}))
    out = subprocess.run([sys.executable, "-c", RUN, *args], env=env, capture_output=True,
                         text=True, cwd=tmp, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_a_users_law_loads_from_the_cache_in_a_new_process(tmp_path):
    (tmp_path / "mylaw.py").write_text(USER_LAW)
    first = run(tmp_path, ROOT / "src")
    second = run(tmp_path, ROOT / "src")
    assert first["misses"] >= 1  # compiled (empty cache)
    assert second["misses"] == 0 and second["hits"] >= 1  # loaded, not recompiled
    assert second["y"] == first["y"] and second["verdict"] == "stable"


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
        plain = run(tmp_path, ROOT / "src", {"NUMBA_DISABLE_JIT": "1"}, law)
        assert not plain["compiled"] and plain["verdict"] == "stable"
        assert abs(plain["y"] - y) < 1e-10 and abs(plain["psi"] - psi) < 1e-10, (law, plain)


@pytest.mark.slow
def test_a_changed_helper_invalidates_the_cache(tmp_path):
    """core/vehicle.py is inlined into the kernel of core/sim.py: editing it must recompile
    the kernel (numba alone checks only sim.py), and the next process hits again."""
    src = tmp_path / "src"
    shutil.copytree(ROOT / "src" / "auvtrack", src / "auvtrack",
                    ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "mylaw.py").write_text(USER_LAW)
    run(tmp_path, src)
    assert run(tmp_path, src)["misses"] == 0
    helper = src / "auvtrack" / "core" / "vehicle.py"
    helper.write_text(helper.read_text() + "\n# a changed helper\n")
    assert run(tmp_path, src)["misses"] >= 1
    assert run(tmp_path, src)["misses"] == 0


def test_the_compile_is_announced_once_and_a_cache_hit_says_nothing(tmp_path):
    """The Python API in a fresh process: the notice once on stderr when the kernels
    compile (empty cache), nothing when the next process loads them from the cache."""
    from auvtrack.core import COMPILE_NOTICE

    code = ("from auvtrack.engine.simulate import Scenario, Settings, simulate; "
            "simulate(Scenario(settings=Settings(t_final=0.05)))")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(tmp_path))
    errs = [subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                           text=True, timeout=900, check=True).stderr for _ in range(2)]
    assert errs[0].count(COMPILE_NOTICE) == 1, errs[0]
    assert COMPILE_NOTICE not in errs[1], errs[1]


def test_a_batch_calls_the_rk4_loop_its_single_runs_compiled(tmp_path):
    """simulate, then simulate_batch of the same law, in a fresh process with an empty
    cache: one compiled ``_steps`` serves both (a second signature would compile the loop
    again, ~20 s, on every law's first batch)."""
    code = ("import json; from auvtrack.engine.simulate import Scenario, Settings, simulate; "
            "from auvtrack.engine.batch import simulate_batch; from auvtrack.core import sim; "
            "sc = Scenario(settings=Settings(t_final=0.05)); simulate(sc); "
            "simulate_batch([sc, sc], workers=1); "
            "print(json.dumps([str(s) for s in sim._steps.overloads]))")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(tmp_path))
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
                   NUMBA_CACHE_DIR=str(tmp_path / f"cache-{name}"))
        for warm in (False, True):
            p = subprocess.run([sys.executable, "-m", "auvtrack", *argv], env=env, cwd=tmp_path,
                               capture_output=True, text=True, timeout=900)
            assert p.returncode == 0, (name, p.stderr)
            assert p.stderr.count(COMPILE_NOTICE) == (0 if warm else 1), (name, warm, p.stderr)
            if "--out" in argv:  # the second run writes its results afresh
                shutil.rmtree(argv[argv.index("--out") + 1], ignore_errors=True)


HELPERS = '''
from numba import njit

SCALE = {scale}


@njit
def scaled(x):
    return SCALE * x
'''

LAW_WITH_HELPER = '''
from dataclasses import dataclass
from typing import ClassVar

from numba import njit

import helpers
from auvtrack.control.laws import ComputedTorque, Kernels
from auvtrack.core import controllers as kc


@njit
def my_command(t, meas, ref, cp, cs):
    """Computed torque with its rudder commands scaled by a helper and a constant of
    another module."""
    ey, eyd, ep, epd = kc.tracking_errors(meas, ref)
    mu, nu = kc.ct_servo(ref, ey, eyd, ep, epd, cp[kc.CT_LAM1], cp[kc.CT_LAM2])
    stern, bow = kc.invert_model(mu, nu, meas, cp)
    return helpers.scaled(stern), helpers.SCALE * bow


@dataclass(frozen=True)
class MyLaw(ComputedTorque):
    kernels: ClassVar[Kernels] = Kernels(my_command, kc.no_state_rate, kc.no_post_step)
'''


@pytest.mark.slow
def test_a_helper_edited_in_another_module_is_compiled_again(tmp_path):
    """What numba compiles into a law includes a helper of another module and that module's
    constant: editing the constant recompiles (the result is that of an empty cache), and a
    process that cannot import the law's modules still runs a built-in law on that cache."""
    (tmp_path / "mylaw.py").write_text(LAW_WITH_HELPER)
    (tmp_path / "helpers.py").write_text(HELPERS.format(scale=1.0))
    full = run(tmp_path, ROOT / "src")
    builtin = run(tmp_path, ROOT / "src", None, "builtin")
    assert full["y"] == builtin["y"]  # scale 1: the built-in law, bit for bit
    (tmp_path / "helpers.py").write_text(HELPERS.format(scale=0.5))
    edited = run(tmp_path, ROOT / "src")
    assert edited["misses"] >= 1 and edited["y"] != full["y"]
    fresh_dir = tmp_path / "fresh"
    fresh_dir.mkdir()
    for name in ("mylaw.py", "helpers.py"):
        shutil.copy(tmp_path / name, fresh_dir / name)
    assert run(fresh_dir, ROOT / "src")["y"] == edited["y"]  # an empty cache agrees
    # The shared cache index now names mylaw's modules; elsewhere they cannot be imported.
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", RUN, "builtin"], env=env, capture_output=True,
                         text=True, cwd=elsewhere, timeout=900)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["y"] == builtin["y"]
