"""The law contract: how a control law is written for auvtrack's compiled loop.

A law reads its inputs by name, in the loop's units (lengths in L, speeds in U, times in T,
angles in rad, rudders in deg; each name carries its unit). Writing one:

1. Declare its parameters once, as a ``NamedTuple`` of floats::

       class Params(NamedTuple):
           lam_y_per_T: float
           lam_psi_per_T: float

   The packing into the loop's arrays, and the rows of a batch, follow from it.

2. Write its command, decorated with :func:`kernel`::

       @kernel
       def command(m, r, p, s):
           mu = r.yddot_d_U_per_T - 2 * p.lam_y_per_T * (m.ydot_U - r.ydot_d_U) - ...
           return stern_rudder_deg, bow_rudder_deg

   ``m`` is a :class:`Measurement`, ``r`` a :class:`ReferenceSample`, ``p`` the law's
   ``Params`` and ``s`` its own state (a float64 array of ``len(state_names)`` entries,
   read only here). It is called in every RK4 stage (or at the sampling instants only,
   with ``settings.control_period``) and must be pure: the same inputs give the same
   outputs. On a path ``m`` and ``r`` are in the path frame (y → e, ψ → ψ_r).

3. A law with a state also writes ``state_rate(m, r, p, s, yddot_U_per_T,
   psiddot_rad_per_T2, ds)``, which fills every entry of ``ds`` with ds/dt (it is not zeroed
   for you; the two accelerations are the plant's true ÿ and ψ̈, for laws that assume them
   measured), and may write ``post_step(p, s)``, which projects ``s`` in place after every
   integrator step. A law without state leaves both out.

4. The law is a frozen dataclass deriving from :class:`Controller` (its configuration:
   gains, design model, checked in ``__post_init__``) with ``Params``, ``kernels =
   Kernels(command, state_rate, post_step)``, ``params()`` returning ``Params(...)``, and for
   a state ``state_names`` (units in the names) and ``initial_state(y0, ydot0, psi0, r0)``.

5. ``check_law(MyLaw())`` compiles it, calls it once and checks its outputs, like
   gymnasium's ``check_env``.

The functions may allocate (``np.empty``, ``np.linalg``) in the loop every law runs in
(:data:`auvtrack.core.sim.GENERIC_LOOP`); the loop specialised on one law (long batches)
cannot, and such a law stays on the first. A scenario names the law by ``[controller]
kind`` (``auvtrack.control.laws``).
"""
from __future__ import annotations

import functools
import math
import re
from typing import Callable, ClassVar, NamedTuple

import numpy as np

from auvtrack.schema import ConfigError, check


class Measurement(NamedTuple):
    """What a law measures at ``t_T`` (sensor noise included); cos ψ and sin ψ of the
    measured heading are computed once for every law."""

    t_T: float
    x_L: float
    y_L: float
    psi_rad: float
    v_U: float
    r_rad_per_T: float
    ydot_U: float
    cos_psi: float
    sin_psi: float


class ReferenceSample(NamedTuple):
    """The desired trajectory at ``t_T`` and its derivatives."""

    t_T: float
    y_d_L: float
    ydot_d_U: float
    yddot_d_U_per_T: float
    psi_d_rad: float
    psidot_d_rad_per_T: float
    psiddot_d_rad_per_T2: float


def kernel(fn=None, **options):
    """Compile a law's function (numba, inlined where the law is compiled)."""
    from numba import njit

    if fn is None:
        return functools.partial(kernel, **options)
    return njit(fn, **{"inline": "always", "nogil": True, "error_model": "numpy", **options})


class Kernels(NamedTuple):
    """A law's functions (signatures in the module docstring); ``None``: no state."""

    command: Callable
    state_rate: Callable | None = None
    post_step: Callable | None = None


def _law_error(self, what: str, e: BaseException) -> ConfigError:
    if isinstance(e, SystemExit):
        did = f"called sys.exit({e.code!r})"
    else:
        did = f"raised {type(e).__name__}" + (f": {str(e).splitlines()[0]}"
                                              if str(e).strip() else "")
    return ConfigError(f"controller {self.kind!r}: {type(self).__name__}.{what}() {did}")


