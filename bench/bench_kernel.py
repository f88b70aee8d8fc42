"""Kernel speed: the batch engine against the single-run kernel, C, JAX and itself on
the previous commit, every ratio measured in the same run.

Prints (as a Markdown table, for the performance page of the docs: measure, figure, target), with the load
average before and after:

* per run-step on one thread, for each of the three laws: single run (``Simulation``) and
  batch (``BatchSimulation`` of 64 runs), each built once and its compiled loop timed, and
  their ratio (target <= 0.4);
* batch / the same computed-torque loop in C with runs side by side
  (bench/closed_loop_batch.c, gcc -O3), one thread (target <= 1.5); that C loop / the
  single-run kernel (how far hand-written C gets against the batch / single target); the
  adaptive batch / the adaptive loop in C side by side (bench/closed_loop_adaptive_batch.c),
  and the time 10,000 runs of 20 T would take at that C speed on all cores, perfectly
  parallel (the C floor under the 12 s target);
* parallel efficiency on all cores (T_1 / (n T_n), target >= 90 %), linearity in runs and
  in steps (cost ratios, 2.00 when linear);
* JAX ``vmap`` over ``lax.scan`` RK4 / auvtrack on all cores (bench_peers.py; target >= 5,
  skipped without jax);
* 10,000 runs of the seed's adaptive scenario (20 T, dt = 1e-3) with ``simulate_batch``
  (target <= 12 s on 2 cores);
* with ``--campaign``, the ``montecarlo-adaptive`` campaign of ``--runs`` runs against the
  bare ``simulate_batch`` of the same runs (bench_campaign.py; target <= 1.2).

``--quick`` shrinks every size (a check that the script works, not a measurement).

``--against REV`` measures this tree and the commit REV (checked out in a temporary git
worktree) alternately, in one process group, and prints the ratio of each per-step figure
(the kernel must be no more than 3 % slower than the previous one).

Usage: python bench/bench_kernel.py [--runs 10000] [--campaign] [--quick]
                                    [--against REV]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
T_FINAL = 20.0
LAWS = ("seed-ct", "seed-adaptive", "seed-sliding")


def scenario(name: str, t_final: float = T_FINAL, **sets):
    """Built-in scenario ``name`` over ``t_final``, nothing saved."""
    from auvtrack.config.scenarios import load_scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the seed's adaptive gains warn about SPR
        return load_scenario(name, [f"settings.t_final={t_final}", "settings.save_every=0",
                                    *(f"{k}={v}" for k, v in sets.items())])


def spread(sc, n: int):
    """``n`` copies of ``sc`` with initial headings 30° + 0.01° (i mod 2000) (independent
    runs, all well away from the cos ψ = 0 singularity)."""
    import dataclasses
    return [dataclasses.replace(sc, initial=dataclasses.replace(
        sc.initial, psi_deg=30.0 + 0.01 * (i % 2000))) for i in range(n)]


def best_of(fn, repeats: int = 3, clock=time.perf_counter) -> float:
    """Shortest time of ``repeats`` calls (s): wall time, or ``clock`` (process CPU time for
    one-thread figures: robust to other processes sharing the cores)."""
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return min(times)


def _loop_kw(loop):
    """``loop=`` for a tree whose Simulation and BatchSimulation take it (none before)."""
    return {} if loop is None else {"loop": loop}


def per_step_single(sc, repeats=3, loop=None) -> float:
    """One run's compiled loop (no packing), s per step."""
    try:
        from auvtrack.engine.simulate import Simulation
    except ImportError:  # a commit before the stepping API (--against)
        from auvtrack.engine.simulate import simulate
        simulate(sc)
        return best_of(lambda: simulate(sc), repeats, CPU) / sc.settings.n_steps
    sim = Simulation(sc, **_loop_kw(loop))

    def run():
        sim.reset()
        sim.advance(sc.settings.n_steps)
    run()
    return best_of(run, repeats, CPU) / sc.settings.n_steps


def per_step_batch(scs, workers: int, repeats=3, clock=time.perf_counter) -> float:
    """A batch's time per run-step (s)."""
    from auvtrack.engine.batch import simulate_batch
    simulate_batch(scs[:2], workers=workers)
    return best_of(lambda: simulate_batch(scs, workers=workers), repeats, clock) / \
        (len(scs) * scs[0].settings.n_steps)


def per_step_batch_kernel(scs, repeats=3, loop=None) -> float:
    """The batch engine's compiled loop over ``scs`` on one thread (packed once, restarted
    in place before each timing, as :func:`per_step_single` builds its ``Simulation``
    once), s per run-step of process CPU time."""
    try:
        from auvtrack.engine.batch import BatchSimulation
    except ImportError:  # a commit before the stepping API (--against)
        return per_step_batch(scs, 1, repeats, CPU)
    batch = BatchSimulation(scs, workers=1, **_loop_kw(loop))
    n = scs[0].settings.n_steps

    def run():
        batch.reset(range(len(scs)))
        batch.advance(n)
    run()
    return best_of(run, repeats, CPU) / (len(scs) * n)


