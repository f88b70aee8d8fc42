"""A chunk's kernel inputs, stacked on a run axis, without building a scenario per run.

The runs are grouped by their categorical inputs (the values a ``choice`` drew: bow, stern
or both, or a list of numbers): each group's base scenario is built and packed once
(``Scenario.kernel_inputs``) and repeated over its runs. Every other uncertain input
declares its *slot*, the entry of a kernel array its value lands in and the factor it is
multiplied by on the way, the same arithmetic as the scenario's own packing:

=============================  ==============================================
``vehicle.coefficients.NAME``  ``coeff[NAME]`` (rudder derivatives read per radian: · π/180)
``initial.FIELD``              ``x0[FIELD]`` (``psi_deg``, ``r_deg_per_T``: · π/180)
``noise.FIELD``                ``noise_std[FIELD]`` (the same)
``disturbances.K.fraction``    ``dist[rows of K, 1]`` · ``max_input_deg`` (bow, stern, both)
``disturbances.K.t_start``     ``dist[rows of K, 2]`` (``t_end``: column 3)
``rudders.FIELD``              ``act[FIELD]``
=============================  ==============================================

A controller with a state (the adaptive estimates and filters) gets its initial state
from each run's initial state and u, one scalar call per run. An input without a slot (a
controller gain, a reference frequency, the fraction of a sway or yaw disturbance, whose
size depends on the coefficients) makes its group fall back to a scenario per run, as
does a group whose first run, packed both ways, differs in any bit.

Drawn values are checked by the piece they change (``Coefficients``, ``Initial``,
``StepDisturbance``, ...) exactly as in a scenario file; the first refused run is then
rebuilt as a scenario for the error message.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

import numpy as np

from auvtrack.schema import ConfigError
from auvtrack.control.laws import Controller, SPRWarning
from auvtrack.core.vehicle import COEFF_NAMES
from auvtrack.model.vehicle import RUDDER_DERIVATIVES
from auvtrack.engine.simulate import KernelInputs, Scenario, refuse_estimator
from auvtrack.model import keys
from auvtrack.model import keys as paths

DEG = math.pi / 180.0  # math.radians' factor
_X0 = {"x": (0, None), "y": (1, None), "psi_deg": (2, DEG), "v": (3, None),
       "r_deg_per_T": (4, DEG)}
_NOISE = {**_X0, "ydot": (5, None)}
_ACT = {"limit_deg": 0, "rate_limit_deg_per_T": 1, "servo_time_constant": 2}
_DIST_COL = {"fraction": 1, "t_start": 2, "t_end": 3}
_FORCE_CHANNELS = ("sway", "yaw")  # size scaled by rudder derivatives and u²
_FORCE_COEFFS = ("u", "Y_delta_s", "Y_delta_b", "N_delta_s", "N_delta_b")
MAX_GROUPS = 256  # distinct categorical combinations in a chunk before a scenario per run


@dataclass(frozen=True)
class Slot:
    """Where one input's value goes: ``field[(run, *index)] = value · scale``."""

    key: str
    field: str
    index: tuple[tuple, ...]  # one or more entries (a "both" disturbance has two rows)
    scale: float | None


def slot(base: Scenario, path: str) -> Slot | None:
    """The slot of a full scenario path in ``base``'s kernel inputs (None: no plain slot)."""
    parts = path.split(".")
    if parts[:2] == ["vehicle", "coefficients"] and len(parts) == 3 and parts[2] in COEFF_NAMES:
        if parts[2] in _FORCE_COEFFS and any(d.channel in _FORCE_CHANNELS
                                             for d in base.disturbances):
            return None
        per_rad = parts[2] in RUDDER_DERIVATIVES and base.vehicle.rudder_unit == "rad"
        return Slot(path, "coeff", ((COEFF_NAMES.index(parts[2]),),), DEG if per_rad else None)
    if len(parts) == 2 and parts[0] == "initial" and parts[1] in _X0:
        i, scale = _X0[parts[1]]
        return Slot(path, "x0", ((i,),), scale)
    if len(parts) == 2 and parts[0] == "noise" and parts[1] in _NOISE:
        i, scale = _NOISE[parts[1]]
        return Slot(path, "noise_std", ((i,),), scale)
    if len(parts) == 2 and parts[0] == "rudders" and parts[1] in _ACT:
        return Slot(path, "act", ((_ACT[parts[1]],),), None)
    if len(parts) == 3 and parts[0] == "disturbances" and parts[1].isdigit() \
            and parts[2] in _DIST_COL and int(parts[1]) < len(base.disturbances):
        k = int(parts[1])
        d = base.disturbances[k]
        c = base.vehicle.coefficients
        first = sum(len(e.rows(c)) for e in base.disturbances[:k])
        rows = range(first, first + len(d.rows(c)))
        col = _DIST_COL[parts[2]]
        if col == 1 and d.channel in _FORCE_CHANNELS:
            return None
        return Slot(path, "dist", tuple((r, col) for r in rows),
                    d.max_input_deg if col == 1 else None)
    return None