def _call(self, method, what, *args):
    try:
        return method(self, *args)
    except KeyboardInterrupt:
        raise
    except ConfigError:
        raise
    except BaseException as e:  # the law's own code: sys.exit and BaseException too
        raise _law_error(self, what, e) from None


def _checked_params(method):
    @functools.wraps(method)
    def params(self):
        out = _call(self, method, "params")
        cls = type(self)
        check(isinstance(out, cls.Params), f"{cls.__name__}.params() must return "
              f"{cls.__name__}.Params(...), got {type(out).__name__}")
        for name, value in zip(out._fields, out):
            check(isinstance(value, (int, float, np.integer, np.floating))
                  and not isinstance(value, (bool, np.bool_)),
                  f"{cls.__name__}.params().{name} must be a number, got {value!r}")
            check(math.isfinite(value), f"{cls.__name__}.params().{name} = {value} is not "
                  "finite")
        return out
    return params


def _checked_state(method):
    @functools.wraps(method)
    def initial_state(self, *args):
        name = type(self).__name__
        out = np.asarray(_call(self, method, "initial_state", *args), dtype=np.float64)
        check(out.ndim == 1, f"{name}.initial_state must return a 1-D array, got shape "
              f"{out.shape}")
        check(bool(np.all(np.isfinite(out))), f"{name}.initial_state holds a non-finite value")
        check(out.size == len(self.state_names), f"{name}.initial_state has {out.size} "
              f"entries but state_names names {len(self.state_names)}")
        return out
    return initial_state


class Controller:
    """Base class of every control law (the module docstring is its template). ``kind``
    defaults to the class's import path ``module:Class``."""

    kind: ClassVar[str]
    Params: ClassVar[type]
    kernels: ClassVar[Kernels]
    state_names: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "kind" not in cls.__dict__:
            cls.kind = f"{cls.__module__}:{cls.__qualname__}"
        if "params" in cls.__dict__:
            cls.params = _checked_params(cls.__dict__["params"])
        if "initial_state" in cls.__dict__:
            cls.initial_state = _checked_state(cls.__dict__["initial_state"])

    def params(self):
        raise NotImplementedError(f"{type(self).__name__} must define params()")

    def initial_state(self, y0: float, ydot0: float, psi0: float, r0: float) -> np.ndarray:
        """Controller state at t = 0 given the first measurement (L, U, rad, rad/T)."""
        return np.zeros(0)

    def initial_states(self, y0: np.ndarray, ydot0: np.ndarray, psi0: np.ndarray,
                       r0: np.ndarray) -> np.ndarray:
        """:meth:`initial_state` of n runs (arrays of n first measurements) as an (n, k)
        array; a law may compute it at once, the same numbers (here: run by run)."""
        rows = [self.initial_state(*a) for a in zip(*(np.asarray(v, dtype=float).tolist()
                                                      for v in (y0, ydot0, psi0, r0)))]
        return np.array(rows, dtype=np.float64).reshape(len(rows), len(self.state_names))

    def packed_params(self) -> np.ndarray:
        """:meth:`params` as the loop's array (the order of ``Params``' fields)."""
        return np.array(tuple(self.params()), dtype=np.float64)


# --- the law's functions as the loop calls them -----------------------------------------
# The loop passes arrays (``auvtrack.core.sim`` COMMAND_SIGNATURE ...); a law's functions are
# called through adapters that name them, generated from the law's Params.

_ADAPTERS = '''
def command(t, meas, ref, cp, cs):
    return _command(_M(t, {meas}), _R(t, {ref}), _P({cp}), cs)

def state_rate(t, meas, ref, cp, cs, ydd, psidd, dcs):
    _state_rate(_M(t, {meas}), _R(t, {ref}), _P({cp}), cs, ydd, psidd, dcs)

def post_step(cp, cs):
    _post_step(_P({cp}), cs)
'''


