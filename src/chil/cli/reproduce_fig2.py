"""``chil reproduce fig2``."""

from __future__ import annotations

import click

from chil.cli.common import echo_json, handle_errors


@click.command("fig2", short_help="Fig. 2: ChiL vs LUT precision for 2-16 rings, convergence.")
@click.option("--out", type=click.Path(file_okay=False), default="fig2", show_default=True, help="output folder")
@click.option("--quick", is_flag=True, help="reduced run (20 targets, 1 repeat) for CI")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--resume", is_flag=True, help="skip blocks already completed in --out")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE")
@click.option("--json", "as_json", is_flag=True, help="print fig2.json")
@handle_errors
def fig2_cmd(out, quick, seed, resume, params, as_json):
    """Fig. 2: ChiL vs LUT precision for 2 to 16 rings, convergence histories."""
    from rich.console import Console
    from rich.table import Table

    from chil.experiments.figures.fig2 import Fig2Config, run_fig2

    console = Console(stderr=as_json)
    cfg = Fig2Config.quick(seed, tuple(params)) if quick else Fig2Config(seed=seed, params=tuple(params))
    with console.status("Fig. 2 ...") as status:
        res = run_fig2(out, config=cfg, resume=resume, progress=lambda k: status.update(f"Fig. 2: block {k}"))
    if as_json:
        echo_json(res)
        return
    table = Table(title="Fig. 2e on the twin (paper: ChiL 9.4 bit at 2 rings, >= 9 at 16; LUT 5.4 -> 1.5 bit)")
    for c in ("bank", "method", "bits", "true bits", "median iterations to 9 bit"):
        table.add_column(c, justify="right")
    for r in res["records"]:
        table.add_row(
            f"{r['rows']}x{r['cols']}",
            r["method"],
            f"{r['bits']:.2f}",
            f"{r['true_bits']:.2f}",
            "-" if r["iterations_to_9bit"] is None else f"{r['iterations_to_9bit']:.0f}",
        )
    console.print(table)
    tr = res["two_ring"]
    console.print(f"Fig. 2c-d two rings: ChiL {tr['chil']['bits']:.2f} bit, LUT {tr['lut']['bits']:.2f} bit")
    console.print(f"panels and fig2.json in {out}")


#: The commands this module adds to ``chil`` and to ``chil reproduce``.
COMMANDS = ()
REPRODUCE = (fig2_cmd,)
