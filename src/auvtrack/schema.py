"""Building frozen dataclasses from plain mappings (TOML), rejecting anything unknown.

``build(cls, data, where)`` walks the dataclass's fields and type hints. Errors are one
line, naming the place (``scenario.toml: [controller] lambda``) and what is allowed.
A field may carry ``metadata={"key": "lambda"}`` for a TOML key that is no Python name, and
``metadata={"inf": True}`` where ``inf`` is a meaningful value (no rudder limit); any other
non-finite number is rejected, and so is any number beyond :data:`MAX_MAGNITUDE` (no
quantity of the model comes near it; beyond it squares and step counts leave floating
point) or an integer beyond 64 bits. Kinds and other names must be strings.
"""
from __future__ import annotations

import dataclasses
import math
import types
from typing import Literal, Union, get_args, get_origin, get_type_hints


MAX_MAGNITUDE = 1e12
INT64_MAX = 2**63 - 1


class ConfigError(ValueError):
    """Invalid configuration; the message is one line saying what and where."""


def out_of_range(where: str, values: dict, error: ArithmeticError) -> ConfigError:
    """The one line for values that pass every check alone but overflow together (a step
    count from ``t_final / dt``, say)."""
    nums = {k: v for k, v in values.items()
            if isinstance(v, (int, float)) and not isinstance(v, bool)}
    extreme = {k: v for k, v in nums.items() if v and not 1e-6 <= abs(v) <= 1e6} or nums
    shown = ", ".join(f"{k} = {v:g}" for k, v in extreme.items())
    return ConfigError(f"{where}: {shown or 'these values'} out of range for computing "
                       f"({error})")


def key_of(f: dataclasses.Field) -> str:
    return f.metadata.get("key", f.name)


def _type_name(tp) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        return f"list of {len(args)} numbers"
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return "table"
    return getattr(tp, "__name__", str(tp))


def convert(tp, value, where: str, allow_inf: bool = False):
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None and type(None) in get_args(tp):
            return None
        errors = []
        for a in args:
            try:
                return convert(a, value, where, allow_inf)
            except ConfigError as e:
                errors.append(e)
        raise errors[-1]
    if origin is Literal:
        if value not in get_args(tp):
            raise ConfigError(f"{where}: {value!r} is not allowed (allowed: {_type_name(tp)})")
        return value
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            if isinstance(value, dict) and dataclasses.is_dataclass(args[0]):
                value = [value]
            if not isinstance(value, (list, tuple)):
                raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
            return tuple(convert(args[0], v, f"{where}[{i}]", allow_inf)
                         for i, v in enumerate(value))
        if not isinstance(value, (list, tuple)):
            value = [value] * len(args)  # a scalar stands for every entry (λ1 = λ2)
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(convert(a, v, f"{where}[{i}]", allow_inf)
                     for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return build(tp, value, where)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if isinstance(value, int) and abs(value) > INT64_MAX:
            raise ConfigError(f"{where}: {value} is out of range (|x| <= {MAX_MAGNITUDE:g})")
        if not math.isfinite(value) and not (allow_inf and math.isinf(value) and value > 0):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        if math.isfinite(value) and abs(value) > MAX_MAGNITUDE:
            raise ConfigError(f"{where}: {value:g} is out of range (|x| <= {MAX_MAGNITUDE:g})")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        if abs(value) > INT64_MAX:
            raise ConfigError(f"{where}: {value} is out of range (a 64-bit integer)")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    raise TypeError(f"unsupported config type {tp!r} at {where}")


def build(cls, data: dict, where: str):
    """Instantiate dataclass ``cls`` from mapping ``data``; unknown keys are errors."""
    hints = get_type_hints(cls)
    fields = {key_of(f): f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} "
                          f"(allowed: {', '.join(sorted(fields))})")
    kwargs = {}
    for key, f in fields.items():
        if key in data:
            kwargs[f.name] = convert(hints[f.name], data[key], f"{where}.{key}" if where else key,
                                     f.metadata.get("inf", False))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: missing key {key!r}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from None
    except ArithmeticError as e:
        raise out_of_range(where, {key_of(f): kwargs.get(f.name) for f in fields.values()},
                           e) from None


def check(condition: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``condition`` (for ``__post_init__`` checks)."""
    if not condition:
        raise ValueError(message)


def positive(name: str, value: float) -> None:
    check(value > 0 and math.isfinite(value), f"{name} must be a positive number, got {value!r}")

