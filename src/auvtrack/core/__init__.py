"""Compiled kernels on plain floats and arrays (numba), wrapped by the typed classes of ``auvtrack``.

Every kernel is compiled by :func:`jit` with :data:`JIT_OPTIONS`: cached on disk, releasing
the GIL (the command line's main thread then receives Ctrl-C while a kernel runs in its worker
thread), IEEE semantics for division (``error_model='numpy'``, no zero check per division in
the hot loop), never ``fastmath``, and Intel's SVML vector math library off (numba turns it on
when ``icc_rt`` is installed; it rounds differently from the scalar libm, and the batch kernel
must give every run bit for bit the result of the single-run kernel). The small helpers are
``inline="always"`` (inlined in numba's IR), so each RK4 stage compiles to one function body.

The disk cache of kernels taking other kernels as arguments (``sim.advance`` takes the
controller's and the reference's) needs three things numba has no public API for; each is
feature-detected, and where the installed numba lacks it a correct fallback is used with a
one-line warning (numba is pinned to the tested range in pyproject.toml):

- a stable identity: numba keys its disk cache on the argument types, and a kernel
  argument's type is its dispatcher, whose identity is by default a random UUID drawn in each
  process, so such entries are never found again (each process recompiles, ~10 s). Here a
  dispatcher's identity is its qualified name and a hash of what numba compiles into it
  (:func:`code_identity`: its module's source, the sources of the compiled helpers it calls,
  in any module, and the global constants they read), the same in every process
  (:func:`stable_identity`; a user's law gets it when a scenario uses it).
  Fallback: per-process identities (correct, recompiles in each process);
- package-wide invalidation: kernels inline helpers from the other modules of this package,
  but numba only checks the kernel's own file, so the cache stamp also covers every module
  of ``core`` and the function's own :func:`code_identity`; an index that cannot be read in
  this process (it names a module of a user's law that is not importable here) is a cache
  miss, not an error. Fallback: no disk cache (correct, recompiles in each process);
- no reference counting in the inner loop (``_nrt=False``, see ``sim``). Fallback: with
  reference counting (correct, slower).

Saves to the disk cache are locked (``filelock`` on a file in the cache directory) and
write an entry's code before the index that names it, so that several processes may compile
kernels into one cache at once (``auvtrack.engine.precompile``): numba alone reads the
index, picks the next free data-file name and writes the index, then the code, so two
processes could give two kernels one file, or a reader could load a file before it is
written.
:func:`cache_shared` says whether this holds here (numba with the internals above); where
it does not, each process compiles alone.
"""
import contextlib
import functools
import hashlib
import itertools
import os
import sys
import types
import warnings
from pathlib import Path

from filelock import FileLock

# Must precede numba's first import (it decides on SVML then); see _check_svml otherwise.
os.environ["NUMBA_DISABLE_INTEL_SVML"] = "1"

import numba  # noqa: E402
from numba import njit  # noqa: E402
from numba.core.dispatcher import Dispatcher  # noqa: E402
import numpy as np  # noqa: E402
from numba.core import event  # noqa: E402

JIT_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")
TESTED_NUMBA = ((0, 68), (0, 69))  # [low, high) of the versions the fallbacks were checked on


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
        if not self.shown and getattr(fn, "__module__", "").startswith("auvtrack."):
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


@functools.cache
def _source_hash(*paths):
    h = hashlib.sha256()
    for p in paths:
        h.update(Path(p).read_bytes())
    return h.hexdigest()[:16]


_PACKAGE_HASH = _source_hash(*sorted(Path(__file__).parent.glob("*.py")))
_FROZEN = (bool, int, float, complex, str, bytes)  # globals numba compiles in as constants


def global_names(code) -> set:
    """Global names read by ``code`` and by the functions nested in it."""
    names, stack = set(), [code]
    while stack:
        c = stack.pop()
        names.update(c.co_names)
        stack.extend(k for k in c.co_consts if hasattr(k, "co_names"))
    return names


def code_identity(fn) -> str:
    """Hash of what numba compiles into ``fn``: the sources of ``fn`` and of the compiled
    functions it calls by name (``helper(...)``, ``module.helper(...)``), recursively, and
    the values of the global constants they read (``GAIN``, ``module.GAIN``: numba freezes
    them at compile time), so an edit of a helper or of a constant in another module gives
    another hash."""
    files, consts = _reach(fn)
    h = hashlib.sha256(_source_hash(*sorted(files)).encode())
    for name, value in sorted(consts, key=lambda c: c[0]):
        h.update(name.encode())
        h.update(value.tobytes() if hasattr(value, "tobytes") else repr(value).encode())
    return h.hexdigest()[:16]


def _frozen(obj) -> bool:
    if isinstance(obj, tuple):
        return all(_frozen(o) for o in obj)
    return isinstance(obj, _FROZEN + (np.ndarray, np.generic))


def _reach(fn):
    files, consts, seen, stack = set(), [], set(), [fn]
    while stack:
        f = stack.pop()
        f = getattr(f, "py_func", f)
        code = getattr(f, "__code__", None)
        if code is None or id(f) in seen:
            continue
        seen.add(id(f))
        files.add(code.co_filename)
        names = global_names(code)
        scope = getattr(f, "__globals__", {})
        for name in names:
            obj = scope.get(name)
            if isinstance(obj, types.ModuleType):
                for n in names:
                    a = getattr(obj, n, None)
                    if isinstance(a, Dispatcher):
                        stack.append(a)
                    elif _frozen(a):
                        consts.append((f"{obj.__name__}.{n}", a))
            elif isinstance(obj, Dispatcher):
                stack.append(obj)
            elif _frozen(obj):
                consts.append((f"{f.__module__}.{name}", obj))
    return files, consts


