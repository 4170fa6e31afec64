"""``chil faults``: the fault matrix of docs/reliability.md."""

from __future__ import annotations

import click

from chil.cli.common import echo_json, handle_errors, method_option


@click.command("faults")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default="chil-faults",
    show_default=True,
    help="output folder (run.json, blocks/, fault_matrix.json, fault_matrix.md)",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--targets",
    "n_targets",
    type=click.IntRange(1, 10_000),
    default=50,
    show_default=True,
    help="random targets per scenario",
)
@click.option("--resume", is_flag=True, help="skip scenarios already completed in --out")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE")
@method_option
@click.option("--json", "as_json", is_flag=True, help="print fault_matrix.json")
@handle_errors
def faults_cmd(out, seed, n_targets, resume, params, method, as_json):
    """Inject every twin fault into a programming run on paper-4x4 and tabulate what it did."""
    from chil.experiments.fault_matrix import FaultMatrixConfig, markdown_table, run_fault_matrix

    cfg = FaultMatrixConfig(seed=seed, n_targets=n_targets, params=tuple(params), method=method)
    res = run_fault_matrix(out, config=cfg, resume=resume)
    if as_json:
        echo_json(res)
    else:
        click.echo(markdown_table(res["scenarios"], cfg))


#: The commands this module adds to ``chil``.
COMMANDS = (faults_cmd,)
