"""The measurement harness on the twin: ``chil compare`` (every method side by side), ``chil study NAME`` (the
benchmark studies), ``chil faults`` (the fault matrix) and ``chil reproduce table1``. Each writes a record that
the docs' tables are written from (never pasted)."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import click

from chil.cli.common import (
    echo_json,
    force_option,
    handle_errors,
    json_option,
    method_option,
    param_option,
    record_folder,
    resume_option,
    start_record,
)
from chil.cli.values import SEED, FloatList


def _command_line(name: str) -> str | None:
    """The command as typed, when ``chil NAME`` was typed (recorded with the result)."""
    return "chil " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == [name] else None


def _sizes(text: str) -> list[int]:
    from chil.experiments.compare import SIZES

    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise click.BadParameter(f"--sizes {text!r}: expected comma-separated ring counts, e.g. 2,16,64") from None
    bad = [s for s in sizes if s not in SIZES]
    if bad or not sizes:
        raise click.BadParameter(
            f"--sizes {text!r}: no bank defined for {bad or 'an empty list'}; allowed: {', '.join(map(str, SIZES))}"
        )
    return sizes


def _methods(text: str) -> tuple:
    from chil.control import METHODS

    methods = tuple(m.strip() for m in text.split(",") if m.strip()) if text else tuple(METHODS)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise click.BadParameter(f"--methods: unknown {bad}; allowed: {', '.join(METHODS)}")
    return methods


@click.command("compare")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="folder for compare.json")
@force_option
@resume_option
@click.option("--sizes", default="2,16,64", show_default=True, help="ring counts (2, 16, 64, 1024)")
@click.option("--methods", default="", help="comma-separated subset of methods (default: all)")
@click.option("--trials", type=click.IntRange(1, 1000), default=10, show_default=True, help="targets per size")
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option(
    "--temperatures",
    type=FloatList(-30.0, 30.0, unit="K", min_count=0),
    default="0.5,1,2,4",
    show_default=True,
    help="chip-temperature offsets (K, each in [-30, 30]) tried for robustness; empty string: skip",
)
@handle_errors
def compare_cmd(out_dir, force, resume, sizes, methods, trials, seed, temperatures):
    """Every programming method side by side on the same twin; prints the table, writes DIR/compare.json,
    DIR/compare.md and DIR/compare.png.

    Per size and method: measured and true bits, iterations to 9 bits, readings with and without
    the calibration, lab time, CPU time, and ratios to the paper's rule (method chil) of the same
    run. docs/performance.md is written from the record by tools/pages/write_performance.py.
    """
    from chil.experiments.compare import SIZES, compare_size, markdown_table, plot_compare, table_rows
    from chil.progress import task
    from chil.records import Checkpoint, RunRecord, atomic_write_json, atomic_write_text

    chosen, sizes_n = _methods(methods), _sizes(sizes)
    with record_folder(out_dir, option="--out", force=force, resume=resume) as folder:
        run = RunRecord.open(folder) if resume else start_record(folder, command="compare", seed=seed)
        command = run.meta.get("command_line") or _command_line("compare")
        run.update(command_line=command)
        blocks, records = Checkpoint(folder / "blocks"), []
        with task("compare", total=len(sizes_n)) as t:
            for n in sizes_n:
                key = f"size-{n}"
                if not blocks.has(key):
                    rows, cols = SIZES[n]
                    recs = compare_size(
                        rows, cols, trials=trials, seed=seed, methods=chosen, temperature_offsets_K=temperatures
                    )
                    blocks.save(key, {}, {"records": recs})
                records += blocks.load(key)[1]["records"]
                t.advance(note=f"{n} rings")
        atomic_write_json(
            folder / "compare.json",
            {
                "schema": "chil.compare/2",
                "trials": trials,
                "seed": seed,
                "sizes": sizes_n,
                "methods": list(chosen),
                "temperature_offsets_K": list(temperatures),
                "command": command,
                "records": records,
            },
        )
        atomic_write_text(folder / "compare.md", markdown_table(records, command=command))
        plot_compare(records, folder / "compare.png", command=command or "")
        run.finish(status="complete")
    _print_table(*table_rows(records))
    click.echo(f"-> {Path(out_dir) / 'compare.json'}, compare.md, compare.png")


def _print_table(head: list, rows: list) -> None:
    """A table of text cells, columns aligned (first two left, the numbers right)."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]

    def line(cells):
        return "  ".join(
            c.ljust(w) if i < 2 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    click.echo(line(head))
    for r in rows:
        click.echo(line(r))


@click.command("table1")
@click.option("--trials", type=click.IntRange(1, 1000), default=10, show_default=True)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None, help="also write table1.json here")
@force_option
@handle_errors
def table1_cmd(trials, seed, out_dir, force):
    """Table 1 on the twin: precision x scale, measured calibration cost, temperature robustness (paper-4x4)."""
    import contextlib

    from chil.experiments.figures.table1 import table1_rows

    guard = record_folder(out_dir, option="--out", force=force, resumable=False) if out_dir else None
    with guard if guard is not None else contextlib.nullcontext() as folder:
        rows = table1_rows(trials=trials, seed=seed)
        if folder is not None:
            from chil.records import atomic_write_json

            atomic_write_json(Path(folder) / "table1.json", {"schema": "chil.table1/1", "rows": rows})
    click.echo(
        f"{'Method':20s} {'Precision x Scale':>18s} {'Calibration (meas.)':>20s} {'Programming (meas.)':>20s} "
        f"{'Temp. robustness':>17s}"
    )
    for r in rows:
        dt = "N/A" if r["delta_T_C"] is None else f"{r['delta_T_C']:g} C"
        click.echo(
            f"{r['method']:20s} {r['precision_x_scale']:>18s} {r['calibration_measurements']:>20d} "
            f"{r['programming_measurements']:>20d} {dt:>17s}"
        )


