"""Control laws in plain Python, for prototyping: sampled at a control period and held.

A law is a callable, or an object with ``__call__`` and optionally ``reset(scenario)``::

    law(t_T, measurement, reference, actuators) -> (stern_deg, bow_deg)

called at t = 0, h, 2h, ... before t_final (h the control period, a whole number of steps
dt: the scenario's ``settings.control_period``, else :data:`DEFAULT_CONTROL_PERIOD`; the
final sample at t_final records the last command held); its command is held over
the next h (digital control, zero-order hold) while the compiled RK4 loop
integrates the plant. ``reset(scenario)`` is called once before the first sample with the
scenario being run (the design model a law may use is the user's to choose; the truth is
``scenario.vehicle``). The arguments, every number with its unit in its name:

- ``measurement``: :class:`~auvtrack.control.contract.Measurement`, what the sensors read
  at t (noise included), the compiled law's, field for field and in the same units;
- ``reference``: :class:`ReferenceView`, the desired trajectory at t (the fields of
  :class:`~auvtrack.control.contract.ReferenceSample`), and ``reference.at(t)`` at any other
  time(s) — a preview over a horizon, as a model-predictive law needs;
- ``actuators``: :class:`Actuators`, where the rudders are now (after saturation and rate
  limit) and their limits.

Unlike a compiled law (:mod:`auvtrack.control.laws`), the object may keep any state between
calls (warm starts of an optimizer, filters, logs) and call anything (scipy, CasADi). It
costs a Python call per sample; ``bench/bench_python_law.py`` measures how much.

On the command line, ``auvtrack run --python-law FILE.py:NAME`` (or ``module:NAME``) runs
a scenario with such a law in place of its controller (:func:`load_python_law`); :mod:`auvtrack.engine.python_loop` flies it.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar, NamedTuple

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.control.contract import Measurement, ReferenceSample  # noqa: F401 (the law's)
from auvtrack.control.laws import Controller, Kernels, kernel
from auvtrack.model.references import Reference

DEFAULT_CONTROL_PERIOD = 0.05  # T, when the scenario sets no settings.control_period
PROGRESS_EVERY_S = 0.25  # at most one progress call per this long (s)


class LawError(TypeError, ValueError):
    """The law broke its contract (a command that is not two finite angles) or raised."""


def reference_sample(reference: Reference, t) -> ReferenceSample:
    """``reference`` at time(s) ``t`` (T), the fields of a compiled law's (a scalar t gives
    floats, an array of times arrays)."""
    scalar = np.ndim(t) == 0
    r = reference.evaluate(t)
    cols = [r[:, j] for j in range(6)]
    if scalar:
        return ReferenceSample(float(t), *(float(c[0]) for c in cols))
    return ReferenceSample(np.asarray(t, dtype=float), *cols)


@dataclass(frozen=True)
class ReferenceView:
    """The reference at the sampling time ``now.t_T`` (``now``) and at any time (``at``)."""

    now: ReferenceSample
    reference: Reference = field(repr=False)

    def __getattr__(self, name):  # reference.y_d_L etc.: the fields of ``now``
        if name in ReferenceSample._fields:
            return getattr(self.now, name)
        raise AttributeError(name)

    def at(self, t) -> ReferenceSample:
        """The reference at time(s) ``t`` (T): any times, ahead of now for a preview."""
        return reference_sample(self.reference, t)


class Actuators(NamedTuple):
    """The rudders as they are at the sample (deg), and their limits (``inf``, 0: none)."""

    delta_s_deg: float
    delta_b_deg: float
    limit_deg: float
    rate_limit_deg_per_T: float


@kernel
def _held_elsewhere(m, r, p, s):
    return 0.0, 0.0  # never used: the Python law's command is held in every stage


class _NoParams(NamedTuple):
    pass


@dataclass(frozen=True)
class PythonLaw(Controller):
    """Marks a scenario whose command comes from a plain-Python law (this module), sampled
    every ``control_period_T``. ``source`` says where the law came from and
    ``source_sha256`` hashes its file (empty for a law made in the running program);
    ``replaces`` is the kind of the scenario's own controller. The law itself is
    :attr:`law` (not part of the configuration: use :func:`python_scenario`)."""

    source: str = "a Python callable"
    source_sha256: str = ""
    replaces: str = ""
    control_period_T: float = DEFAULT_CONTROL_PERIOD
    law: Any = field(default=None, init=False, compare=False, repr=False)

    kind: ClassVar[str] = "python"
    Params: ClassVar[type] = _NoParams
    kernels: ClassVar[Kernels] = Kernels(_held_elsewhere)

    def params(self):
        return _NoParams()

    def describe(self) -> str:
        """One line for a report or a figure title."""
        instead = f" in place of the scenario's {self.replaces} law" if self.replaces else ""
        return (f"Python law {self.source}, sampled every {self.control_period_T:g} T"
                f"{instead}")


# --- loading a law by name (the command line's --python-law) ---------------------------

def _first_line(e: BaseException) -> str:
    try:
        text = str(e).splitlines()[0] if str(e) else ""
    except Exception:  # a user's exception whose __str__ fails
        text = ""
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def user_failure(e: BaseException) -> str:
    """What user code did, in a few words: ``called sys.exit(3)`` or ``raised X: ...``.
    Anything a law or its module raises is its error, sys.exit and BaseException
    subclasses (GeneratorExit, a custom one) included; only Ctrl-C is not."""
    if isinstance(e, SystemExit):
        return f"called sys.exit({e.code!r})"
    return f"raised {_first_line(e)}"


def _import_file(path: Path, where: str):
    """The module of the file ``path`` (its folder put first on sys.path, so that it can
    import its own helpers beside it)."""
    path = path.resolve()
    name = path.stem if path.stem.isidentifier() and path.stem not in sys.modules else \
        f"auvtrack_python_law_{hashlib.sha256(str(path).encode()).hexdigest()[:12]}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{where}: {path} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    folder = str(path.parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    sys.modules[name] = module  # a dataclass defined in the file needs its module
    try:
        spec.loader.exec_module(module)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # sys.exit at import included: an error of that file
        sys.modules.pop(name, None)
        raise ConfigError(f"{where}: cannot import {path} (it {user_failure(e)})") from None
    return module


def _accepts(fn, n: int) -> bool | None:
    """Whether ``fn`` can be called with ``n`` positional arguments (None: unknown)."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return None
    try:
        sig.bind(*range(n))
    except TypeError:
        return False
    return True


