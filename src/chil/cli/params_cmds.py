"""``chil params``: every physical parameter of the twin with unit, value, source and range."""

from __future__ import annotations

import click

from chil.cli.common import build_params, chip_options, handle_errors


@click.command("params")
@click.option("--presets", is_flag=True, help="list the presets instead")
@click.option("--markdown", is_flag=True, help="print the parameter table as Markdown (docs/parameters.md)")
@chip_options
@handle_errors
def params_cmd(presets, markdown, preset, rows, cols, seed, params):
    """List every physical parameter: name, value, unit, source."""
    from chil.twin.params import param_table
    from chil.twin.presets import PRESET_NOTES, PRESETS

    if presets:
        for name in PRESETS:
            p = PRESETS[name]()
            click.echo(f"{name:12s} {p.rows} x {p.cols} rings  {PRESET_NOTES.get(name, '')}".rstrip())
        return
    table = param_table(build_params(preset, rows, cols, params))
    if markdown:
        click.echo(params_markdown(table), nl=False)
        return
    for r in table:
        click.echo(f"{r['name']:30s} {str(r['value']):40s} {r['unit']:10s} [{r['source']}] {r['description']}")


def params_markdown(table) -> str:
    """The parameter table and its sources as Markdown (docs/parameters.md, via tools/pages/write_tables.py)."""
    from chil.twin.params import SOURCES

    lines = ["| name | value | unit | description | source | allowed range |", "|---|---|---|---|---|---|"]
    for r in table:
        lines.append(
            f"| `{r['name']}` | {r['value']} | {r['unit']} | {r['description']} | {r['source']} | {r['range']} |"
        )
    lines += ["", "Sources:", ""] + [f"- **{k}**: {v}" for k, v in SOURCES.items()]
    return "\n".join(lines) + "\n"


#: The commands this module adds to ``chil``.
COMMANDS = (params_cmd,)
