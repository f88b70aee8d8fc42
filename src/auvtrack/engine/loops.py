"""Which compiled loop runs a law, and its machine code for a run's argument types.

Every law runs at once in the loop compiled for every law (``core.sim.GENERIC_LOOP``: the
law's functions are first-class function arguments, compiled alone in a fraction of a
second; the loop itself compiles once per machine and is then loaded from the disk cache).
A loop specialised on one law (the law inlined, ``core.sim.inlined_loop``) is up to a fifth
faster per step in a batch but compiles for 20-30 s in each process; a batch long enough to repay that
(:data:`INLINE_RUN_STEPS`) or one asked to (``loop="inlined"``) uses it. Both give the same
numbers, bit for bit.
"""
from __future__ import annotations

import functools
import warnings

import numba
from numba.core.errors import NumbaError, NumbaExperimentalFeatureWarning
from numba.core.typing.typeof import Purpose

from auvtrack.core import CACHE_DIR, prune_cache
from auvtrack.core import sim as core
from auvtrack.control.contract import compiled_law, inlined_law

LOOPS = ("auto", "generic", "inlined")
# Run-steps (runs × steps) from which "auto" specialises a batch's loop on its law: the
# generic loop's extra cost (~0.04-0.08 µs a run-step in a batch, bench/bench_loop.py)
# then exceeds the specialised loop's compile time (~25 s).
INLINE_RUN_STEPS = 400_000_000


def check_loop(loop: str) -> str:
    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {', '.join(LOOPS)}, got {loop!r}")
    return loop


def _typeof(a):
    return numba.typeof(a, Purpose.argument)


@functools.cache
def _inlined() -> core.Loop:
    """The specialised loop's dispatchers (one specialisation per law in them)."""
    return core.inlined_loop()


class LoopChoice:
    """The loop of one law class, generic or inlined, and its entries by argument types."""

    def __init__(self, cls, inlined: bool = False):
        self.cls = cls
        self.inlined = inlined
        self._entries: dict = {}
        if inlined:
            self.law = inlined_law(cls)
            self.loop = _inlined()
        else:
            self.law = compiled_law(cls)
            self.loop = core.GENERIC_LOOP

    def entry(self, which: str, *args):
        """(machine code, law): the loop's ``which`` ("single" or "rows") for ``args`` (after
        the law's functions), compiled or loaded from the disk cache, to be called with the
        law's functions then exactly such arguments. A law the inlined loop cannot take (it
        allocates) runs in the generic loop, with one warning."""
        types = tuple(_typeof(a) for a in args)
        got = self._entries.get((which, types))
        if got is None:
            try:
                got = (self._compile(getattr(self.loop, which), types), self.law)
            except NumbaError as e:
                if not self.inlined:
                    raise
                first = next((ln for ln in str(e).splitlines() if ln.strip()), "")
                warnings.warn(f"auvtrack: {self.cls.__name__} cannot be inlined into the loop "
                              f"({first}); it runs in the generic loop", RuntimeWarning,
                              stacklevel=2)
                got = _generic_choice(self.cls).entry(which, *args)
            self._entries[(which, types)] = got
        return got

    def _compile(self, dispatcher, types):
        if numba.config.DISABLE_JIT:  # plain Python functions
            return dispatcher
        law_types = (tuple(_typeof(f) for f in self.law) if self.inlined else core.LAW_TYPES)
        with warnings.catch_warnings():  # numba's note on first-class functions
            warnings.simplefilter("ignore", NumbaExperimentalFeatureWarning)
            if self.inlined:
                return dispatcher.compile(law_types + types)
            with _compile_lock():  # a second process waits, then loads what the first saved
                prune_cache()  # other sources' folders, unused for a week
                return dispatcher.compile(law_types + types)


def choose(cls, loop: str, run_steps: float) -> LoopChoice:
    """The loop ``loop`` asks for ("auto": inlined from :data:`INLINE_RUN_STEPS` run-steps)."""
    check_loop(loop)
    if loop == "inlined" or (loop == "auto" and run_steps >= INLINE_RUN_STEPS):
        return _inlined_choice(cls)
    return _generic_choice(cls)


@functools.cache
def _generic_choice(cls) -> LoopChoice:
    return LoopChoice(cls)


@functools.cache
def _inlined_choice(cls) -> LoopChoice:
    return LoopChoice(cls, inlined=True)


class _compile_lock:
    """A lock on the cache folder while the generic loop compiles (``filelock``; none where
    the folder cannot be written)."""

    def __enter__(self):
        from filelock import FileLock

        self._lock = None
        try:
            CACHE_DIR.mkdir(parents=True, exist_ok=True)
            self._lock = FileLock(str(CACHE_DIR / "compile.lock"))
            self._lock.acquire()
        except OSError:
            self._lock = None
        return self

    def __exit__(self, *exc):
        if self._lock is not None:
            self._lock.release()