@dataclass(frozen=True)
class Plan:
    """How one categorical group is packed: its base inputs and the slots (None: fall back)."""

    base: Scenario
    inputs: KernelInputs
    slots: tuple[Slot, ...] | None
    initial_state: bool  # the controller's initial state follows x0 and u


def _has_state(controller: Controller) -> bool:
    return type(controller).initial_state is not Controller.initial_state


def plan(spec, combo: tuple) -> Plan:
    """The plan of the runs whose categorical inputs drew ``combo`` (value indices)."""
    cached = _PLANS.get((spec.hash, spec.label, combo))
    if cached is not None:
        return cached
    changes = {}
    for u, j in zip(_categorical(spec), combo):
        for p in u.paths:
            changes[p] = u.dist.values[int(j)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)  # shown once, for the spec's base
        base = paths.apply(spec.base, changes, spec.label)
    inputs = base.kernel_inputs()
    # a path's guidance state starts from the initial position: packed per run
    slots = None if base.reference.is_path else []
    for u in spec.uncertain if slots is not None else ():
        if u.categorical:
            continue
        for p in u.paths:
            s = slot(base, p)
            if s is None:
                slots = None
                break
            slots.append(dataclasses.replace(s, key=u.key))
        if slots is None:
            break
    moves = slots is not None and any(
        s.field == "x0" or (s.field == "coeff" and s.index == ((COEFF_NAMES.index("u"),),))
        for s in slots)
    out = Plan(base, inputs, tuple(slots) if slots is not None else None,
               moves and _has_state(base.controller))
    if len(_PLANS) > 64:
        _PLANS.clear()
    _PLANS[(spec.hash, spec.label, combo)] = out
    return out


_PLANS: dict = {}


def _categorical(spec):
    return [u for u in spec.uncertain if u.categorical]


def _combos(spec, values: dict, n: int) -> tuple[list[tuple], np.ndarray]:
    """(distinct categorical combinations, index of each run's combination)."""
    cats = _categorical(spec)
    if not cats:
        return [()], np.zeros(n, np.int64)
    codes = np.column_stack([np.asarray(values[u.key], np.int64) for u in cats])
    uniq, inverse = np.unique(codes, axis=0, return_inverse=True)
    return [tuple(int(v) for v in row) for row in uniq], inverse.reshape(-1)


def _fill(p: Plan, runs: np.ndarray, values: dict) -> dict[str, np.ndarray]:
    """The stacked arrays of one group, by field name."""
    n = runs.size
    out = {name: np.repeat(np.asarray(getattr(p.inputs, name))[None], n, axis=0)
           for name in KernelInputs._fields if name != "run_id"}
    out["run_id"] = runs.astype(np.int64)
    for s in p.slots:
        v = np.asarray(values[s.key], dtype=float)
        if s.scale is not None:
            v = v * s.scale
        for idx in s.index:
            out[s.field][(slice(None), *idx)] = v
    if p.initial_state:  # as Scenario.kernel_inputs, on the runs' own numbers
        x0, cs0 = out["x0"], out["cs0"]
        psi = x0[:, 2].tolist()
        sin = np.array([math.sin(a) for a in psi])  # libm's, as the scalar packing
        cos = np.array([math.cos(a) for a in psi])
        ydot0 = out["coeff"][:, COEFF_NAMES.index("u")] * sin + x0[:, 3] * cos \
            + p.base.current.velocity_U()[1]
        cs0[:, :] = p.base.controller.initial_states(x0[:, 1], ydot0, x0[:, 2], x0[:, 4])
    return out


