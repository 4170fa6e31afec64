"""``chil study NAME``: the benchmark harness (one record format; docs tables are written from the records)."""

from __future__ import annotations

import shlex
import sys

import click

from chil.cli.common import handle_errors


@click.command("study")
@click.argument("name", required=False)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="docs/data/studies",
    show_default=True,
    help="folder for NAME.json",
)
@click.option("--set", "settings", multiple=True, metavar="KEY=VALUE", help="a study option (repeatable)")
@click.option("--table", is_flag=True, help="print the Markdown table of the record written")
@handle_errors
def study_cmd(name, out_dir, settings, table):
    """Run a study of the harness and write DIR/NAME.json (without NAME: list the studies and their options)."""
    from chil.experiments.studies import STUDIES, get_study, parse_options, run_study, study_table

    if name is None:
        for s in STUDIES:
            study = get_study(s)
            opts = " ".join(f"{k}={v}" for k, v in study.options.items())
            click.echo(f"{s:22s} {study.summary}\n{'':22s} options: {opts}")
        return
    options = parse_options(get_study(name), settings)
    command = (
        "chil " + " ".join(shlex.quote(a) for a in sys.argv[1:])
        if sys.argv[1:2] == ["study"]
        else (f"chil study {name} --out {out_dir}" + "".join(f" --set {s}" for s in settings))
    )
    record = run_study(name, out_dir, command=command, **options)
    click.echo(f"{out_dir}/{name}.json ({len(record['records'])} records)", err=table)
    if table:
        click.echo(study_table(record))


#: The commands this module adds to ``chil``.
COMMANDS = (study_cmd,)