def c_side_by_side(n_runs: int, n_steps: int, repeats: int = 3,
                   source: str = "closed_loop_batch.c") -> float:
    """A C loop with runs side by side (``source`` in bench/, gcc -O3), s per run-step on
    one core: bench/closed_loop_batch.c (seed-ct) or closed_loop_adaptive_batch.c."""
    exe = Path(tempfile.mkdtemp()) / Path(source).stem
    subprocess.run(["gcc", "-O3", "-o", str(exe), str(HERE / source), "-lm"], check=True)
    out = [float(subprocess.run([str(exe), "1e-3", str(n_steps), str(n_runs), "1"],
                                capture_output=True, text=True, check=True).stdout.split()[2])
           for _ in range(repeats)]
    shutil.rmtree(exe.parent, ignore_errors=True)
    return min(out) * 1e-9


CPU = time.process_time


def step_figures(n_runs: int = 64, t_final: float = 5.0, repeats: int = 3,
                 loop: str | None = None) -> dict:
    """ns of CPU time per run-step, one thread: single and batch for each law (in the loop
    ``loop`` where the tree has a choice). Run with NUMBA_NUM_THREADS=1 (see
    :func:`one_thread`), so that the process's CPU time is the one thread's."""
    fig = {}
    for name in LAWS:
        sc = scenario(name, t_final)
        fig[f"{name} single"] = per_step_single(sc, repeats, loop) * 1e9
        fig[f"{name} batch"] = per_step_batch_kernel(spread(sc, n_runs), repeats, loop) * 1e9
    return fig


def one_thread(src: Path, **kw) -> dict:
    """:func:`step_figures` in a new process on one numba thread, with auvtrack from ``src``."""
    code = (f"import sys, json; sys.path.insert(0, {str(HERE)!r}); import bench_kernel as b; "
            f"print(json.dumps(b.step_figures(**{kw!r})))")
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()[-1]
    return json.loads(out)


def against(rev: str, rounds: int, loop: str | None = None) -> list[tuple[str, str]]:
    """This tree (in the loop ``loop``) and ``rev`` measured alternately (``rounds`` each):
    rows of cur / prev."""
    tmp = Path(tempfile.mkdtemp(prefix="auvtrack-prev-"))
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tmp), rev],
                   check=True, capture_output=True)
    best: dict = {"cur": {}, "prev": {}}
    try:
        for _ in range(rounds):
            for tag, src in (("prev", tmp / "src"), ("cur", ROOT / "src")):
                kw = {"loop": loop} if tag == "cur" and loop else {}
                for k, v in one_thread(src, **kw).items():
                    best[tag][k] = min(best[tag].get(k, float("inf")), v)
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp)],
                       capture_output=True)
    which = f" ({loop} loop)" if loop else ""
    return [(f"{k}: ns of CPU per run-step, 1 thread, this tree{which} / {rev}",
             f"{best['cur'][k]:.0f} / {best['prev'][k]:.0f} = "
             f"**{best['cur'][k] / best['prev'][k]:.3f}**") for k in best["cur"]]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10_000)
    p.add_argument("--campaign", action="store_true", help="also the montecarlo-adaptive campaign")
    p.add_argument("--quick", action="store_true", help="tiny sizes: checks the script runs")
    p.add_argument("--against", metavar="REV", help="compare per-step figures with commit REV")
    p.add_argument("--rounds", type=int, default=3, help="alternations for --against")
    p.add_argument("--loop", choices=("generic", "inlined"),
                   help="this tree's loop for --against (default: each engine's own choice)")
    args = p.parse_args()
    load0 = os.getloadavg()[0]
    rows = []
    if args.against:
        rows += against(args.against, args.rounds, args.loop)
        print_rows(rows, load0)
        return
    q = args.quick
    runs = min(args.runs, 40) if q else args.runs
    t_step, n_step, t_full = (0.5, 8, 1.0) if q else (5.0, 64, T_FINAL)

    import numba
    from auvtrack.engine.batch import simulate_batch
    cores = numba.config.NUMBA_NUM_THREADS
    print(f"load average {load0:.2f}; {cores} cores", flush=True)

    fig = one_thread(ROOT / "src", n_runs=n_step, t_final=t_step, repeats=2 if q else 3)
    for name in LAWS:
        single, batch = fig[f"{name} single"], fig[f"{name} batch"]
        rows.append((f"{name}: RK4 step, batch of {n_step} / single run, 1 thread (CPU time)",
                     f"{batch:.0f} ns / {single:.0f} ns = **{batch / single:.2f}**", "<= 0.4"))
    c_ns = c_side_by_side(n_step, 500 if q else 5000) * 1e9
    ct = fig["seed-ct batch"]
    rows.append(("seed-ct batch / the loop in C with runs side by side (gcc -O3), 1 thread",
                 f"{ct:.0f} ns / {c_ns:.0f} ns = **{ct / c_ns:.2f}**", "<= 1.5"))
    single = fig["seed-ct single"]
    rows.append(("the same C loop / auvtrack's single-run kernel (what C reaches against the "
                 "batch / single target)", f"{c_ns:.0f} ns / {single:.0f} ns = "
                 f"**{c_ns / single:.2f}**", "(<= 0.4 asked of the batch)"))
    ca_ns = c_side_by_side(n_step, 500 if q else 5000,
                           source="closed_loop_adaptive_batch.c") * 1e9
    ad = fig["seed-adaptive batch"]
    floor_s = ca_ns * 1e-9 * 10_000 * scenario("seed-adaptive").settings.n_steps / cores
    rows.append(("seed-adaptive batch / the adaptive loop in C with runs side by side "
                 "(gcc -O3), 1 thread", f"{ad:.0f} ns / {ca_ns:.0f} ns = **{ad / ca_ns:.2f}**",
                 ""))
    rows.append((f"10,000 runs of seed-adaptive (20 T, dt = 1e-3) at the C loop's speed on "
                 f"{cores} cores, 100 % efficiency", f"**{floor_s:.1f} s**",
                 "(<= 12 s asked of auvtrack)"))
    sc = scenario("seed-adaptive", t_full)
    n_eff = 20 if q else 200
    scs = spread(sc, n_eff)
    one = per_step_batch(scs, 1)
    many = per_step_batch(scs, cores)
    rows.append((f"seed-adaptive batch of {n_eff}, {cores} threads (wall / run-steps)",
                 f"{many * 1e9:.0f} ns: parallel efficiency **{100 * one / (cores * many):.0f} %**",
                 ">= 90 %"))
    half = scenario("seed-adaptive", t_full / 2)
    h = n_eff // 2
    lin_n = best_of(lambda: simulate_batch(scs, workers=1)) / \
        best_of(lambda: simulate_batch(scs[:h], workers=1))
    lin_t = best_of(lambda: simulate_batch(scs[:h], workers=1)) / \
        best_of(lambda: simulate_batch(spread(half, h), workers=1))
    rows.append((f"cost of {n_eff} runs / {h} runs; of {t_full:g} T / {t_full / 2:g} T (1 thread)",
                 f"{lin_n:.2f}; {lin_t:.2f}", "2.00; 2.00 (linear)"))
    rows += peers(40 if q else 2000, 200 if q else 10_000)
    t_batch = ten_thousand(spread(scenario("seed-adaptive", t_full), runs))
    rows.append((f"{runs:,} runs of seed-adaptive ({t_full:g} T, dt = 1e-3), `simulate_batch`, "
                 f"{cores} threads", f"**{t_batch:.1f} s**", "<= 12 s (10,000 runs of 20 T)"))
    if args.campaign:
        from bench_campaign import campaign_against_batch
        rows += campaign_against_batch(runs)
    print_rows(rows, load0)