def fill(p: Plan, runs: np.ndarray, values: dict) -> KernelInputs:
    """The stacked kernel inputs of ``runs`` by the plan ``p`` (its ``slots`` known; made
    once by :func:`plan`, it serves any number of fills), ``values`` drawn for those runs."""
    arrays = _fill(p, np.asarray(runs, np.int64), values)
    arrays["npieces"] = arrays["npieces"].astype(np.int64)
    return KernelInputs(**arrays)


def _slow(spec, runs: np.ndarray, values: dict) -> dict[str, np.ndarray]:
    """A scenario per run, packed and stacked (the path every input can take)."""
    from auvtrack.engine.batch import stack_inputs

    scenarios = spec.scenarios(runs, values)
    k = stack_inputs([sc.kernel_inputs(int(r)) for sc, r in zip(scenarios, runs)])
    return k._asdict()


def _same(a: dict, k: KernelInputs) -> bool:
    return all(np.array_equal(np.asarray(a[name]), np.asarray(getattr(k, name)))
               and np.asarray(a[name]).shape == np.asarray(getattr(k, name)).shape
               for name in KernelInputs._fields)


def _pad_concat(parts: list[np.ndarray]) -> np.ndarray:
    """Concatenate on the run axis, zero-padding the other axes (padding is inert, see
    ``batch``)."""
    shape = tuple(max(s) for s in zip(*(p.shape[1:] for p in parts)))
    out = np.zeros((sum(p.shape[0] for p in parts), *shape), dtype=parts[0].dtype)
    r = 0
    for p in parts:
        out[(slice(r, r + p.shape[0]), *(slice(0, m) for m in p.shape[1:]))] = p
        r += p.shape[0]
    return out


def stacked_inputs(spec, runs: np.ndarray, values: dict) -> tuple[KernelInputs, int]:
    """(the kernel inputs of ``runs``, stacked in their order; how many runs were built as
    scenarios). ``values``: ``spec.draw(runs)``."""
    refuse_estimator(spec.base, "a campaign (auvtrack montecarlo)")
    runs = np.asarray(runs, np.int64)
    combos, which = _combos(spec, values, runs.size)
    if len(combos) > MAX_GROUPS:
        return KernelInputs(**_slow(spec, runs, values)), runs.size
    parts, order, slow = [], [], 0
    for g, combo in enumerate(combos):
        members = np.flatnonzero(which == g)
        sub = {k: v[members] for k, v in values.items()}
        p = plan(spec, combo)
        fast = p.slots is not None
        if fast:
            arrays = _fill(p, runs[members], sub)
            probe = spec.scenarios(runs[members[:1]], {k: v[:1] for k, v in sub.items()})[0]
            fast = _same({k: v[:1] for k, v in arrays.items()},
                         _stack_one(probe.kernel_inputs(int(runs[members[0]]))))
        if not fast:
            arrays = _slow(spec, runs[members], sub)
            slow += members.size
        parts.append(arrays)
        order.append(members)
    position = np.empty(runs.size, np.int64)
    position[np.concatenate(order)] = np.arange(runs.size)
    fields = {name: _pad_concat([np.asarray(a[name]) for a in parts])[position]
              for name in KernelInputs._fields}
    fields["npieces"] = fields["npieces"].astype(np.int64)
    return KernelInputs(**fields), slow


def _stack_one(k: KernelInputs) -> KernelInputs:
    from auvtrack.engine.batch import stack_inputs

    return stack_inputs([k])


