"""``python -m benchmark``: see :mod:`benchmark.cli`."""
import sys

from .cli import main

sys.exit(main())
