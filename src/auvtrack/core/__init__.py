"""Compiled kernels on plain floats and arrays (numba), wrapped by the typed classes of ``auvtrack``.

Every kernel is compiled by :func:`jit` with :data:`JIT_OPTIONS`: releasing the GIL (the
command line's main thread then receives Ctrl-C while a kernel runs in its worker thread),
IEEE semantics for division (``error_model='numpy'``, no zero check per division in the hot
loop), never ``fastmath``, and Intel's SVML vector math library off (numba turns it on when
``icc_rt`` is installed; it rounds differently from the scalar libm, and the batch kernel
must give every run bit for bit the result of the single-run kernel). The small helpers are
``inline="always"`` (inlined in numba's IR), so each RK4 stage compiles to one function body.

The disk cache is numba's own (``cache=True``), made correct by where it lives: numba checks
only a kernel's own file for changes, while the kernels inline helpers and constants from
every module of this package, so the cache folder is named by a hash of all of this
package's sources (:data:`CACHE_DIR`): an edit anywhere in ``core`` starts a new folder. The
law a loop runs is not compiled into it (``core.sim``: the loop takes the law's functions as
arguments of a first-class function type), so the cached loop serves every law.
"""
import functools
import hashlib
import os
import sys
import warnings
from pathlib import Path

# Must precede numba's first import (it decides on SVML then); see _check_svml otherwise.
os.environ["NUMBA_DISABLE_INTEL_SVML"] = "1"

import numba  # noqa: E402
from numba import njit  # noqa: E402
from numba.core import event  # noqa: E402

JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")


def _check_svml():
    if numba.config.USING_SVML:  # numba was imported (with SVML) before auvtrack
        warnings.warn("auvtrack: numba was imported with Intel SVML on before auvtrack; "
                      "set NUMBA_DISABLE_INTEL_SVML=1 for bit-identical batch results",
                      RuntimeWarning, stacklevel=3)


_check_svml()

COMPILE_NOTICE = "auvtrack: compiling the simulation kernels, once (cached on disk afterwards)"


class _CompileNotice(event.Listener):
    """Says :data:`COMPILE_NOTICE` on stderr, once per process, when numba starts compiling
    a function of auvtrack: a cache miss (a kernel loaded from the disk cache compiles
    nothing, and nothing is said). Every command and the Python API pass through it."""

    shown = False

    def on_start(self, ev):
        fn = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        if not self.shown and (getattr(fn, "__module__", None) or "").startswith(__name__ + "."):
            self.shown = True
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)

    def on_end(self, ev):
        pass


event.register("numba:compile", _CompileNotice())


def _guard_entry_point_scan():
    """numba reads every installed package's entry points before its first compile; a
    broken package's metadata (a non-UTF-8 entry_points.txt) must not stop auvtrack's
    kernels from compiling: the scan's failure becomes one warning (no numba extension
    is loaded then)."""
    from numba.core import entrypoints

    scan = entrypoints.init_all
    if getattr(scan, "guarded_by_auvtrack", False):
        return

    def init_all():
        try:
            scan()
        except Exception as e:  # numba set its flag first: the scan is not tried again
            entrypoints._already_initialized = True
            warnings.warn(f"numba could not read the installed packages' entry points "
                          f"({type(e).__name__}: {e}); numba extensions are not loaded")

    init_all.guarded_by_auvtrack = True
    entrypoints.init_all = init_all


_guard_entry_point_scan()


def _source_hash(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


SOURCE_HASH = _source_hash(sorted(Path(__file__).parent.glob("*.py")))
CACHE_PREFIX = "numba-"
CACHE_KEEP_DAYS = 7  # other hashes' folders unused this long are removed


def _cache_dir() -> Path:
    """``$AUVTRACK_CACHE_DIR``, else ``__pycache__`` beside these sources when writable, else
    the user's cache folder; under it, a folder named by :data:`SOURCE_HASH`."""
    root = os.environ.get("AUVTRACK_CACHE_DIR")
    if root:
        base = Path(root)
    else:
        here = Path(__file__).parent / "__pycache__"
        base = here if os.access(here if here.exists() else here.parent, os.W_OK) else (
            Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "auvtrack")
    return base / f"{CACHE_PREFIX}{SOURCE_HASH}"


CACHE_DIR = _cache_dir()


def prune_cache(keep_days: float = CACHE_KEEP_DAYS) -> list[Path]:
    """Remove the cache folders of other sources not used for ``keep_days``; returns them."""
    import shutil
    import time

    removed = []
    for d in CACHE_DIR.parent.glob(f"{CACHE_PREFIX}*"):
        try:
            if d != CACHE_DIR and time.time() - d.stat().st_mtime > keep_days * 86400:
                shutil.rmtree(d)
                removed.append(d)
        except OSError:  # another process removed or uses it
            pass
    return removed


def global_names(code) -> set:
    """Global names read by ``code`` and by the functions nested in it."""
    names, stack = set(), [code]
    while stack:
        c = stack.pop()
        names.update(c.co_names)
        stack.extend(k for k in c.co_consts if hasattr(k, "co_names"))
    return names


def jit(fn=None, **options):
    """``njit`` with :data:`JIT_OPTIONS` (and ``options``), cached under :data:`CACHE_DIR`."""
    if fn is None:
        return functools.partial(jit, **options)
    options = {**JIT_OPTIONS, **options}
    if not options.get("cache"):
        return njit(fn, **options)
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(CACHE_DIR)  # read when the dispatcher makes its cache
    try:
        return njit(fn, **options)
    finally:
        numba.config.CACHE_DIR = saved