def _as_law(obj, where: str):
    """``obj`` if it is a law; what it returns if it is a zero-argument factory (a class,
    or a function taking no arguments); else ConfigError."""
    law_args = "(t_T, measurement, reference, actuators)"
    if not callable(obj):
        raise ConfigError(f"{where}: is a {type(obj).__name__}, not a law {law_args} or a "
                          "factory of one")
    if isinstance(obj, type) or (_accepts(obj, 4) is False and _accepts(obj, 0)):
        try:
            law = obj()
        except KeyboardInterrupt:
            raise
        except BaseException as e:
            raise ConfigError(f"{where}: the factory failed (it {user_failure(e)})") from None
        if not callable(law):
            raise ConfigError(f"{where}: the factory returned a {type(law).__name__}, not a "
                              f"law {law_args}")
        obj = law
    if _accepts(obj, 4) is False:
        raise ConfigError(f"{where}: a law is called with {law_args}, and this one cannot be; "
                          "a factory takes no arguments")
    return obj


def load_python_law(target: str, where: str = "--python-law") -> tuple[Callable, str, str]:
    """(law, source, sha256 of its file) for ``"FILE.py:NAME"`` or ``"module:NAME"``.

    NAME (dotted for an attribute of an attribute) is a law — a callable or an object with
    ``__call__`` (and optionally ``reset``) — or a zero-argument factory returning one (a
    class, or a function taking no arguments), which is called once. ConfigError (one
    line) for a missing file or module, a module that fails to import, no such NAME, or an
    object that is neither."""
    where = f"{where} {target}"
    module_part, sep, name = str(target).rpartition(":")
    if not sep or not module_part or not name:
        raise ConfigError(f"{where}: give FILE.py:NAME or module:NAME")
    if module_part.endswith(".py") or "/" in module_part or "\\" in module_part:
        path = Path(module_part)
        if not path.is_file():
            raise ConfigError(f"{where}: no such file {path}")
        module = _import_file(path, where)
    else:
        try:
            module = importlib.import_module(module_part)
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # sys.exit at import included
            raise ConfigError(f"{where}: cannot import {module_part!r} (it {user_failure(e)});"
                              " a file is given as FILE.py:NAME") from None
    obj = module
    for part in name.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{where}: {module_part} has no {name!r}")
        obj = getattr(obj, part)
    file = getattr(module, "__file__", None)
    digest = hashlib.sha256(Path(file).read_bytes()).hexdigest() if file else ""
    return _as_law(obj, where), str(target), digest


class GuardedLaw:
    """``law`` whose own exceptions become :class:`LawError` (one line: what it raised and
    when), for the command line; ``reset`` is passed on when the law has one."""

    def __init__(self, law: Callable, source: str):
        self.law, self.source = law, source
        if hasattr(law, "reset"):
            self.reset = self._reset

    def _reset(self, scenario) -> None:
        try:
            self.law.reset(scenario)
        except KeyboardInterrupt:
            raise
        except BaseException as e:
            raise LawError(f"{self.source}: reset {user_failure(e)}") from None

    def __call__(self, t_T, measurement, reference, actuators):
        try:
            return self.law(t_T, measurement, reference, actuators)
        except KeyboardInterrupt:
            raise
        except BaseException as e:
            raise LawError(f"{self.source} {user_failure(e)} at t = {t_T:g} T") from None