def _items(array: str, n: int) -> str:
    return ", ".join(f"{array}[{i}]" for i in range(n))


def _nothing_rate(m, r, p, s, ydd, psidd, ds):
    pass


def _nothing_after(p, s):
    pass


def _adapters(cls) -> tuple[Callable, Callable, Callable]:
    """The three adapter functions of ``cls`` (plain Python, for numba to compile)."""
    command, state_rate, post_step = cls.kernels
    scope = {"__name__": cls.__module__, "_M": Measurement, "_R": ReferenceSample, "_P": cls.Params,
             "_command": command, "_state_rate": state_rate or kernel(_nothing_rate),
             "_post_step": post_step or kernel(_nothing_after)}
    source = _ADAPTERS.format(meas=_items("meas", len(Measurement._fields) - 1),
                              ref=_items("ref", len(ReferenceSample._fields) - 1),
                              cp=_items("cp", len(cls.Params._fields)))
    exec(compile(source, f"<law adapters of {cls.__qualname__}>", "exec"), scope)
    return scope["command"], scope["state_rate"], scope["post_step"]


def _typing_error(cls, what: str, e: Exception) -> ConfigError:
    """One line from numba's typing error: the law's function, where in its file, why."""
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    name = getattr(getattr(cls.kernels, what), "__name__", what)
    where = next((f"{path}:{line}" for path, line in
                  re.findall(r"^During: .* at (.+?) \((\d+)\)$", text, re.M)
                  if "<law adapters" not in path), "")
    why = next((ln for ln in lines if not ln.startswith(("Failed in ", "During: ", "File "))),
               type(e).__name__)
    signature = re.search(r"^ *>>> (.+)$", text, re.M)
    if signature:
        why = f"{why.rstrip(':')}: {signature.group(1).strip()}"
    at = f" at {where}" if where else ""
    return ConfigError(f"controller {getattr(cls, 'kind', cls.__name__)!r}: "
                       f"{cls.__name__}.kernels.{what} ({name}) does not compile{at}: {why}")


@functools.cache
def compiled_law(cls) -> Kernels:
    """``cls``'s functions compiled alone for the loop every law runs in (first-class
    function arguments of :data:`auvtrack.core.sim.GENERIC_LOOP`); compiled once per process."""
    from numba import njit
    from numba.core.errors import NumbaError

    from auvtrack.core import sim

    out = []
    stateless = cls.kernels.state_rate is None and cls.kernels.post_step is None
    for what, fn, sig in zip(Kernels._fields, _adapters(cls),
                             (sim.COMMAND_SIGNATURE, sim.STATE_RATE_SIGNATURE,
                              sim.POST_STEP_SIGNATURE)):
        if stateless and what != "command":  # never called: the loop's shared no-ops
            out.append(_no_state()[what])
            continue
        try:
            out.append(njit(sig, nogil=True, error_model="numpy")(fn))
        except NumbaError as e:
            raise _typing_error(cls, what, e) from e  # numba's message kept for --debug
    return Kernels(*out)


def _rate_of_nothing(t, meas, ref, cp, cs, ydd, psidd, dcs):
    pass


def _nothing_after_step(cp, cs):
    pass


@functools.cache
def _no_state() -> dict:
    """state_rate and post_step of a law without state, compiled once for every such law
    (from the disk cache)."""
    from auvtrack.core import jit, sim

    out = {"state_rate": jit(_rate_of_nothing), "post_step": jit(_nothing_after_step)}
    for name, sig in (("state_rate", sim.STATE_RATE_SIGNATURE),
                      ("post_step", sim.POST_STEP_SIGNATURE)):
        if hasattr(out[name], "compile"):  # not under NUMBA_DISABLE_JIT
            out[name].compile(sig)
    return out


@functools.cache
def inlined_law(cls) -> Kernels:
    """``cls``'s functions for a loop specialised on the law (inlined into it)."""
    return Kernels(*(kernel(fn) for fn in _adapters(cls)))


# --- checking a law ---------------------------------------------------------------------

