"""``chil resume RECORD``: continue an interrupted experiment from its run record."""

from __future__ import annotations

import click

from chil.cli.common import handle_errors


def _resume_fig2(folder, config: dict) -> None:
    from chil.experiments.figures.fig2 import Fig2Config, run_fig2

    cfg = Fig2Config(**{**config, "params": tuple(config.get("params", ()))})
    run_fig2(folder, config=cfg, resume=True)


def _resume_faults(folder, config: dict) -> None:
    from chil.experiments.fault_matrix import FaultMatrixConfig, run_fault_matrix

    cfg = FaultMatrixConfig(**{**config, "params": tuple(config.get("params", ()))})
    run_fault_matrix(folder, config=cfg, resume=True)


#: command field of run.json -> function(folder, config) that continues the run.
RESUMERS = {"reproduce fig2": _resume_fig2, "faults": _resume_faults}


@click.command("resume")
@click.argument("record", type=click.Path())
@handle_errors
def resume_cmd(record):
    """Continue an interrupted run from RECORD (its folder or run.json): completed blocks are kept."""
    from chil.records import RunRecord

    rec = RunRecord.open(record)
    meta = rec.meta
    command = meta["command"]
    if command not in RESUMERS:
        raise ValueError(
            f"{rec.path}: field 'command' is {command!r}, which cannot be resumed; "
            f"resumable commands: {', '.join(RESUMERS)}"
        )
    if meta.get("complete"):
        click.echo(f"{rec.folder}: '{command}' already complete; re-checking its blocks")
    try:
        RESUMERS[command](rec.folder, meta["config"])
    except TypeError as e:  # a config field this version does not know
        raise ValueError(f"{rec.path}: field 'config' does not fit '{command}' ({e})") from None
    click.echo(f"resumed '{command}' in {rec.folder}: complete")


#: The commands this module adds to ``chil``.
COMMANDS = (resume_cmd,)
