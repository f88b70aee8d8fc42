"""Dotted keys into a frozen :class:`Scenario`: read a value, or derive a changed scenario.

A key is the path of ``--set`` (TOML names: ``controller.lambda``, ``disturbances.0.fraction``,
``reference.y.0.omega``); an index picks one entry of a list. Short forms:

* ``u`` is ``vehicle.coefficients.u`` (the truth plant's forward speed);
* ``coefficients.NAME`` is ``vehicle.coefficients.NAME`` (truth plant; the controller's
  design model is ``controller.design.NAME``);
* ``disturbance.FIELD`` is ``disturbances.0.FIELD``;
* ``omega`` is the frequency of every sine of the reference, both channels.

Changes are applied with ``dataclasses.replace`` so every value is validated as if it
had been written in a scenario file (about 30 µs a scenario, against 1.4 ms for
rebuilding from a mapping).
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, get_args, get_type_hints

from ..config import ConfigError, convert, key_of
from ..references import SumOfSines
from ..simulate import Scenario

PREFIXES = {"coefficients.": "vehicle.coefficients.", "disturbance.": "disturbances.0."}
ALIASES = {"u": "vehicle.coefficients.u"}
OMEGA = "omega"


def canonical(key: str) -> str:
    """The full dotted path of a key (aliases and short prefixes expanded)."""
    if key in ALIASES:
        return ALIASES[key]
    for short, full in PREFIXES.items():
        if key.startswith(short):
            return full + key[len(short):]
    return key


def targets(base: Scenario, key: str, where: str) -> tuple[str, ...]:
    """The full paths one key sets (``omega`` sets several)."""
    if key != OMEGA:
        path = canonical(key)
        get_value(base, path, where)  # fails early, with the allowed keys
        return (path,)
    ref = base.reference
    if not isinstance(ref, SumOfSines) or not (ref.y or ref.psi):
        raise ConfigError(f"{where}: omega needs a reference of kind 'sines'")
    return tuple(f"reference.{ch}.{i}.omega" for ch in ("y", "psi")
                 for i in range(len(getattr(ref, ch))))


def overlap(a: tuple[str, ...], b: tuple[str, ...]) -> str | None:
    """A full path that both sets of targets write (one equal to, or inside, the other)."""
    for p in a:
        for q in b:
            if p == q or q.startswith(p + "."):
                return p
            if p.startswith(q + "."):
                return q
    return None


@functools.lru_cache(maxsize=None)
def _fields(cls) -> dict[str, tuple[str, Any, bool]]:
    """TOML key → (attribute name, type hint, inf allowed) for a dataclass."""
    hints = get_type_hints(cls)
    return {key_of(f): (f.name, hints[f.name], bool(f.metadata.get("inf", False)))
            for f in dataclasses.fields(cls) if f.init}


def _field(obj, part: str, where: str) -> tuple[str, Any, bool]:
    fields = _fields(type(obj))
    if part not in fields:
        raise ConfigError(f"{where}: unknown key {part!r} (allowed: {', '.join(sorted(fields))})")
    return fields[part]


def _index(seq: tuple, part: str, where: str) -> int:
    if not part.isdigit() or int(part) >= len(seq):
        raise ConfigError(f"{where}: no entry {part!r} (it has {len(seq)})")
    return int(part)


def get_value(obj, path: str, where: str = ""):
    """The value at ``path`` (a dotted full path) in ``obj``."""
    node = obj
    for part in path.split("."):
        here = f"{where}{'' if not where else ': '}{path}"
        if isinstance(node, tuple):
            node = node[_index(node, part, here)]
        elif dataclasses.is_dataclass(node):
            node = getattr(node, _field(node, part, here)[0])
        else:
            raise ConfigError(f"{here}: {part!r} goes below a value")
    return node


def check_value(base, path: str, value, where: str) -> None:
    """Convert ``value`` as the type of the field at ``path`` (a full path) would be, e.g.
    a choice's listed value before any run is drawn (its ranges are checked per run)."""
    node, hint, allow_inf = base, None, False
    for part in path.split("."):
        if isinstance(node, tuple):
            i = _index(node, part, f"{where}: {path}")
            node, hint = node[i], _element_hint(hint, i)
        else:
            name, hint, allow_inf = _field(node, part, f"{where}: {path}")
            node = getattr(node, name)
    convert(hint, value, where, allow_inf)


def _tree(changes: dict[str, Any]) -> dict:
    """{"a.b.c": v} → {"a": {"b": {"c": v}}}."""
    tree: dict = {}
    for path, value in changes.items():
        node = tree
        *head, last = path.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return tree


def _element_hint(hint, i: int):
    args = get_args(hint)
    return args[0] if len(args) == 2 and args[1] is Ellipsis else args[i]


def _apply_node(current, hint, sub, where: str, allow_inf: bool = False):
    """``current`` with the changes of ``sub`` (a subtree, or a leaf value)."""
    if not isinstance(sub, dict):
        return convert(hint, sub, where, allow_inf)
    if isinstance(current, tuple):
        items = list(current)
        for part, child in sub.items():
            i = _index(current, part, where)
            items[i] = _apply_node(current[i], _element_hint(hint, i), child, f"{where}.{part}",
                                   allow_inf)
        return tuple(items)
    if dataclasses.is_dataclass(current):
        return _apply_dataclass(current, sub, where)
    raise ConfigError(f"{where}: is a value, not a table")


def _apply_dataclass(obj, tree: dict, where: str):
    kwargs = {}
    for part, sub in tree.items():
        here = f"{where}.{part}" if where else part
        name, hint, allow_inf = _field(obj, part, here)
        kwargs[name] = _apply_node(getattr(obj, name), hint, sub, here, allow_inf)
    try:
        return dataclasses.replace(obj, **kwargs)
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(f"{where or 'scenario'}: {e}") from None


def apply(base: Scenario, changes: dict[str, Any], where: str = "") -> Scenario:
    """``base`` with each full dotted path set to its value, validated."""
    if not changes:
        return base
    try:
        return _apply_dataclass(base, _tree(changes), "")
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}" if where else str(e)) from None
