"""The ``chil`` command line.

Every command module lists its commands in ``COMMANDS`` (and the figures it reproduces in
``REPRODUCE``); they are added to the root group and to ``reproduce`` here. Exit codes are
documented in ``chil --help`` and docs/cli.md.
"""

from __future__ import annotations

import sys

import click

from chil.cli import (
    apps_cmds,
    bench_cmds,
    chip_cmds,
    common,
    drift_cmds,
    params_cmds,
    perf_cmds,
    plan_cmds,
    records_cmds,
    reliability_cmds,
    reproduce_fig2,
    study_cmds,
    sweep_cmds,
)

#: The command modules, in the order ``chil --help`` lists their commands.
COMMAND_MODULES = (
    params_cmds,
    chip_cmds,
    reproduce_fig2,
    perf_cmds,
    apps_cmds,
    records_cmds,
    reliability_cmds,
    bench_cmds,
    drift_cmds,
    sweep_cmds,
    study_cmds,
    plan_cmds,
)

EXIT_CODES = common.EXIT_CODES


@click.group(
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog="Exit codes: " + "; ".join(f"{k} {v}" for k, v in common.EXIT_CODES.items()),
)
@click.version_option(package_name="chil")
@click.pass_context
def cli(ctx):
    """chil: program microring weight banks by chip-in-the-loop optimisation."""
    common.install_progress(ctx)


@cli.group()
def reproduce():
    """Reproduce a figure or table of the paper (one command each)."""


for _module in COMMAND_MODULES:
    for _command in _module.COMMANDS:
        cli.add_command(_command)
    for _command in getattr(_module, "REPRODUCE", ()):
        reproduce.add_command(_command)


def main(argv=None):
    """Run the ``chil`` command line (``argv``: the arguments, default ``sys.argv[1:]``); returns the exit code."""
    try:
        return cli.main(args=argv, prog_name="chil", standalone_mode=True)
    except SystemExit as e:  # click exits; keep the code
        if e.code not in (0, None):
            raise
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
