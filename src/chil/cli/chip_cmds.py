"""Commands that run on a chip, the built-in twin or a lab bench (``--bench FILE``): calibrate, program, demo.

Each gets its chip from :func:`chil.cli.chips.open_chip` and then runs the same code on it,
so options, JSON keys, records and exit codes are the same on the twin and on the bench.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click
import numpy as np

from chil.cli.chips import cpu_timer, open_chip, program_report, report_lines
from chil.cli.common import (
    EXIT_HARDWARE,
    bench_options,
    chip_options,
    cli_config,
    echo_json,
    exit_code_for,
    force_option,
    handle_errors,
    json_option,
    method_option,
    model_option,
    param_option,
    plan_option,
    preparation_args,
    record_folder,
    resume_option,
    start_record,
    stop_options,
    stop_rule_options,
)
from chil.cli.values import SEED
from chil.records import RunRecord


def _ring(text):
    if text is None:
        return None
    try:
        ring = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"--ring {text!r}: expected ROW,COL, e.g. --ring 0,3") from None
    if len(ring) != 2:
        raise click.BadParameter(f"--ring {text!r}: expected ROW,COL, e.g. --ring 0,3")
    return ring


def _load_model(path):
    """The one-ring model of ``--model``: a model file, or the model of a saved preparation."""
    import json

    from chil.control import OneRingModel

    if path is None:
        return None
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        d = None
    if isinstance(d, dict) and str(d.get("schema", "")).startswith("chil.session") and isinstance(d.get("model"), dict):
        return OneRingModel.from_json(json.dumps(d["model"]), source=f"{path} (model)")
    return OneRingModel.load(path)


@click.command("calibrate")
@chip_options
@bench_options
@click.option(
    "--ring",
    default=None,
    metavar="ROW,COL",
    help="ring to characterise, as given (default: the preparation's, cross-checked against the chip)",
)
@plan_option
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default="chil-prep.json",
    show_default=True,
    help="the whole preparation (model, initialisation, plan, chip identity, temperature, time): "
    "`chil program --prep FILE` reuses it",
)
@click.option(
    "--model-out",
    type=click.Path(dir_okay=False),
    default=None,
    help="also write the one-ring model alone here (`chil program --model FILE`)",
)
@force_option
@handle_errors
def calibrate_cmd(preset, rows, cols, seed, params, bench_path, dry_run, ring, plan, out, model_out, force):
    """Prepare the chip (one-ring model, bring-up, initialisation) and save the whole preparation, with the
    readings a later `chil program --prep` checks the chip against."""
    from chil.cli.program_run import identity, save_preparation
    from chil.control.model.build import build_model
    from chil.run_folder import check_file
    from chil.session import prepare

    check_file(out, option="--out", force=force)
    if model_out is not None:
        check_file(model_out, option="--model-out", force=force)
    ring = _ring(ring)
    with open_chip(
        bench_path=bench_path, dry_run=dry_run, preset=preset, rows=rows, cols=cols, seed=seed, params=params
    ) as chip:
        if ring is not None and not (0 <= ring[0] < chip.rows and 0 <= ring[1] < chip.cols):
            raise click.BadParameter(
                f"ring {ring} is not on this {chip.rows} x {chip.cols} bank (ROW in 0..{chip.rows - 1}, "
                f"COL in 0..{chip.cols - 1})",
                param_hint="--ring",
            )
        model = None if ring is None else build_model(chip, ring=ring)
        prep = prepare(chip, model=model, **preparation_args(plan))
        ident = identity(chip, bench_path=bench_path, preset=preset, rows=rows, cols=cols, seed=seed, params=params)
        save_preparation(prep, out, ident=ident)
        if model_out is not None:
            prep.model.save(model_out)
        chip.safe_state()
    for line in prep.report().splitlines():
        click.echo(line, err=dry_run)
    click.echo(f"preparation -> {out}" + (f"; one-ring model -> {model_out}" if model_out else ""), err=dry_run)


@click.command("program")
@chip_options
@bench_options
@click.option("--target", default="random", show_default=True, help="'random' or a .npy/.csv/.json (rows, cols) file")
@click.option(
    "--targets",
    "targets_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="program every matrix of this .npy/.json file, (n, rows, cols), against one preparation; with --record "
    "one record per target (DIR/target-000, ...)",
)
@method_option
@model_option
@click.option(
    "--prep",
    "prep_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="start from the preparation `chil calibrate` saved: a few readings check that the chip is still where "
    "the file says; only the rings that moved are re-aligned",
)
@stop_rule_options
@json_option("one JSON object")
@click.option(
    "--record",
    "record_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="write a run record (run.json + result.npz with the full history, prep.json) to this folder",
)
@force_option
@resume_option
@plan_option
@click.option(
    "--check-wiring",
    is_flag=True,
    help="with --bench: map the wiring first (chil bench-check --map) and stop with exit code 4 if a "
    "heater or meter channel is miswired",
)
@handle_errors
def program_cmd(
    preset,
    rows,
    cols,
    seed,
    params,
    bench_path,
    dry_run,
    target,
    targets_path,
    method,
    model_path,
    prep_path,
    target_bits,
    patience,
    max_iterations,
    max_lab_time_s,
    n_average,
    as_json,
    record_dir,
    force,
    resume,
    plan,
    check_wiring,
):
    """Program one target (or every one of --targets): one-ring model (unless given), initialisation from a cold
    chip (or --prep), then the method."""

    from chil.cli.program_run import (
        Unrecorded,
        check_plan_file,
        identity,
        load_targets,
        program_targets,
        save_preparation,
        session_for,
        unconnected,
        worst_outcome,
    )

    options = stop_options(target_bits, patience, max_iterations, max_lab_time_s, n_average)
    if targets_path is not None and target != "random":
        raise click.UsageError("give --target or --targets, not both")
    plan_given = click.get_current_context().get_parameter_source("plan") != click.core.ParameterSource.DEFAULT
    if prep_path is not None and (model_path is not None or plan_given):
        raise click.UsageError("--prep holds the model and the plan; it cannot be combined with --model or --plan")
    if resume and record_dir is None:
        raise click.UsageError("--resume needs --record DIR (the record to continue)")
    if prep_path is None and plan not in ("none", "auto", "fixed", "check") and not Path(plan).is_file():
        raise ValueError(
            f"--plan {plan}: the plan file does not exist; give none, auto, fixed or a file written by `chil plan`"
        )
    model = _load_model(model_path)
    door = unconnected(bench_path, preset, rows, cols, seed, params)  # what is checked before any connection
    if prep_path is None and Path(plan).is_file():
        check_plan_file(plan, door)
    targets = load_targets(target, targets_path, (door.rows, door.cols), np.random.default_rng(seed + 1))
    guard = record_folder(record_dir, option="--record", force=force, resume=resume) if record_dir else Unrecorded()
    with (
        guard as folder,
        open_chip(
            bench_path=bench_path, dry_run=dry_run, preset=preset, rows=rows, cols=cols, seed=seed, params=params
        ) as chip,
        cpu_timer() as cpu,
    ):
        config = {**cli_config(), "bench": bench_path, "preset": preset, "method": method, "plan": plan, **options}
        if folder is not None and not resume:
            start_record(folder, command="program", seed=seed)
        if check_wiring:
            _check_wiring(chip, bench_path)
        ident = identity(chip, bench_path=bench_path, preset=preset, rows=rows, cols=cols, seed=seed, params=params)
        saved = None if folder is None else Path(folder) / "prep.json"
        from_file = saved if resume and saved is not None and saved.is_file() else prep_path
        prep, check = session_for(
            chip, prep_path=from_file, model=model, preparation=preparation_args(plan), ident=ident
        )
        if saved is not None and from_file is None:
            save_preparation(prep, saved, ident=ident, spectra_folder=folder)
        trips = getattr(chip, "message_stats", lambda: {"total": {"queries": 0}})()["total"]["queries"]
        runs = program_targets(
            prep, targets, folder=folder, resume=resume, method=method, options=options, config=config, seed=seed
        )
        if hasattr(chip, "record_extra"):
            chip.record_extra["result"] = [res.summary() for res, _ in runs]
        if folder is not None and len(runs) > 1:
            RunRecord(folder).finish(status=worst_outcome(runs), targets=len(runs), check=check)
    reports = [
        program_report(chip, res, cpu_time_s=cpu.seconds, round_trips_before=trips, session=prep) for res, _ in runs
    ]
    _print(reports, runs, check, as_json=as_json, err=dry_run)
    code = max(exit_code_for(res) for res, _ in runs) if runs else 0
    if code:
        sys.exit(code)


def _print(reports, runs, check, *, as_json: bool, err: bool) -> None:
    """The result for people (or one JSON object): the report of one target, a line per target of several."""
    if as_json:
        if len(reports) == 1 and check is None:
            echo_json(reports[0])
        else:
            echo_json({"check": check, "targets": reports, "records": [None if s is None else str(s) for _, s in runs]})
        return
    if check is not None:
        moved = f"{len(check['moved'])} ring(s) moved, re-aligned" if check["realigned"] else "nothing moved"
        click.echo(
            f"{'preparation':12s} checked with {check['counters']['readings']} readings: {moved} "
            f"(largest weight change {check['largest_change']:.3f})",
            err=err,
        )
    if len(reports) == 1:
        for line in report_lines(reports[0]):
            click.echo(line, err=err)
        return
    for k, (out, (_, sub)) in enumerate(zip(reports, runs, strict=True)):
        where = "" if sub is None else f" -> {sub}"
        click.echo(
            f"target {k:3d}  {out['outcome']:11s} {out['bits']:6.2f} bit  {out['iterations']:3d} iterations  "
            f"{out['programming']['lab_time_s']:7.2f} s lab time{where}",
            err=err,
        )


def _check_wiring(chip, bench_path) -> None:
    """Stop (exit 4, heaters to their safe state) before programming if the bench is miswired."""
    from chil.bench.wiring import map_wiring

    if bench_path is None:
        raise click.UsageError("--check-wiring needs --bench FILE (the twin's wiring is its definition)")
    problems = map_wiring(chip, heat_fraction=0.1).problems(chip.config)
    if problems:
        for text in problems:
            click.echo(f"miswired: {text}", err=True)
        chip.safe_state()
        sys.exit(EXIT_HARDWARE)


@click.command("demo")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="chil-demo",
    show_default=True,
    help="folder for the figure and the JSON record",
)
@force_option
@param_option
@plan_option
@bench_options
@handle_errors
def demo_cmd(seed, out, force, params, plan, bench_path, dry_run):
    """The main job: the default method, the paper's rule and the LUT on the paper's 4x4 bank, from a cold chip."""
    from chil.cli.common import build_params
    from chil.experiments.demo import run_demo

    build_params("paper-4x4", None, None, params)  # --param checked before the run
    with (
        record_folder(out, option="--out", force=force, resumable=False) as folder,
        open_chip(
            bench_path=bench_path,
            dry_run=dry_run,
            record=str(folder / "bench-run.json") if bench_path else None,
            seed=seed,
            params=params,
        ) as chip,
    ):
        run_demo(chip, seed=seed, out=folder, quiet=dry_run, preparation=preparation_args(plan))


#: The commands this module adds to ``chil``.
COMMANDS = (calibrate_cmd, program_cmd, demo_cmd)