def _fallback(what: str):
    warnings.warn(f"auvtrack: numba {numba.__version__} lacks {what}; using a slower "
                  f"correct path (tested with numba {TESTED_NUMBA[0][0]}.{TESTED_NUMBA[0][1]})",
                  RuntimeWarning, stacklevel=3)


_UUID_SLOT = "_MemoMixin__uuid"  # numba's private per-dispatcher identity (None until drawn)


@functools.cache
def _features() -> dict:
    """Which of numba's internals this numba has (see the module docstring)."""
    from numba.core import caching, options

    probe = njit(lambda: 0, cache=False)
    uuid_ok = (callable(getattr(probe, "_set_uuid", None))
               and getattr(probe, _UUID_SLOT, 0) is None)
    index_file = getattr(caching, "IndexDataCacheFile", None)
    stamp_ok = (hasattr(caching, "FunctionCache")
                and "_cache_file" in caching.Cache.__init__.__code__.co_names
                and index_file is not None and hasattr(index_file, "_load_index")
                and "_source_stamp" in index_file._load_index.__code__.co_names)
    nrt_ok = hasattr(options.DefaultOptions, "_nrt")
    shared_ok = stamp_ok and all(
        hasattr(index_file, a) for a in ("_save_data", "_save_index", "_data_name", "save"))
    found = {"uuid": uuid_ok, "stamp": stamp_ok, "nrt": nrt_ok, "shared": shared_ok}
    for key, what in (("uuid", "settable dispatcher identities (the compile cache of kernels "
                               "taking law functions is per process)"),
                      ("stamp", "cache source stamps (kernels are not cached on disk)"),
                      ("nrt", "the _nrt option (the RK4 loop keeps reference counting)")):
        if not found[key]:
            _fallback(what)
    return found


def _package_cache(source_hash):
    from numba.core.caching import FunctionCache

    class PackageCache(FunctionCache):
        """numba's disk cache of a kernel, stale when its file or a module of ``core`` changes."""

        def __init__(self, py_func):
            super().__init__(py_func)
            cache_file = self._cache_file
            cache_file._source_stamp = (_PACKAGE_HASH, source_hash)
            read_index = cache_file._load_index

            def load_index():
                try:
                    return read_index()
                except Exception:  # names a module this process cannot import: start afresh
                    return {}

            cache_file._load_index = load_index
            if _features()["shared"]:
                cache_file.save = functools.partial(_locked_save, cache_file)

    return PackageCache


CACHE_LOCK_NAME = "auvtrack-cache.lock"


def cache_shared() -> bool:
    """Whether processes may compile into one disk cache at once (see the module docstring)."""
    return not numba.config.DISABLE_JIT and _features()["shared"]


@contextlib.contextmanager
def _cache_lock(directory):
    with FileLock(os.path.join(directory, CACHE_LOCK_NAME)):
        yield


def _locked_save(cache_file, key, data):
    """numba's ``IndexDataCacheFile.save``, safe beside other processes saving to the same
    cache: under the lock, the index is read afresh, the code is written, then the index."""
    with _cache_lock(cache_file._cache_path):
        overloads = cache_file._load_index()
        name = overloads.get(key)
        if name is None:
            used = set(overloads.values())
            name = next(n for n in map(cache_file._data_name, itertools.count(1))
                        if n not in used)
        cache_file._save_data(name, data)
        overloads[key] = name
        cache_file._save_index(overloads)


def stable_identity(dispatcher) -> bool:
    """Give a compiled function an identity that is the same in every process (qualified
    name and :func:`code_identity`), so kernels taking it as an argument are found in the disk
    cache again, and not found once the law or a helper it calls changed. A no-op (False) when it has no source file, already has an identity
    (it was used as an argument in this process), or numba lacks the feature."""
    if numba.config.DISABLE_JIT or not hasattr(dispatcher, "py_func"):
        return False
    fn = dispatcher.py_func
    if not _features()["uuid"] or getattr(dispatcher, _UUID_SLOT, 0) is not None:
        return False
    try:
        source_hash = code_identity(fn)
    except OSError:  # no source file (exec, REPL)
        return False
    dispatcher._set_uuid(f"{fn.__module__}.{fn.__qualname__}:{source_hash}")
    return True


def jit(fn=None, **options):
    """``njit`` with :data:`JIT_OPTIONS` (and ``options``) and an identity stable across processes."""
    if fn is None:
        return functools.partial(jit, **options)
    options = {**JIT_OPTIONS, **options}
    if numba.config.DISABLE_JIT:
        return njit(fn, **options)
    features = _features()
    if "_nrt" in options and not features["nrt"]:
        del options["_nrt"]
    if not features["stamp"]:
        options["cache"] = False
    dispatcher = njit(fn, **options)
    try:
        source_hash = code_identity(fn)
    except OSError:  # no source file (exec, REPL): keep numba's per-process identity
        return dispatcher
    stable_identity(dispatcher)
    from numba.core.caching import FunctionCache
    if features["stamp"] and isinstance(dispatcher._cache, FunctionCache):
        dispatcher._cache = _package_cache(source_hash)(fn)
    return dispatcher
