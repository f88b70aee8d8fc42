"""``python -m auvtrack`` is the ``auvtrack`` command."""
import os
import sys

from auvtrack.cli import main


def run() -> None:
    """The ``auvtrack`` command: :func:`auvtrack.cli`, then exit at once. Every output
    is closed and on disk by then; the teardown of the numerical libraries (numba, LLVM,
    netCDF, matplotlib) would otherwise keep a finished or interrupted command alive for
    seconds."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    run()
