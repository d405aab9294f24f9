"""``python -m dualarm``: the command line."""

from .cli import run

run()
