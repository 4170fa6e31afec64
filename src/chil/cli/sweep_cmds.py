"""``chil sweep``: yield against one parameter, on Dask; ``chil sweep-table``: side-by-side yield tables."""

from __future__ import annotations

import json
from pathlib import Path

import click

from chil.cli.common import force_option, handle_errors, record_folder, resume_option, start_record
from chil.cli.values import SEED, FiniteRange, FloatList
from chil.files import atomic_write_text, to_jsonable
from chil.progress import task
from chil.records import RunRecord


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
@click.option(
    "--values",
    type=FloatList(min_count=1),
    required=True,
    help="comma-separated values, each finite and within the parameter's range (`chil params`)",
)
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
@click.option("--seed", type=SEED, default=0, show_default=True)
@click.option(
    "--scheduler",
    default="local",
    show_default=True,
    help="'local' (embedded LocalCluster), 'serial' (no Dask) or a Dask scheduler ADDRESS (tcp://HOST:PORT)",
)
@click.option(
    "--scheduler-timeout",
    "scheduler_timeout_s",
    type=FiniteRange(0.1, 600.0, unit="s"),
    default=10.0,
    show_default=True,
    help="how long to try to reach a scheduler ADDRESS (s)",
)
@click.option("--workers", type=click.IntRange(1, 256), default=2, show_default=True, help="local cluster workers")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
@force_option
@resume_option
@handle_errors
def sweep_cmd(
    name,
    values,
    plan,
    fixed,
    chips,
    trials,
    rows,
    cols,
    seed,
    scheduler,
    scheduler_timeout_s,
    workers,
    out_dir,
    force,
    resume,
):
    """Yield (fraction of chips reaching 9 true bits) against one parameter, on Dask.

    Writes sweep.csv (+ sweep.parquet with pyarrow), one row per chip: its precision, the programming
    method, and for planned chips whether the plan found every ring reachable and which rings it
    rules out; yield.png; and prints the yield table. Every chip's row is kept in DIR/rows.jsonl as
    it completes: an interrupted sweep continues with `chil resume DIR`.
    """
    from chil.experiments.sweeps import plot_yield, run_sweep, sweep_tasks, yield_table

    _check_values(name, values)
    address = _check_scheduler(scheduler, scheduler_timeout_s)
    tasks = sweep_tasks(
        name=name,
        values=values,
        chips=chips,
        seed=seed,
        rows=rows,
        cols=cols,
        trials=trials,
        plan=plan,
        fixed=_fixed(fixed),
    )
    with record_folder(out_dir, option="--out", force=force, resume=resume) as out:
        if not resume:
            start_record(out, command="sweep", seed=seed, tasks=len(tasks))
        done = _rows_done(out / "rows.jsonl", len(tasks))
        todo = [i for i in range(len(tasks)) if i not in done]
        with task("sweep: chips", total=len(tasks)) as t, open(out / "rows.jsonl", "a") as log:
            t.advance(len(done), note="kept from the record" if done else "")

            def keep(k, row):
                done[todo[k]] = row
                log.write(json.dumps({"index": todo[k], "row": to_jsonable(row)}) + "\n")
                log.flush()
                t.advance(note=f"{row['name']}={row['value']:g} chip {row['chip']}: {row['true_bits']:.2f} true bits")

            try:
                if todo:
                    run_sweep(
                        [tasks[i] for i in todo],
                        scheduler=address,
                        n_workers=workers,
                        on_row=keep,
                        timeout_s=scheduler_timeout_s,
                    )
            except (OSError, TimeoutError) as e:
                if address in (None, "local"):
                    raise
                raise ValueError(f"--scheduler {scheduler}: lost or could not reach the scheduler ({e})") from None
        import pandas as pd

        df = pd.DataFrame([done[i] for i in range(len(tasks))])
        atomic_write_text(out / "sweep.csv", df.to_csv(index=False))
        try:
            df.to_parquet(out / "sweep.parquet", index=False)
        except ImportError:
            click.echo("pyarrow not installed: wrote CSV only", err=True)
        cmd = (
            f"chil sweep --param {name} --values {','.join(f'{v:g}' for v in values)} --plan {plan} "
            + "".join(f"--set {f} " for f in fixed)
            + f"--chips {chips} --trials {trials} --rows {rows} --cols {cols} --seed {seed} --out {out_dir}"
        )
        plot_yield(df, out / "yield.png", command=cmd)
        RunRecord.open(out).finish(status="complete", command_line=cmd)
    click.echo(yield_table(df).to_string(index=False, float_format=lambda v: f"{v:.2f}"))  # rounded for people


