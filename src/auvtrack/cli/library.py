"""``auvtrack scenarios`` and ``auvtrack vehicles``: the shipped library, one line each."""
from __future__ import annotations


def add_arguments(p):
    pass


def _print_rows(rows) -> int:
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def scenarios(args) -> int:
    from auvtrack.config.scenarios import describe_builtins

    return _print_rows(describe_builtins())


def vehicles(args) -> int:
    from auvtrack.model.vehicle import describe_library

    return _print_rows(describe_library())
