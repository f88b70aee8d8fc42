"""Compiled kernels on plain floats and arrays (numba), wrapped by the typed classes of ``auvtrack``.

Every kernel is compiled by :func:`jit` with :data:`JIT_OPTIONS`: cached on disk, and IEEE
semantics for division (``error_model='numpy'``), which removes a zero check per division
from the hot loop. The small helpers are ``inline="always"`` (inlined in numba's IR), so
that each RK4 stage compiles to one function body.

Kernels taking other kernels as arguments (``sim.run_one`` takes the controller's and the
reference's) are cached too. numba keys its disk cache on the argument types, and a kernel
argument's type is its dispatcher, whose identity is by default a random UUID drawn in each
process: such entries were never found again and every process recompiled (~10 s). Here a
dispatcher's identity is its qualified name and a hash of its module's source, the same in
every process. As kernels inline helpers from the other modules of this package, their cache
is also invalidated by a change to any of them (numba only checks the kernel's own file).
"""
import functools
import hashlib
from pathlib import Path

from numba import njit
from numba.core.caching import FunctionCache

JIT_OPTIONS = dict(cache=True, error_model="numpy")


@functools.cache
def _source_hash(*paths):
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:16]


_PACKAGE_HASH = _source_hash(*sorted(Path(__file__).parent.glob("*.py")))


class _PackageCache(FunctionCache):
    """numba's disk cache of a kernel, stale when its file or a module of this package changes."""

    def __init__(self, py_func, source_hash):
        super().__init__(py_func)
        self._cache_file._source_stamp = (_PACKAGE_HASH, source_hash)


def jit(fn=None, **options):
    """``njit`` with :data:`JIT_OPTIONS` (and ``options``) and an identity stable across processes."""
    if fn is None:
        return functools.partial(jit, **options)
    dispatcher = njit(fn, **{**JIT_OPTIONS, **options})
    try:
        source_hash = _source_hash(fn.__code__.co_filename)
    except OSError:  # no source file (exec, REPL): keep numba's per-process identity
        return dispatcher
    dispatcher._set_uuid(f"{fn.__module__}.{fn.__qualname__}:{source_hash}")
    if isinstance(dispatcher._cache, FunctionCache):
        dispatcher._cache = _PackageCache(fn, source_hash)
    return dispatcher
