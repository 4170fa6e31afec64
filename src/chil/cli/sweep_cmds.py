"""``chil sweep``: yield against one parameter, on Dask; ``chil sweep-table``: side-by-side yield tables."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from chil.cli.common import handle_errors


def _fixed(pairs) -> dict:
    from chil.twin.params import parse_param

    return dict(parse_param(p) for p in pairs)


@click.command("sweep")
@click.option(
    "--param",
    "name",
    required=True,
    help="parameter to sweep (fab_resonance_sigma_nm, fab_tilt_nm_per_mm, "
    "crosstalk_scale, ambient_offset_K, total_power_budget_mW)",
)
@click.option("--values", required=True, help="comma-separated values")
@click.option(
    "--plan",
    "plan",
    type=click.Choice(["none", "fixed", "auto", "check"]),
    default="none",
    show_default=True,
    help="bring-up: none (dips assigned by order, lasers as they are), fixed (rings identified, plan "
    "evaluated at the present lasers), auto (rings identified, lasers tuned to the channel plan), check "
    "(what chil program does by default: decided per chip)",
)
@click.option(
    "--set",
    "fixed",
    multiple=True,
    metavar="NAME=VALUE",
    help="hold another parameter at VALUE for every chip (repeatable), e.g. --set fab_tilt_nm_per_mm=0.1",
)
@click.option("--chips", type=click.IntRange(1, 100000), default=8, show_default=True, help="chips per value")
@click.option("--trials", type=click.IntRange(1, 1000), default=8, show_default=True, help="targets per chip")
@click.option("--rows", type=click.IntRange(1, 4096), default=4, show_default=True)
@click.option("--cols", type=click.IntRange(1, 4096), default=4, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--scheduler",
    default="local",
    show_default=True,
    help="'local' (embedded LocalCluster), 'serial' (no Dask) or a Dask scheduler ADDRESS (tcp://HOST:PORT)",
)
@click.option("--workers", type=click.IntRange(1, 256), default=2, show_default=True, help="local cluster workers")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
@handle_errors
def sweep_cmd(name, values, plan, fixed, chips, trials, rows, cols, seed, scheduler, workers, out_dir):
    """Yield (fraction of chips reaching 9 true bits) against one parameter, on Dask.

    Writes sweep.csv (+ sweep.parquet with pyarrow), one row per chip: its precision, the programming
    method, and for planned chips whether the plan found every ring reachable and which rings it
    rules out; yield.png; and prints the yield table.
    """
    from chil.experiments.sweeps import plot_yield, run_sweep, sweep_tasks, yield_table

    try:
        vals = [float(v) for v in values.split(",") if v.strip()]
    except ValueError:
        raise click.BadParameter(f"--values {values!r}: expected comma-separated numbers") from None
    tasks = sweep_tasks(
        name=name,
        values=vals,
        chips=chips,
        seed=seed,
        rows=rows,
        cols=cols,
        trials=trials,
        plan=plan,
        fixed=_fixed(fixed),
    )
    with click.progressbar(length=len(tasks), label="chips", file=sys.stderr) as bar:
        last = [0]

        def progress(done, total):
            bar.update(done - last[0])
            last[0] = done

        df = run_sweep(
            tasks, scheduler=None if scheduler == "serial" else scheduler, n_workers=workers, progress=progress
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    from chil.files import atomic_write_text

    atomic_write_text(out / "sweep.csv", df.to_csv(index=False))
    try:
        df.to_parquet(out / "sweep.parquet", index=False)
    except ImportError:
        click.echo("pyarrow not installed: wrote CSV only", err=True)
    cmd = (
        f"chil sweep --param {name} --values {values} --plan {plan} "
        + "".join(f"--set {f} " for f in fixed)
        + f"--chips {chips} --trials {trials} --rows {rows} --cols {cols} --seed {seed} --out {out_dir}"
    )
    plot_yield(df, out / "yield.png", command=cmd)
    click.echo(yield_table(df).to_string(index=False))


@click.command("sweep-table")
@click.option(
    "--records",
    "records",
    multiple=True,
    required=True,
    metavar="LABEL=DIR",
    help="a sweep's output folder and its label in the table (repeatable, in column order)",
)
@click.option(
    "--markdown",
    "md_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="write the table as Markdown to this file (default: print it)",
)
@click.option(
    "--figure",
    "png_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="write the yield curves of every record set to this PNG",
)
@click.option(
    "--into",
    "into",
    default=None,
    metavar="PAGE:NAME",
    help="rewrite the table between <!-- sweep-table NAME --> and <!-- /sweep-table NAME --> in PAGE",
)
@click.option("--yield-bits", type=float, default=9.0, show_default=True)
@handle_errors
def sweep_table_cmd(records, md_path, png_path, into, yield_bits):
    """Yield of several sweeps side by side, written from their records (sweep.csv), never by hand.

    Per record set: yield (true precision >= 9 bit), and where the set is planned, the fraction of chips
    whose plan found every ring reachable and the fraction for which a plan exists with perfect knowledge
    of the rings (twin only).
    """
    import pandas as pd

    from chil.experiments.sweeps import comparison_table, plot_comparison

    frames = {}
    for item in records:
        label, sep, folder = item.partition("=")
        path = Path(folder) / "sweep.csv"
        if not sep or not label:
            raise ValueError(f"--records {item!r}: expected LABEL=DIR")
        if not path.is_file():
            raise ValueError(f"--records {item!r}: {path} does not exist (run `chil sweep --out {folder}` first)")
        frames[label] = pd.read_csv(path, keep_default_na=True)
    table = comparison_table(frames, yield_bits=yield_bits)
    head = list(table.columns)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(_cell(c, row[c]) for c in head) + " |")
    text = "\n".join(lines) + "\n"
    from chil.files import atomic_write_text

    if md_path:
        atomic_write_text(md_path, text)
    if into:
        import re

        page, sep, name = into.rpartition(":")
        if not sep or not Path(page).is_file():
            raise ValueError(f"--into {into!r}: expected PAGE:NAME with an existing Markdown page")
        body = Path(page).read_text()
        pattern = re.compile(
            rf"(<!-- sweep-table {re.escape(name)} -->\n).*?(<!-- /sweep-table {re.escape(name)} -->)", re.DOTALL
        )
        if not pattern.search(body):
            raise ValueError(
                f"--into {into!r}: {page} has no <!-- sweep-table {name} --> ... <!-- /sweep-table {name} --> markers"
            )
        atomic_write_text(page, pattern.sub(lambda m: m.group(1) + text + m.group(2), body))
    click.echo(text, nl=False)
    if png_path:
        plot_comparison(
            frames,
            png_path,
            yield_bits=yield_bits,
            command="chil sweep-table " + " ".join(f"--records {r}" for r in records),
        )


def _cell(column: str, value) -> str:
    """One table cell: the swept value, a count, a text (e.g. "2 / 3") or a fraction as a percentage."""
    if column == "value":
        return f"{value:g}"
    if isinstance(value, str):
        return value
    if value != value:
        return "-"
    if column.startswith("chips"):
        return f"{int(value)}"
    return f"{value:.1%}" if column.startswith("rings") else f"{value:.0%}"


#: The commands this module adds to ``chil``.
COMMANDS = (sweep_cmd, sweep_table_cmd)
