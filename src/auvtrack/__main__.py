"""``python -m auvtrack`` is the ``auvtrack`` command."""
import sys

from auvtrack.cli import main

sys.exit(main())
