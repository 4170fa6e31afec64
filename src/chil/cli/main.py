"""The ``chil`` command line.

Every command module in ``COMMAND_MODULES`` exposes ``register(cli)`` and adds its
commands to the root group (or to ``reproduce``). Exit codes are documented in
``chil --help`` and docs/cli.md.
"""

from __future__ import annotations

import importlib
import sys

import click

from chil.cli import common

#: Modules under chil.cli that add commands; each defines register(cli).
COMMAND_MODULES = [
    "params_cmds",
    "chip_cmds",
    "reproduce_fig2",
    "perf_cmds",
    "apps_cmds",
    "records_cmds",
    "reliability_cmds",
    "bench_cmds",
    "drift_cmds",
    "sweep_cmds",
    "study_cmds",
    "plan_cmds",
]

EXIT_CODES = common.EXIT_CODES


@click.group(
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog="Exit codes: " + "; ".join(f"{k} {v}" for k, v in common.EXIT_CODES.items()),
)
@click.version_option(package_name="chil")
def cli():
    """chil: program microring weight banks by chip-in-the-loop optimisation."""


@cli.group()
def reproduce():
    """Reproduce a figure or table of the paper (one command each)."""


for _name in COMMAND_MODULES:
    importlib.import_module(f"chil.cli.{_name}").register(cli)


def main(argv=None):
    try:
        return cli.main(args=argv, prog_name="chil", standalone_mode=True)
    except SystemExit as e:  # click exits; keep the code
        if e.code not in (0, None):
            raise
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
