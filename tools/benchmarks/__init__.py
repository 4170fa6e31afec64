"""The benchmarks: each writes a record (JSON) that a page writer turns into a table of docs/; run with
``python -m tools.benchmarks.NAME``."""

import shlex
import sys


def command_line(module: str, *, env: str = "") -> str:
    """The command that ran this benchmark, as a user types it: ``[env] python -m MODULE ARGS`` (``sys.argv[0]``
    is the module's file, a path of this machine, so it is left out)."""
    return (env + " " if env else "") + f"python -m {module} " + shlex.join(sys.argv[1:])
