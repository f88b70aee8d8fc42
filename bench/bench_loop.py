"""The loop every law runs in: compile times, a law edited, and its cost per step.

Prints a Markdown table (measure, figure, target) with the load average beside each figure:

* the one-time compile: a fresh disk cache, a new process, ``simulate`` of the built-in
  ``seed-ct`` to its first result (the loop compiled, the law compiled alone); target
  <= 20 s;
* a built-in law's first result in a new process once the loop is cached (``seed-adaptive``,
  another law): target <= 10 s;
* the docs' own law (``examples/my_law.py``) with one line changed: the wall time of
  ``auvtrack run --scenario my-ct.toml --out DIR`` in a new process; target <= 3 s at load < 1;
* per run-step, for each seed law, the generic loop (the law through first-class function
  arguments) over the loop specialised on the law (inlined), a single run and a batch of
  64 runs on one thread, measured alternately in this process (target <= 1.3);
* ``simulate_batch`` of 512 scenarios that differ in a gain, at user level (scenario objects
  in, results out), per run-step, over the inlined batch loop's per run-step in the same
  run (target <= 1.10).

Usage: python bench/bench_loop.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
from bench_kernel import best_of, scenario  # noqa: E402

LAWS = ("seed-ct", "seed-adaptive", "seed-sliding")


def load() -> str:
    """The 1-minute load average, as printed beside a figure."""
    return f"{os.getloadavg()[0]:.2f}"


def _in_new_process(code: str, cache: Path, cwd: Path | None = None, env=None) -> float:
    """Wall time (s) of ``python -c code`` with the disk cache at ``cache``."""
    env = {**os.environ, "AUVTRACK_CACHE_DIR": str(cache), **(env or {})}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=cwd,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


FIRST_RESULT = ("import warnings; warnings.simplefilter('ignore'); "
                "from auvtrack import load_scenario, simulate; simulate(load_scenario({!r}))")


def compile_times(tmp: Path) -> dict:
    cache = tmp / "cache"
    out = {"cold": _in_new_process(FIRST_RESULT.format("seed-ct"), cache)}
    out["cold_load"] = load()
    out["other_law"] = _in_new_process(FIRST_RESULT.format("seed-adaptive"), cache)
    out["other_law_load"] = load()
    return out


def own_law_edit(tmp: Path, repeats: int) -> tuple[float, str]:
    """Best wall time of ``auvtrack run`` on the docs' law after editing one line of it."""
    work = tmp / "own"
    work.mkdir()
    shutil.copy(ROOT / "examples" / "my_law.py", work / "my_law.py")
    doc = (ROOT / "docs" / "tutorials" / "own-law.md").read_text()
    toml = re.search(r"```toml\n# my-ct.toml\n(.*?)```", doc, re.S).group(1)
    (work / "my-ct.toml").write_text(toml)
    exe = Path(sys.executable).with_name("auvtrack")
    env = {**os.environ, "PYTHONPATH": str(work), "AUVTRACK_CACHE_DIR": str(tmp / "cache")}
    subprocess.run([str(exe), "run", "--scenario", "my-ct.toml", "--out", "warm"], cwd=work,
                   env=env, check=True, capture_output=True)
    best, loads = float("inf"), []
    for k in range(repeats):
        law = (work / "my_law.py").read_text()  # one line changed: the law's code differs
        law = re.sub(r"det = (.*?)( \+ 0\.0 \* \d+)?\n", rf"det = \1 + 0.0 * {k}\n", law, count=1)
        (work / "my_law.py").write_text(law)
        loads.append(load())
        t0 = time.perf_counter()
        subprocess.run([str(exe), "run", "--scenario", "my-ct.toml", "--out", f"o{k}"],
                       cwd=work, env=env, check=True, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return best, " / ".join(loads)


def per_step(name: str, batch: int, t_final: float) -> dict:
    """ns per run-step of the generic and the inlined loop, single and batch, one thread."""
    import numba
    from auvtrack.engine.batch import BatchSimulation
    from auvtrack.engine.simulate import Simulation

    sc = scenario(name, t_final)
    n = sc.settings.n_steps
    numba.set_num_threads(1)
    out = {}
    sims = {loop: Simulation(sc, save_every=0, loop=loop) for loop in ("generic", "inlined")}
    batches = {loop: BatchSimulation([sc] * batch, save_every=0, workers=1, loop=loop)
               for loop in ("generic", "inlined")}
    for sim in sims.values():
        sim.advance(1)
    for b in batches.values():
        b.advance(1)

    def single(sim):
        sim.reset()
        sim.advance(n)

    def many(b):
        b.reset(range(batch))
        b.advance(n)

    for _ in range(2):  # alternately, best of each
        for loop in ("generic", "inlined"):
            t = best_of(lambda: single(sims[loop]), 3) / n * 1e9
            out[("single", loop)] = min(out.get(("single", loop), 1e18), t)
            t = best_of(lambda: many(batches[loop]), 2) / (n * batch) * 1e9
            out[("batch", loop)] = min(out.get(("batch", loop), 1e18), t)
    return out


def user_level_batch(n_runs: int, t_final: float) -> tuple[float, float]:
    """(ns per run-step of simulate_batch over scenario objects, of the inlined batch loop)."""
    import dataclasses

    import numba
    from auvtrack.engine.batch import BatchSimulation, simulate_batch

    base = scenario("seed-ct", t_final)
    scs = [dataclasses.replace(base, controller=dataclasses.replace(
        base.controller, lam=(4.0 + 2.0 * i / n_runs, 5.0))) for i in range(n_runs)]
    n = base.settings.n_steps
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    simulate_batch(scs[:2], loop="generic")
    inlined = BatchSimulation(scs, save_every=0, loop="inlined")
    inlined.advance(1)

    def bare():
        inlined.reset(range(n_runs))
        inlined.advance(n)

    user = best_of(lambda: simulate_batch(scs, save_every=0, loop="generic"), 3)
    bare_t = best_of(bare, 3)
    return user / (n * n_runs) * 1e9, bare_t / (n * n_runs) * 1e9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a check, not a figure)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    t_final, batch, n_runs, repeats = (2.0, 8, 32, 1) if args.quick else (20.0, 64, 512, 3)
    rows = []
    with tempfile.TemporaryDirectory(prefix="auvtrack-bench-loop-") as tmp:
        tmp = Path(tmp)
        c = compile_times(tmp)
        rows.append(("one-time loop compile: first result of seed-ct, fresh cache (s)",
                     f"{c['cold']:.1f}", "<= 20", c["cold_load"]))
        rows.append(("another built-in law's first result, loop cached (s)",
                     f"{c['other_law']:.1f}", "<= 10", c["other_law_load"]))
        edit, loads = own_law_edit(tmp, repeats)
        rows.append(("`auvtrack run --scenario my-ct.toml` after one line of the law changed (s)",
                     f"{edit:.2f}", "<= 3 at load < 1", loads))
    for name in LAWS:
        t = per_step(name, batch, t_final)
        la = load()
        for kind in ("single", "batch"):
            g, i = t[(kind, "generic")], t[(kind, "inlined")]
            rows.append((f"{name}, {kind}: generic / inlined loop per run-step "
                         f"({g:.0f} / {i:.0f} ns)", f"{g / i:.3f}", "<= 1.3", la))
    user, bare = user_level_batch(n_runs, t_final)
    rows.append((f"simulate_batch of {n_runs} scenarios (a gain each) / the inlined batch loop, "
                 f"per run-step ({user:.0f} / {bare:.0f} ns)", f"{user / bare:.3f}", "<= 1.10",
                 load()))
    print("| measure | figure | target | load average |\n| --- | --- | --- | --- |")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