def _check_values(name: str, values) -> None:
    """Every swept value within the parameter's allowed range (its unit named), before any chip is made."""
    import dataclasses

    from chil.experiments.sweeps import SWEEPABLE
    from chil.twin.params import BankParams

    if name not in SWEEPABLE:
        raise click.BadParameter(f"cannot sweep {name!r}; allowed: {', '.join(SWEEPABLE)}", param_hint="--param")
    f = {f.name: f for f in dataclasses.fields(BankParams)}[name]
    lo, hi, unit = f.metadata["low"], f.metadata["high"], f.metadata["unit"] or "no unit"
    bad = [v for v in values if not lo <= v <= hi]
    if bad:
        raise click.BadParameter(
            f"{name} = {bad[0]:g} is outside the allowed range [{lo:g}, {hi:g}] ({unit})", param_hint="--values"
        )


def _check_scheduler(scheduler: str, timeout_s: float):
    """None (serial), 'local', or a scheduler address that answers within ``timeout_s`` (a usage error says
    which and why not)."""
    import re
    import socket

    if scheduler in ("serial", "local"):
        return None if scheduler == "serial" else "local"
    m = re.fullmatch(r"(tcp|tls)://\[?([^\]/]+?)\]?:(\d{1,5})", scheduler)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise click.BadParameter(
            f"{scheduler!r}: expected 'local', 'serial' or a Dask scheduler address tcp://HOST:PORT",
            param_hint="--scheduler",
        )
    try:
        socket.create_connection((m.group(2), int(m.group(3))), timeout=timeout_s).close()
    except OSError as e:
        raise click.BadParameter(
            f"no Dask scheduler answers at {scheduler} within {timeout_s:g} s ({e.strerror or e}); start one "
            "(`dask scheduler`) or use --scheduler local",
            param_hint="--scheduler",
        ) from None
    return scheduler


def _rows_done(path: Path, n_tasks: int) -> dict:
    """The rows of the tasks already done (index -> row), from the record's rows.jsonl (a last line cut short by
    an interrupt is dropped)."""
    done: dict = {}
    if not path.is_file():
        return done
    for line in path.read_text().splitlines():
        try:
            item = json.loads(line)
            k = int(item["index"])
        except (ValueError, KeyError, TypeError):
            continue
        if 0 <= k < n_tasks:
            done[k] = item["row"]
    return done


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
@click.option(
    "--yield-bits",
    type=FiniteRange(0.0, 50.0, min_open=True, unit="bit"),
    default=9.0,
    show_default=True,
    help="a chip yields when its true precision reaches this (bit)",
)
@handle_errors
def sweep_table_cmd(records, md_path, png_path, into, yield_bits):
    """Yield of several sweeps side by side, written from their records (sweep.csv), never by hand.

    Per record set: yield (true precision >= 9 bit), and where the set is planned, the fraction of chips
    whose plan found every ring reachable and the fraction for which a plan exists with perfect knowledge
    of the rings (twin only).
    """
    from chil.experiments.sweeps import comparison_table, plot_comparison, read_sweep_csv
    from chil.run_folder import check_file

    for option, path in (("--markdown", md_path), ("--figure", png_path)):
        if path is not None:
            check_file(path, option=option, force=True)  # a table or figure written from records: replaced
    frames = {}
    for item in records:
        label, sep, folder = item.partition("=")
        path = Path(folder) / "sweep.csv"
        if not sep or not label:
            raise ValueError(f"--records {item!r}: expected LABEL=DIR")
        if not path.is_file():
            raise ValueError(f"--records {item!r}: {path} does not exist (run `chil sweep --out {folder}` first)")
        frames[label] = read_sweep_csv(path)
    table = comparison_table(frames, yield_bits=yield_bits)
    head = list(table.columns)
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in table.iterrows():
        lines.append("| " + " | ".join(_cell(c, row[c]) for c in head) + " |")
    text = "\n".join(lines) + "\n"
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