def validate(spec, runs: np.ndarray, values: dict) -> None:
    """Refuse (ConfigError, the scenario's own message) the first run whose drawn values a
    piece of the scenario rejects: each changed piece is rebuilt with the run's values, and
    so is every piece above it that has checks of its own (the vehicle, the scenario)."""
    runs = np.asarray(runs, np.int64)
    pieces: dict[str, list] = {}
    for u in spec.uncertain:
        if u.categorical:
            continue
        for p in u.paths:
            head, _, name = p.rpartition(".")
            pieces.setdefault(head, []).append((name, u.key))
    combos, which = _combos(spec, values, runs.size)
    for g, combo in enumerate(combos):
        members = np.flatnonzero(which == g)
        p = plan(spec, combo)
        if p.slots is None:  # no slot: whole scenarios
            spec.scenarios(runs[members], {k: v[members] for k, v in values.items()})
            continue
        checks = []
        for head, fields in pieces.items():
            node, chain, attrs = _piece(p.base, head)
            checks.append((node, chain, [(attrs[n], k) for n, k in fields]))
        bad = _first_bad(checks, members, values)
        if bad is not None:
            spec.scenarios(runs[[bad]], {k: v[[bad]] for k, v in values.items()})
            raise ConfigError(f"{spec.label}: run {int(runs[bad])}: drawn values refused")


def _piece(base: Scenario, head: str):
    """(the dataclass at ``head``, the ancestors to rebuild above it: (parent, attribute
    or index) from the highest one with checks of its own, TOML key → attribute)."""
    node, chain = base, []
    for part in head.split("."):
        if isinstance(node, tuple):
            chain.append((node, int(part)))
            node = node[int(part)]
        else:
            name = keys._field(node, part, head)[0]
            chain.append((node, name))
            node = getattr(node, name)
    checked = [i for i, (parent, _) in enumerate(chain)
               if dataclasses.is_dataclass(parent) and hasattr(type(parent), "__post_init__")]
    chain = chain[checked[0]:] if checked else []
    return node, chain, {k: v[0] for k, v in keys._fields(type(node)).items()}


def _copy(obj, changes: dict, check: bool = True):
    """``dataclasses.replace(obj, **changes)`` for a check: a copy of the frozen dataclass
    ``obj`` with its fields changed and its ``__post_init__`` run (unless ``check`` is
    False), without the generated ``__init__`` (a class with slots takes ``replace``)."""
    cls = type(obj)
    names = _FIELDS.get(cls)
    if names is None:
        names = _FIELDS[cls] = tuple(f.name for f in dataclasses.fields(cls)
                                     if f.init and not isinstance(f.type, dataclasses.InitVar))
    if not hasattr(obj, "__dict__"):
        return dataclasses.replace(obj, **changes) if check else obj
    new = object.__new__(cls)
    own = obj.__dict__
    new.__dict__.update(own if len(own) == len(names) else  # else: cached values too
                        {k: own[k] for k in names if k in own})
    new.__dict__.update(changes)
    post = getattr(cls, "__post_init__", None)
    if check and post is not None:
        post(new)
    return new


_FIELDS: dict = {}


def _rebuild(chain, node) -> None:
    for parent, at in reversed(chain):
        node = parent[:at] + (node,) + parent[at + 1:] if isinstance(parent, tuple) \
            else _copy(parent, {at: node})


def _first_bad(checks, members: np.ndarray, values: dict) -> int | None:
    """The first of ``members`` whose values a piece refuses: a piece with a ``refused``
    class method (``Coefficients``) checks all runs at once, the others (and the pieces
    above them) are checked run by run."""
    members = np.asarray(members, np.int64)
    if not members.size:
        return None
    cols = [(node, chain, [(attr, np.asarray(values[key], float)[members])
                           for attr, key in fields]) for node, chain, fields in checks]
    stop = members.size  # the first run refused by a piece checked all at once
    at_once = []
    for node, _, fields in cols:
        refused = getattr(type(node), "refused", None)
        at_once.append(refused is not None)
        if refused is not None:
            bad = np.flatnonzero(refused(node, dict(fields)))
            if bad.size:
                stop = min(stop, int(bad[0]))
    lists = [(node, chain, [(a, v[:stop].tolist()) for a, v in fields], whole)
             for (node, chain, fields), whole in zip(cols, at_once)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SPRWarning)
        for i in range(stop):
            for node, chain, fields, whole in lists:
                try:
                    _rebuild(chain, _copy(node, {a: v[i] for a, v in fields}, not whole))
                except (ValueError, TypeError):
                    return int(members[i])
    return int(members[stop]) if stop < members.size else None