def _is_compiled(fn) -> bool:
    from numba.core.config import DISABLE_JIT
    from numba.core.dispatcher import Dispatcher

    return isinstance(fn, Dispatcher) or (DISABLE_JIT and callable(fn))


def check_class(cls, where: str = "controller"):
    """``cls`` if it is a usable law class, else ConfigError saying what is missing."""
    name = getattr(cls, "__name__", repr(cls))
    import dataclasses

    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ConfigError(f"{where}: {name} is not a subclass of auvtrack.Controller")
    if not dataclasses.is_dataclass(cls):
        raise ConfigError(f"{where}: {name} must be a frozen dataclass (its configuration)")
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and issubclass(params, tuple)
            and hasattr(params, "_fields")):
        raise ConfigError(f"{where}: {name}.Params must be a NamedTuple of floats declaring "
                          "the law's parameters (see the migration page for laws that "
                          "index cp by position)")
    kernels = getattr(cls, "kernels", None)
    if not isinstance(kernels, Kernels):
        raise ConfigError(f"{where}: {name}.kernels must be auvtrack.Kernels(...)")
    for fname, fn in zip(Kernels._fields, kernels):
        if (fn is not None or fname == "command") and not _is_compiled(fn):
            raise ConfigError(f"{where}: {name}.kernels.{fname} must be a compiled function "
                              "(@auvtrack.kernel)")
    if cls.state_names and kernels.state_rate is None:
        raise ConfigError(f"{where}: {name} has {len(cls.state_names)} state_names but no "
                          "state_rate (Kernels(command, state_rate, post_step))")
    return cls


def _require(condition, message: str) -> None:
    if not condition:
        raise ConfigError(message)


# A measurement and reference to call a law at (a small tracking error, nonzero rates).
_PROBE_MEAS = (0.0, 0.1, 0.05, 0.02, 0.01, 0.03)  # x_L y_L psi_rad v_U r_rad_per_T ydot_U
_PROBE_REF = (0.2, 0.01, 0.0, 0.1, 0.0, 0.0)


def check_law(law, where: str = "controller"):
    """Check a law as the loop will use it, like gymnasium's ``check_env``: a class is
    checked for the contract's parts; an instance is also compiled and called once
    (command, state_rate, post_step at a small tracking error), and its outputs are checked:
    two finite rudder angles, the state left unchanged by ``command``, every entry of
    ``ds`` written with a finite rate, a finite state after ``post_step``, sizes as
    ``state_names`` says. ConfigError (one line) on the first failure; returns ``law``."""
    if isinstance(law, type):
        return check_class(law, where)
    cls = check_class(type(law), where)
    name = cls.__name__
    cp = law.packed_params()
    y, psi, v, r, ydot = (_PROBE_MEAS[i] for i in (1, 2, 3, 4, 5))
    cs = law.initial_state(y, ydot, psi, r)
    command, state_rate, post_step = compiled_law(cls)
    meas = np.array([*_PROBE_MEAS, math.cos(psi), math.sin(psi)])
    ref = np.array(_PROBE_REF)
    before = cs.copy()
    stern, bow = command(0.0, meas, ref, cp, cs)
    _require(math.isfinite(stern) and math.isfinite(bow),
          f"{where}: {name}.kernels.command gave ({stern}, {bow}) deg, not two finite angles")
    _require(np.array_equal(cs, before), f"{where}: {name}.kernels.command changed the state "
          "(it may only read it; state_rate gives its rate)")
    if cs.size:
        ds = np.full(cs.size, np.nan)
        state_rate(0.0, meas, ref, cp, cs, 0.01, 0.001, ds)
        bad = [n for n, d in zip(cls.state_names, ds) if not math.isfinite(d)]
        _require(not bad, f"{where}: {name}.kernels.state_rate left d/dt of {', '.join(bad)} "
              "unwritten or non-finite (it must write every entry of ds)")
        post_step(cp, cs)
        _require(bool(np.all(np.isfinite(cs))), f"{where}: {name}.kernels.post_step made the "
              "state non-finite")
    return law
