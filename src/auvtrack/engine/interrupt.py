"""Ctrl-C for work that runs off the main thread.

The command line runs each command in a worker thread and keeps the main thread free to
receive SIGINT at once — even while numba compiles a kernel (an LLVM pass, which no signal
interrupts) or IPOPT solves. On Ctrl-C it calls :func:`request`; long loops call
:func:`check` between pieces of work (``simulate`` and ``simulate_batch`` do, every piece),
which raises KeyboardInterrupt in the worker so its own clean-up runs as usual.
"""
import threading

_REQUESTED = threading.Event()


def request() -> None:
    _REQUESTED.set()


def clear() -> None:
    _REQUESTED.clear()


def requested() -> bool:
    return _REQUESTED.is_set()


def check() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed (call between pieces of work)."""
    if _REQUESTED.is_set():
        raise KeyboardInterrupt
