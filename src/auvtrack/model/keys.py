"""Dotted keys: the one grammar of ``--set``, a spec's ``set``, sweep axes and ``[uncertain]``.

A key is a path of TOML names: ``controller.lambda``, ``disturbances.0.fraction``,
``reference.y.0.omega``; a part made of digits picks one entry of a list. Short forms:

* ``u`` is ``vehicle.coefficients.u`` (the truth plant's forward speed);
* ``coefficients.NAME`` is ``vehicle.coefficients.NAME`` (truth plant; the controller's
  design model is ``controller.design.NAME``);
* ``disturbance.FIELD`` is ``disturbances.0.FIELD``;
* ``omega`` is the frequency of every sine of the reference, both channels.

A key resolves to one or more full paths (:func:`targets` on a built scenario,
:func:`mapping_targets` on a scenario file's raw tables), and a value is set either in the
raw tables before they are validated (:func:`set_path` on :func:`mapping_targets`, what ``--set`` and a spec's
``set`` do) or on a frozen :class:`~auvtrack.engine.simulate.Scenario` (:func:`apply`, what sweeps
and campaigns do, with ``dataclasses.replace``: every value is validated as if it had been
written in a scenario file, about 30 µs a scenario against 1.4 ms for a rebuild).
"""
from __future__ import annotations

import dataclasses
import functools
import re
import tomllib
from typing import Any, Callable, get_args, get_type_hints

from auvtrack.schema import ConfigError, convert, key_of, out_of_range

PREFIXES = {"coefficients.": "vehicle.coefficients.", "disturbance.": "disturbances.0."}
ALIASES = {"u": "vehicle.coefficients.u"}
OMEGA = "omega"
_PART = re.compile(r"[A-Za-z0-9_-]+")


def canonical(key: str) -> str:
    """The full dotted path of a key (aliases and short prefixes expanded)."""
    if key in ALIASES:
        return ALIASES[key]
    for short, full in PREFIXES.items():
        if key.startswith(short):
            return full + key[len(short):]
    return key


def check_key(key: str, where: str) -> str:
    """``key`` stripped, or one line saying why it is no key."""
    key = key.strip()
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"{where}: empty key" if not key else f"{where}: empty part in {key!r}")
    bad = next((p for p in parts if not _PART.fullmatch(p)), None)
    if bad is not None:
        raise ConfigError(f"{where}: {bad!r} is not a key name (letters, digits, _ and -)")
    return key


