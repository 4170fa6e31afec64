"""Commands on run records: ``chil resume RECORD`` continues an interrupted run, ``chil plot RECORD`` draws one."""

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


#: command field of run.json -> function(folder, config) that continues the run (the experiments that write
#: their own run.json); the commands in ``CLI_RESUMABLE`` are continued by calling them again.
RESUMERS = {"reproduce fig2": _resume_fig2, "faults": _resume_faults}

#: Commands whose run.json holds their options (``config.cli``): resumed by running them again with
#: ``--resume`` on the same folder (completed parts are kept, the rest is done).
CLI_RESUMABLE = ("program", "track", "sweep", "compare", "study")


def _resume_cli(rec, meta: dict) -> None:
    """Invoke the recorded command again, with its recorded options and ``--resume``, on the record's folder."""
    ctx = click.get_current_context()
    root = ctx.find_root()
    cmd = root.command.get_command(root, meta["command"])  # type: ignore[attr-defined]
    params = meta["config"].get("cli")
    if cmd is None or not isinstance(params, dict):
        raise ValueError(f"{rec.path}: field 'config' has no 'cli' options to run {meta['command']!r} again")
    known = {p.name for p in cmd.params}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"{rec.path}: field 'config.cli' has options {unknown} that '{meta['command']}' does not know")
    multiple = {p.name for p in cmd.params if getattr(p, "multiple", False)}
    args = {k: (tuple(v) if k in multiple and isinstance(v, list) else v) for k, v in params.items()}
    args.update(_folder_option(meta["command"], rec))
    ctx.invoke(cmd, **args, resume=True, force=False)


def _folder_option(command: str, rec) -> dict:
    """The option naming the record's folder, pointed at where the record is now (it may have been moved)."""
    folder = str(rec.folder)
    if command == "program":
        return {"record_dir": folder}
    if command == "study":  # the record is OUT/NAME.partial
        return {"out_dir": str(rec.folder.parent)}
    if command == "track":
        return {"out": folder}
    return {"out_dir": folder}


@click.command("resume")
@click.argument("record", type=click.Path())
@handle_errors
def resume_cmd(record):
    """Continue an interrupted run from RECORD (its folder or run.json): completed parts are kept.

    Resumable: chil program --record, track, sweep, compare, study, faults and reproduce fig2.
    """
    from chil.records import RunRecord

    rec = RunRecord.open(record)
    meta = rec.meta
    command = meta["command"]
    if command not in RESUMERS and command not in CLI_RESUMABLE:
        raise ValueError(
            f"{rec.path}: field 'command' is {command!r}, which cannot be resumed; "
            f"resumable commands: {', '.join([*RESUMERS, *CLI_RESUMABLE])}"
        )
    if meta.get("complete"):
        click.echo(f"{rec.folder}: '{command}' already complete; re-checking what it holds")
    if command in CLI_RESUMABLE:
        _resume_cli(rec, meta)
    else:
        try:
            RESUMERS[command](rec.folder, meta["config"])
        except TypeError as e:  # a config field this version does not know
            raise ValueError(f"{rec.path}: field 'config' does not fit '{command}' ({e})") from None
    click.echo(f"resumed '{command}' in {rec.folder}: complete")


@click.command("plot")
@click.argument("record", type=click.Path())
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="folder for the PNGs (default: RECORD/plots, or FILE-plots beside a file); figures there are replaced",
)
@handle_errors
def plot_cmd(record, out):
    """Draw a run record into PNGs: a programming run's precision per iteration per ring and heater currents, a
    preparation's bring-up spectra and initialisation, a channel plan; track, sweep and compare records."""
    from chil.experiments.record_plots import plot_record
    from chil.run_folder import check_folder

    if out is not None:
        check_folder(out, option="--out", force=True)
    for path in plot_record(record, out):
        click.echo(str(path))


#: The commands this module adds to ``chil``.
COMMANDS = (resume_cmd, plot_cmd)
