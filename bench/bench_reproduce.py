"""Time of `auvtrack reproduce` (the reproduction): the whole reproduction, and Table 2 alone.

Targets on the 2-core machine, from a warm compile cache: everything within 60 s, Table 2
alone within 2 s. Measured three ways, each repeated (best and median printed):
1. the command line as a user runs it (a new process: interpreter start, imports, loading
   the cached kernels, the runs, writing the files);
2. inside one process, after a warm-up run of each controller (the reproduction's own work);
3. per part of the reproduction (from one in-process run).
The warm-up step first makes sure the on-disk compile cache is filled and reports how long
that took (a cold cache compiles one kernel per controller kind).

Usage: python bench/bench_reproduce.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FULL_TARGET_S, TABLE2_TARGET_S = 60.0, 2.0


# The command as a user runs it, with this interpreter.
COMMAND = [sys.executable, "-m", "auvtrack"]


def cli_command() -> list[str]:
    return [*COMMAND, "reproduce", "--quiet"]


def time_cli(extra: list[str]) -> float:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run(cli_command() + ["--out", d, *extra], check=True,
                       stdout=subprocess.DEVNULL, env=os.environ.copy())
        return time.perf_counter() - t0


def warm_cache() -> float:
    """One short run of each controller in a new process (compiles if the cache is cold)."""
    code = ("import warnings; warnings.simplefilter('ignore')\n"
            "from auvtrack.config.scenarios import load_scenario\n"
            "from auvtrack.engine.simulate import simulate\n"
            "for n in ('seed-ct', 'seed-adaptive', 'seed-sliding'):\n"
            "    simulate(load_scenario(n, ['settings.t_final=0.1']))\n")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    return time.perf_counter() - t0


def in_process(only, repeat: int) -> tuple[list[float], dict]:
    """Compute times of ``reproduce(only)`` in this process (no files written)."""
    from auvtrack.reproduce.pipeline import reproduce

    reproduce(None, only=["table2"])  # load the cached kernels once
    times, parts = [], {}
    for _ in range(repeat):
        progress = PartTimer()
        t0 = time.perf_counter()
        reproduce(None, only=only, progress=progress)
        times.append(time.perf_counter() - t0)
        parts = progress.took
    return times, parts


class PartTimer:
    """A Progress stand-in that records how long each part took."""

    def __init__(self):
        self.took, self._t0, self._part = {}, 0.0, ""

    def begin(self, part, total=0):
        self._part, self._t0 = part, time.perf_counter()

    def end(self, summary=""):
        self.took[self._part] = time.perf_counter() - self._t0

    def tick(self, n=1):
        pass

    def add(self, n):
        pass

    def note(self, text):
        pass


def line(label: str, times: list[float], target: float | None = None) -> str:
    best, med = min(times), statistics.median(times)
    verdict = "" if target is None else (f"  (target {target:g} s: "
                                         f"{'met' if best <= target else 'MISSED'})")
    return f"{label:<46} best {best:6.2f} s   median {med:6.2f} s{verdict}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cores, repeat {args.repeat}")
    print(f"warm-up (fills the compile cache if cold): {warm_cache():.2f} s")
    full_cli = [time_cli([]) for _ in range(args.repeat)]
    t2_cli = [time_cli(["--only", "table2"]) for _ in range(args.repeat)]
    full_in, parts = in_process(None, args.repeat)
    t2_in, _ = in_process(["table2"], args.repeat)
    print(line("CLI: whole reproduction (new process)", full_cli, FULL_TARGET_S))
    print(line("CLI: --only table2 (new process)", t2_cli, TABLE2_TARGET_S))
    print(line("in process: whole reproduction", full_in))
    print(line("in process: Table 2 alone", t2_in, TABLE2_TARGET_S))
    print("in process, per part: " + ", ".join(f"{k} {v:.2f} s" for k, v in parts.items()))
    startup = [time_startup() for _ in range(args.repeat)]
    print(line("CLI start-up alone (auvtrack --help)", startup))
    return 0


def time_startup() -> float:
    t0 = time.perf_counter()
    subprocess.run([*COMMAND, "--help"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    sys.exit(main())