def ten_thousand(runs) -> float:
    """Wall time of ``simulate_batch`` over ``runs`` (s), every run stable."""
    from auvtrack.engine.batch import simulate_batch
    t0 = time.perf_counter()
    batch = simulate_batch(runs)
    t = time.perf_counter() - t0
    assert all(m["verdict"] == "stable" for m in batch.metrics)
    return t


def peers(n_runs: int, n_steps: int) -> list:
    """JAX / auvtrack on all cores (wall time per run-step), as bench_peers.py measures it."""
    try:
        import jax  # noqa: F401
    except ModuleNotFoundError:
        return [("JAX `vmap` over `lax.scan` RK4 / auvtrack", "skipped: jax not installed "
                 "(pip install 'auvtrack[bench]')", ">= 5x")]
    import numpy as np
    from auvtrack.engine.batch import simulate_batch
    from jax_loop import jax_loop
    dt = 1e-3
    scs = spread(scenario("seed-ct", n_steps * dt), n_runs)
    simulate_batch(scs[:2])
    t_ours = best_of(lambda: simulate_batch(scs))
    f = jax_loop(n_runs, n_steps, dt)
    psi0 = np.radians(30.0 + 0.01 * np.arange(n_runs))
    f(psi0).block_until_ready()  # compiled
    t_jax = best_of(lambda: f(psi0).block_until_ready())
    per = 1e9 / (n_runs * n_steps)
    return [(f"seed-ct, {n_runs} runs x {n_steps} steps, all cores: JAX `vmap` over "
             "`lax.scan` RK4 / auvtrack `simulate_batch` (wall per run-step)",
             f"{t_jax * per:.0f} ns / {t_ours * per:.0f} ns = **{t_jax / t_ours:.1f}x**", ">= 5x")]


def print_rows(rows, load0) -> None:
    print(f"\nload average before {load0:.2f}, after {os.getloadavg()[0]:.2f}\n")
    print("| measure | figure | target |\n| --- | --- | --- |")
    for name, value, *target in rows:
        print(f"| {name} | {value} | {target[0] if target else ''} |")


if __name__ == "__main__":
    main()
