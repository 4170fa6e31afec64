"""The method comparison ``chil compare`` and ``chil reproduce table1``."""

from __future__ import annotations

from pathlib import Path

import click

from chil.cli.common import handle_errors


def _sizes(text: str) -> list[int]:
    from chil.experiments.compare import SIZES

    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise click.BadParameter(f"--sizes {text!r}: expected comma-separated ring counts, e.g. 2,16,64") from None
    bad = [s for s in sizes if s not in SIZES]
    if bad:
        raise click.BadParameter(f"--sizes: no bank defined for {bad}; allowed: {', '.join(map(str, SIZES))}")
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
@click.option("--sizes", default="2,16,64", show_default=True, help="ring counts (2, 16, 64, 1024)")
@click.option("--methods", default="", help="comma-separated subset of methods (default: all)")
@click.option("--trials", type=click.IntRange(1, 1000), default=10, show_default=True, help="targets per size")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--temperatures",
    default="0.5,1,2,4",
    show_default=True,
    help="chip-temperature offsets (K) tried for robustness; empty string: skip",
)
@handle_errors
def compare_cmd(out_dir, sizes, methods, trials, seed, temperatures):
    """Every programming method side by side on the same twin; writes DIR/compare.json.

    Per size and method: measured and true bits, iterations to 9 bits, readings with and without
    the calibration, lab time, CPU time, and ratios to the paper's rule (method chil) of the same
    run. docs/performance.md is written from the record by tools/pages/write_performance.py.
    """
    import shlex
    import sys

    from chil.experiments.compare import SIZES, compare_size
    from chil.records import atomic_write_json

    try:
        offsets = tuple(float(v) for v in temperatures.split(",") if v.strip())
    except ValueError:
        raise click.BadParameter(
            f"--temperatures {temperatures!r}: expected comma-separated kelvin, e.g. 0.5,1,2"
        ) from None
    chosen = _methods(methods)
    sizes_n = _sizes(sizes)
    records = []

    def show(rec):
        it = "-" if rec["iterations_to_9bit"] is None else f"{rec['iterations_to_9bit']:g}"
        click.echo(
            f"{rec['rows'] * rec['cols']:5d} rings  {rec['method']:18s} {rec['bits']:6.2f} bit  "
            f"true {rec['true_bits']:6.2f}  {it:>4s} it. to 9 bit  {rec['readings']:6d} readings "
            f"({rec['readings_with_calibration']:7d} with calib.)  {rec['lab_time_s']:9.1f} s bench  "
            f"{rec['cpu_time_s']:7.2f} s CPU",
            err=True,
        )

    for n in sizes_n:
        rows, cols = SIZES[n]
        records += compare_size(
            rows, cols, trials=trials, seed=seed, methods=chosen, temperature_offsets_K=offsets, progress=show
        )
    path = Path(out_dir) / "compare.json"
    command = "chil " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["compare"] else None
    atomic_write_json(
        path,
        {
            "schema": "chil.compare/2",
            "trials": trials,
            "seed": seed,
            "sizes": sizes_n,
            "methods": list(chosen),
            "temperature_offsets_K": list(offsets),
            "command": command,
            "records": records,
        },
    )
    click.echo(str(path))


@click.command("table1")
@click.option("--trials", type=click.IntRange(1, 1000), default=10, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None, help="also write table1.json here")
@handle_errors
def table1_cmd(trials, seed, out_dir):
    """Table 1 on the twin: precision x scale, measured calibration cost, temperature robustness (paper-4x4)."""
    from chil.experiments.figures.table1 import table1_rows

    rows = table1_rows(trials=trials, seed=seed)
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
    if out_dir:
        from chil.records import atomic_write_json

        atomic_write_json(Path(out_dir) / "table1.json", {"schema": "chil.table1/1", "rows": rows})


#: The commands this module adds to ``chil`` and to ``chil reproduce``.
COMMANDS = (compare_cmd,)
REPRODUCE = (table1_cmd,)