def parse_value(raw: str):
    """VALUE of KEY=VALUE: read as a TOML value (number, bool, array, inline table), else
    the text itself as a string."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def parse_assignment(text: str, option: str = "--set") -> tuple[str, Any]:
    """``KEY=VALUE`` → (key, value)."""
    if "=" not in text:
        raise ConfigError(f"{option} {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    return check_key(key, f"{option} {text!r}"), parse_value(raw)


# --- resolving a key -------------------------------------------------------------------

def _omega_paths(counts: dict[str, int]) -> tuple[str, ...]:
    return tuple(f"reference.{ch}.{i}.omega" for ch in ("y", "psi") for i in range(counts[ch]))


def targets(base, key: str, where: str) -> tuple[str, ...]:
    """The full paths one key sets in the built scenario ``base`` (``omega`` sets several)."""
    from auvtrack.model.references import SumOfSines

    if key != OMEGA:
        path = canonical(key)
        get_value(base, path, where)  # fails early, with the allowed keys
        return (path,)
    ref = base.reference
    if not isinstance(ref, SumOfSines) or not (ref.y or ref.psi):
        raise ConfigError(f"{where}: omega needs a reference of kind 'sines'")
    return _omega_paths({"y": len(ref.y), "psi": len(ref.psi)})


def mapping_targets(data: dict, key: str, where: str,
                    default_reference: Callable[[], dict] = dict) -> tuple[str, ...]:
    """The full paths one key sets in a scenario's raw tables (before validation);
    ``default_reference()``: the tables of the reference a scenario has when it names none."""
    if key != OMEGA:
        return (canonical(key),)
    ref = data.get("reference")
    if ref is None:  # the default reference, written out so that its sines can be set
        ref = data["reference"] = default_reference()
    if not isinstance(ref, dict) or ref.get("kind") != "sines":
        raise ConfigError(f"{where}: omega needs a reference of kind 'sines'")
    counts = {ch: len(ref.get(ch, [])) if isinstance(ref.get(ch, []), list) else 0
              for ch in ("y", "psi")}
    if not any(counts.values()):
        raise ConfigError(f"{where}: omega needs a reference of kind 'sines'")
    return _omega_paths(counts)


def overlap(a: tuple[str, ...], b: tuple[str, ...]) -> str | None:
    """A full path that both sets of targets write (one equal to, or inside, the other)."""
    for p in a:
        for q in b:
            if p == q or q.startswith(p + "."):
                return p
            if p.startswith(q + "."):
                return q
    return None


# --- setting a value in raw tables -------------------------------------------------------

def _missing_entry(prefix: str, part: str, n: int) -> ConfigError:
    if n == 0:
        return ConfigError(f"{prefix} has no entry {part} (the scenario has no {prefix}; add "
                           f"a [[{prefix}]] table to set one)")
    return ConfigError(f"{prefix} has no entry {part!r} (it has {n})")


def raw_at(data, parts) -> Any:
    """The value at ``parts`` (a key's path, split at its dots) of raw TOML tables, None
    where there is none yet."""
    node = data
    for part in parts:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def set_path(data: dict, path: str, value, where: str) -> None:
    """Set ``path`` (a full dotted path) to ``value`` in the raw tables ``data``; missing
    tables are created, a list entry must exist."""
    parts = path.split(".")
    node = data
    for i, part in enumerate(parts):
        last, prefix = i == len(parts) - 1, ".".join(parts[:i])
        try:
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise _missing_entry(prefix, part, len(node))
                if last:
                    node[int(part)] = value
                else:
                    node = node[int(part)]
            elif isinstance(node, dict):
                if last:
                    node[part] = value
                elif part not in node and parts[i + 1].isdigit():
                    raise _missing_entry(".".join(parts[:i + 1]), parts[i + 1], 0)
                else:
                    if i == 0 and part == "vehicle" and isinstance(node.get(part), str):
                        node[part] = {"base": node[part]}  # a library vehicle, with changes
                    node = node.setdefault(part, {})
            else:
                raise ConfigError(f"{prefix} is a value, not a table")
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None


# --- reading and setting values of a built scenario -----------------------------------------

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


def _index(seq: tuple, part: str, where: str, prefix: str) -> int:
    if not part.isdigit() or int(part) >= len(seq):
        e = _missing_entry(prefix, part, len(seq))
        raise ConfigError(f"{where}: {e}" if where and where != prefix else str(e))
    return int(part)


def get_value(obj, path: str, where: str = ""):
    """The value at ``path`` (a dotted full path) in ``obj``."""
    node = obj
    parts = path.split(".")
    here = f"{where}{'' if not where else ': '}{path}"
    for i, part in enumerate(parts):
        if isinstance(node, tuple):
            node = node[_index(node, part, here, ".".join(parts[:i]))]
        elif dataclasses.is_dataclass(node):
            node = getattr(node, _field(node, part, here)[0])
        else:
            raise ConfigError(f"{here}: {'.'.join(parts[:i])} is a value, not a table")
    return node


def _element_hint(hint, i: int):
    args = get_args(hint)
    return args[0] if len(args) == 2 and args[1] is Ellipsis else args[i]


def check_value(base, path: str, value, where: str) -> None:
    """Convert ``value`` as the type of the field at ``path`` (a full path) would be, e.g.
    a choice's listed value before any run is drawn (its ranges are checked per run)."""
    node, hint, allow_inf = base, None, False
    parts = path.split(".")
    for k, part in enumerate(parts):
        if isinstance(node, tuple):
            i = _index(node, part, f"{where}: {path}", ".".join(parts[:k]))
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


def _apply_node(current, hint, sub, where: str, allow_inf: bool = False):
    """``current`` with the changes of ``sub`` (a subtree, or a leaf value)."""
    if not isinstance(sub, dict):
        return convert(hint, sub, where, allow_inf)
    if isinstance(current, tuple):
        items = list(current)
        for part, child in sub.items():
            i = _index(current, part, where, where)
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
    except ArithmeticError as e:
        raise out_of_range(where or "scenario", kwargs, e) from None


def apply(base, changes: dict[str, Any], where: str = ""):
    """``base`` with each full dotted path set to its value, validated."""
    if not changes:
        return base
    try:
        return _apply_dataclass(base, _tree(changes), "")
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}" if where else str(e)) from None