@click.command("study")
@click.argument("name", required=False)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="chil-studies",
    show_default=True,
    help="folder for NAME.json (the docs' records: --out docs/data/studies --force)",
)
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE", help="a study option (repeatable)")
@click.option("--table", is_flag=True, help="print the Markdown table of the record written")
@force_option
@resume_option
@handle_errors
def study_cmd(name, out_dir, settings, table, force, resume):
    """Run a study of the harness and write DIR/NAME.json (without NAME: list the studies and their options).

    While it runs, DIR/NAME.partial/ holds its run record: an interrupted study leaves it, and
    `chil resume DIR/NAME.partial` runs the study again and writes DIR/NAME.json.
    """
    import shutil

    from chil.experiments.studies import STUDIES, get_study, parse_options, run_study, study_table
    from chil.records import RunRecord
    from chil.run_folder import check_file

    if name is None:
        for s in STUDIES:
            study = get_study(s)
            opts = " ".join(f"{k}={v}" for k, v in study.options.items())
            click.echo(f"{s:22s} {study.summary}\n{'':22s} options: {opts}")
        return
    options = parse_options(get_study(name), settings)
    target = check_file(Path(out_dir) / f"{name}.json", option="--out", force=force or resume)
    command = _command_line("study") or (
        f"chil study {name} --out {out_dir}" + "".join(f" --set {s}" for s in settings)
    )
    with record_folder(Path(out_dir) / f"{name}.partial", option="--out", force=force, resume=resume) as folder:
        if resume:
            run = RunRecord.open(folder)
            command = run.meta.get("command_line") or command
        else:
            run = start_record(folder, command="study", command_line=command)
        record = run_study(name, out_dir, command=command, **options)
        run.finish(status="complete")
    shutil.rmtree(folder, ignore_errors=True)
    click.echo(f"{target} ({len(record['records'])} records)", err=table)
    if table:
        click.echo(study_table(record))


@click.command("faults")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="chil-faults",
    show_default=True,
    help="output folder (run.json, blocks/, fault_matrix.json, fault_matrix.md)",
)
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option(
    "--targets",
    "n_targets",
    type=click.IntRange(1, 10_000),
    default=50,
    show_default=True,
    help="random targets per scenario",
)
@resume_option
@force_option
@param_option
@method_option
@json_option("fault_matrix.json")
@handle_errors
def faults_cmd(out, seed, n_targets, resume, force, params, method, as_json):
    """Inject every twin fault into a programming run on paper-4x4 and tabulate what it did."""
    from chil.cli.common import build_params
    from chil.experiments.fault_matrix import FaultMatrixConfig, markdown_table, run_fault_matrix

    build_params("paper-4x4", None, None, params)  # --param checked before the run
    cfg = FaultMatrixConfig(seed=seed, n_targets=n_targets, params=tuple(params), method=method)
    with record_folder(out, option="--out", force=force, resume=resume) as folder:
        res = run_fault_matrix(folder, config=cfg, resume=resume)
    if as_json:
        echo_json(res)
    else:
        click.echo(markdown_table(res["scenarios"], cfg))


#: The commands this module adds to ``chil`` and to ``chil reproduce``.
COMMANDS = (compare_cmd, study_cmd, faults_cmd)
REPRODUCE = (table1_cmd,)
