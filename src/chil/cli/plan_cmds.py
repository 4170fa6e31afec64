"""``chil plan``: identify every ring and choose the channel wavelengths, on the twin or the lab bench."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from chil.cli.common import (
    EXIT_NOT_CONVERGED,
    bench_options,
    chip_options,
    echo_json,
    force_option,
    handle_errors,
    json_option,
    model_option,
)
from chil.cli.values import FloatPair


def _model(chip, model_path):
    """The one-ring model: from a file, or characterised on the chip (the paper's model as a prior when no
    ring can be: the plan itself relies on what the identification measures)."""
    from chil.control import OneRingModel
    from chil.control.model.build import build_model

    if model_path is not None:
        return OneRingModel.load(model_path), "file"
    try:
        return build_model(chip), "characterised"
    except (RuntimeError, ValueError) as e:
        click.echo(
            f"note: the one-ring model could not be characterised ({e}); the paper's model sizes the "
            "identification probes",
            err=True,
        )
        return OneRingModel.paper(), "paper"


@click.command("plan")
@chip_options
@bench_options
@model_option
@click.option("--fixed-lasers", is_flag=True, help="keep the present channel wavelengths; only identify and evaluate")
@click.option(
    "--target-range",
    type=FloatPair(0.0, 1.0),
    default="0.05,0.9",
    show_default=True,
    help="weights every ring must reach (LOW,HIGH in [0, 1])",
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default="plan.json",
    show_default=True,
    help="write the plan (JSON) here",
)
@click.option(
    "--write-bench",
    type=click.Path(dir_okay=False),
    default=None,
    help="with --bench: write a copy of the bench file with the lasers set to the plan "
    "(default: <bench file>-planned.toml next to it)",
)
@click.option(
    "--report",
    "report_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="also write the readable report to this file",
)
@json_option("one JSON object instead of the report")
@force_option
@handle_errors
def plan_cmd(
    preset,
    rows,
    cols,
    seed,
    params,
    bench_path,
    dry_run,
    model_path,
    fixed_lasers,
    target_range,
    out_path,
    write_bench,
    report_path,
    as_json,
    force,
):
    """Identify which dip belongs to which heater and choose the laser wavelengths (issue 13).

    Coded heater patterns (2 B + 1 multi-row sweeps, B ~ log2(cols) + 1) give every ring's cold
    resonance; the plan picks one wavelength per column within the lasers' tuning range so that every
    ring reaches its targets within its heater range, channels stay several line widths apart and no
    other resonance order sits on a channel. Exit code 3 when no plan makes every ring reachable (the
    report names the rings and the weights each can still reach), 4 on a hardware fault.
    """
    from chil.cli.bench_cmds import hardware_errors
    from chil.cli.chips import open_chip
    from chil.control.bringup.plan.make_plan import make_plan
    from chil.files import atomic_write_text
    from chil.run_folder import check_file

    target, bench_out = target_range, None
    check_file(out_path, option="--out", force=force)
    if report_path is not None:
        check_file(report_path, option="--report", force=force)
    if bench_path is not None:
        bench_out = (
            Path(write_bench) if write_bench else Path(bench_path).with_name(Path(bench_path).stem + "-planned.toml")
        )
        check_file(bench_out, option="--write-bench", force=force)
    with (
        hardware_errors(),
        open_chip(
            bench_path=bench_path, dry_run=dry_run, preset=preset, rows=rows, cols=cols, seed=seed, params=params
        ) as chip,
    ):
        model, source = _model(chip, model_path)
        plan = make_plan(chip, model, tune=not fixed_lasers, target_range=target)
        chip.safe_state()
    plan.save(out_path)
    if report_path is not None:
        atomic_write_text(report_path, plan.report() + "\n")
    if bench_path is not None:
        from chil.bench.config import with_wavelengths

        atomic_write_text(bench_out, with_wavelengths(Path(bench_path).read_text(), plan.wavelengths_nm))
    feas = plan.feasibility()
    if as_json:
        echo_json(
            {
                "feasible": plan.feasible,
                "wavelengths_nm": plan.wavelengths_nm,
                "nominal_nm": plan.nominal_nm,
                "tuned": plan.tunable,
                "unreachable": [r.as_dict() for r in feas.unreachable],
                "identification": plan.ring_map.counters.as_dict(),
                "model": source,
                "plan_file": out_path,
                "bench_file": None if bench_out is None else str(bench_out),
            }
        )
    else:
        click.echo(plan.report())
        where = f"; bench file with the planned lasers -> {bench_out}" if bench_out else ""
        click.echo(f"plan -> {out_path}{where}")
    if not plan.feasible:
        sys.exit(EXIT_NOT_CONVERGED)


#: The commands this module adds to ``chil``.
COMMANDS = (plan_cmd,)
