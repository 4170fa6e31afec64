"""``chil params``: every physical parameter of the twin with unit, value, source and range."""

from __future__ import annotations

import click

from .common import build_params, chip_options, handle_errors


def register(cli):
    cli.add_command(params_cmd)


@click.command("params")
@click.option("--presets", is_flag=True, help="list the presets instead")
@click.option("--markdown", is_flag=True, help="print the parameter table as Markdown (docs/parameters.md)")
@chip_options
@handle_errors
def params_cmd(presets, markdown, preset, rows, cols, seed, params):
    """List every physical parameter: name, value, unit, source."""
    from chil.twin.params import PRESETS, SOURCES, param_table

    if presets:
        for name in PRESETS:
            p = PRESETS[name]()
            click.echo(f"{name:12s} {p.rows} x {p.cols} rings")
        return
    table = param_table(build_params(preset, rows, cols, params))
    if markdown:
        click.echo("| name | value | unit | description | source | allowed range |\n|---|---|---|---|---|---|")
        for r in table:
            click.echo(
                f"| `{r['name']}` | {r['value']} | {r['unit']} | {r['description']} | {r['source']} | {r['range']} |"
            )
        click.echo("\nSources:\n")
        for k, v in SOURCES.items():
            click.echo(f"- **{k}**: {v}")
        return
    for r in table:
        click.echo(f"{r['name']:30s} {str(r['value']):40s} {r['unit']:10s} [{r['source']}] {r['description']}")
