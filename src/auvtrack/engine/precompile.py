"""Compile the loops many scenarios run ahead of their runs, on two cores.

Every law runs in one compiled loop (``core.sim.GENERIC_LOOP``), a single run's and a
batch's; on a fresh machine each compiles once, about 20 s, and loads from numba's disk cache
in a fraction of a second afterwards. :func:`precompile` compiles the two at once, one in
this process and one in a helper process, started only when something turns out not to be
in the cache; both save to the same cache, so the runs that follow load what either
compiled. The scenarios' laws are compiled here (each alone, a fraction of a second).

The helper is a fresh interpreter (``python -c``), not a ``multiprocessing`` child, which
would import the caller's ``__main__`` again; the two processes take the next item from a
counter in a locked file.
"""
from __future__ import annotations

import itertools
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import warnings
from pathlib import Path

from numba.core import event

from auvtrack.engine import interrupt
from auvtrack.engine.batch import BatchSimulation
from auvtrack.engine.simulate import Scenario, Simulation

POLL_S = 0.2  # how often the parent checks for Ctrl-C, and the helper for its parent
# The helper imports this copy of auvtrack (its folder first on sys.path unless already on it).
_HELPER = ("import sys; root = sys.argv[1]; sys.path[:0] = [] if root in sys.path else [root]; "
           "from auvtrack.engine.precompile import _helper_main; _helper_main()")


def distinct(scenarios) -> list[Scenario]:
    """The first scenario of each distinct loop key (law class, path or not), in order."""
    seen = {}
    for sc in scenarios:
        seen.setdefault(sc.loop_key(), sc)
    return list(seen.values())


def _compile(item: tuple[str, Scenario]) -> None:
    """Compile (or load) a loop at its first call: a run's or a batch's."""
    which, scenario = item
    if which == "single":
        Simulation(scenario, save_every=0).advance(1)
    else:
        BatchSimulation([scenario, scenario], save_every=0, loop="generic").advance(1)


def _take(counter: Path) -> int:
    """The next untaken index (a counter in ``counter``, shared by the two processes)."""
    from filelock import FileLock

    with FileLock(f"{counter}.lock"):
        k = int(counter.read_text() or 0)
        counter.write_text(str(k + 1))
    return k


def _work(scenarios, take) -> None:
    while (k := take()) < len(scenarios):
        _compile(scenarios[k])
        interrupt.check()


def _helper_main() -> None:
    """The helper process: scenarios, counter and parent pid on stdin (pickled)."""
    scenarios, counter, parent = pickle.load(sys.stdin.buffer)

    def leave_with_parent():  # the parent may leave without waiting for us (Ctrl-C)
        while os.getppid() == parent:
            threading.Event().wait(POLL_S)
        os._exit(0)

    threading.Thread(target=leave_with_parent, daemon=True).start()
    warnings.simplefilter("ignore")  # the parent speaks for both (notice, warnings)
    try:
        _work(scenarios, lambda: _take(counter))
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group
        pass


class _OnFirstCompile(event.Listener):
    def __init__(self, action):
        self.action = action

    def on_start(self, ev):
        action, self.action = self.action, None
        if action is not None:
            action()

    def on_end(self, ev):
        pass


def _start_helper(todo, counter: Path, helpers: list) -> None:
    try:
        payload = pickle.dumps((todo, counter, os.getpid()))
    except Exception:  # a law that cannot be pickled: this process compiles alone
        return
    package_root = str(Path(__file__).resolve().parents[1])
    try:  # (called inside numba's compile: nothing may escape)
        proc = subprocess.Popen([sys.executable, "-c", _HELPER, package_root],
                                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:  # no interpreter to start: this process compiles alone
        return
    helpers.append(proc)
    try:
        proc.stdin.write(payload)
        proc.stdin.close()
    except OSError:  # it exited at once: nothing lost, this process goes on alone
        pass


def precompile(scenarios) -> int:
    """Compile (or load from the disk cache) the loops and laws the scenarios run, with a
    helper process when something must compile and this machine has two cores or more;
    returns how many distinct laws there were. Ctrl-C stops the helper too."""
    laws = distinct(scenarios)
    for sc in laws:
        sc.kernels()  # each law alone, here
    if not laws:
        return 0
    todo = [("single", laws[0]), ("rows", laws[0])]
    if (os.cpu_count() or 1) < 2:
        _work(todo, itertools.count().__next__)
        return len(laws)
    helpers = []
    with tempfile.TemporaryDirectory(prefix="auvtrack-precompile-") as tmp:
        counter = Path(tmp) / "next"
        counter.write_text("0")
        listener = _OnFirstCompile(lambda: _start_helper(todo, counter, helpers))
        try:
            with event.install_listener("numba:compile", listener):
                _work(todo, lambda: _take(counter))
            if any(proc.poll() is None for proc in helpers):  # idle until it ends: meanwhile
                Simulation(laws[0], save_every=0).measurement()  # (held laws and NMPC read it)
            for proc in helpers:
                while proc.poll() is None:
                    threading.Event().wait(POLL_S)
                    interrupt.check()
        finally:
            for proc in helpers:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    return len(laws)
