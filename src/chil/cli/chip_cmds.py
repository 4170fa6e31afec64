"""Commands that run on a chip, the built-in twin or a lab bench (``--bench FILE``): calibrate, program, demo.

Each gets its chip from :func:`chil.cli.chips.open_chip` and then runs the same code on it,
so options, JSON keys, records and exit codes are the same on the twin and on the bench.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click
import numpy as np

from chil.cli.chips import cpu_timer, open_chip, program_report
from chil.cli.common import (
    EXIT_HARDWARE,
    bench_options,
    chip_options,
    echo_json,
    exit_code_for,
    handle_errors,
    load_target,
    method_option,
    plan_option,
    preparation_args,
)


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
    from chil.control import OneRingModel

    return None if path is None else OneRingModel.load(path)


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
@click.option("--out", type=click.Path(dir_okay=False), default="model.json", show_default=True)
@click.option(
    "--session",
    "session_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="also write the whole preparation (model, initialisation, plan, findings) here (chil.Session.save)",
)
@handle_errors
def calibrate_cmd(preset, rows, cols, seed, params, bench_path, dry_run, ring, plan, out, session_path):
    """Build the one-ring model (Supplementary 4) and save it as JSON.

    Without --ring the chip is prepared as `chil program` prepares it (--plan: by default the preparation
    decides whether the rings need identifying and the channels a plan) and the model it trusts is saved.
    """
    from chil.control.model.build import build_model
    from chil.session import prepare

    if ring is not None and session_path is not None:
        raise click.UsageError("--session saves a whole preparation; it cannot be combined with --ring")
    with open_chip(
        bench_path=bench_path, dry_run=dry_run, preset=preset, rows=rows, cols=cols, seed=seed, params=params
    ) as chip:
        prep = None
        if ring is not None:
            model = build_model(chip, ring=_ring(ring))
        else:
            prep = prepare(chip, **preparation_args(plan))
            model = prep.model
            if session_path is not None:
                prep.save(session_path)
        model.save(out)
    click.echo(
        f"model of ring {model.ring}: gamma = {model.gamma_nm_per_mA2:.5f} nm/mA^2, "
        f"|dW/dP| in [{model.g_min_per_mA2:.4f}, {model.g_max_per_mA2:.4f}] /mA^2 -> {out} "
        f"({chip.counters.measurements} measurements, {chip.counters.lab_time_s:.1f} s lab time)",
        err=dry_run,
    )
    if prep is not None:
        click.echo(f"preparation    {prep.preparation}", err=dry_run)
        for f in prep.findings:
            click.echo(f"{f.level:14s} {f.text()}", err=dry_run)


@click.command("program")
@chip_options
@bench_options
@click.option("--target", default="random", show_default=True, help="'random' or a .npy/.csv/.json (rows, cols) file")
@method_option
@click.option(
    "--model",
    "model_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="one-ring model JSON (default: characterise one ring first)",
)
@click.option(
    "--target-bits",
    type=float,
    default=None,
    help="stop when the measured precision reaches this (bit); it is also the precision required for "
    "exit code 0 (default: run to the noise floor, require 9 bits)",
)
@click.option(
    "--max-iterations",
    type=click.IntRange(0, 10_000),
    default=None,
    help="control updates at most (default: the method's)",
)
@click.option("--json", "as_json", is_flag=True, help="print one JSON object")
@click.option(
    "--record",
    "record_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="write a run record (run.json + result.npz with the full history) to this folder",
)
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
    method,
    model_path,
    target_bits,
    max_iterations,
    as_json,
    record_dir,
    plan,
    check_wiring,
):
    """Program one target: one-ring model (unless given), initialisation from a cold chip, then the method."""
    from chil.session import prepare

    options = {k: v for k, v in (("target_bits", target_bits), ("max_iterations", max_iterations)) if v is not None}
    with (
        open_chip(
            bench_path=bench_path, dry_run=dry_run, preset=preset, rows=rows, cols=cols, seed=seed, params=params
        ) as chip,
        cpu_timer() as cpu,
    ):
        if check_wiring:
            _check_wiring(chip, bench_path)
        prep = prepare(chip, model=_load_model(model_path), **preparation_args(plan))
        t = load_target(target, (chip.rows, chip.cols), np.random.default_rng(seed + 1))
        trips = getattr(chip, "message_stats", lambda: {"total": {"queries": 0}})()["total"]["queries"]
        res = prep.program(t, method=method, **options)
        if hasattr(chip, "record_extra"):
            chip.record_extra["result"] = res.summary()
    out = program_report(chip, res, cpu_time_s=cpu.seconds, round_trips_before=trips, session=prep)
    if record_dir is not None:
        from chil.records import record_program

        record_program(
            record_dir,
            res,
            command="program",
            seed=seed,
            model=prep.model,
            config={
                "bench": bench_path,
                "preset": preset,
                "rows": rows,
                "cols": cols,
                "params": list(params),
                "target": target,
                "method": method,
                "model": model_path,
                "plan": plan,
                "target_bits": target_bits,
                "max_iterations": max_iterations,
            },
        )
    if as_json:
        echo_json(out)
    else:
        for k in ("method", "status", "reached", "bits", "true_bits", "iterations", "measurements", "lab_time_s"):
            click.echo(f"{k:14s} {out[k]}", err=dry_run)
        click.echo(f"{'preparation':14s} {prep.preparation}", err=dry_run)
        click.echo(f"{'message':14s} {out['message']}", err=dry_run)
    code = exit_code_for(res)
    if code:
        sys.exit(code)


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
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="chil-demo",
    show_default=True,
    help="folder for the figure and the JSON record",
)
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE")
@plan_option
@bench_options
@handle_errors
def demo_cmd(seed, out, params, plan, bench_path, dry_run):
    """The main job: the default method, the paper's rule and the LUT on the paper's 4x4 bank, from a cold chip."""
    from chil.experiments.demo import run_demo

    out = Path(out)
    with open_chip(
        bench_path=bench_path,
        dry_run=dry_run,
        record=str(out / "bench-run.json") if bench_path else None,
        seed=seed,
        params=params,
    ) as chip:
        run_demo(chip, seed=seed, out=out, quiet=dry_run, preparation=preparation_args(plan))


#: The commands this module adds to ``chil``.
COMMANDS = (calibrate_cmd, program_cmd, demo_cmd)
