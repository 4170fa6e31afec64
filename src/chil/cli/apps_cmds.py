"""``chil reproduce fig4`` (eigen-solver) and ``chil reproduce fig5`` (photonic neural network)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import build_params, handle_errors


def _command_line() -> str:
    """The command as typed (recorded in the JSON and printed on every panel)."""
    import shlex
    import sys

    return "chil " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def register(cli):
    cli.commands["reproduce"].add_command(fig4_cmd)
    cli.commands["reproduce"].add_command(fig5_cmd)


@click.command("fig4")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="folder for fig4.json and the panels")
@click.option("--quick", is_flag=True, help="fewer matrices (4x4: 20, 8x8: 5), for a smoke test")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--n-average", type=click.IntRange(1, 100_000), default=100, show_default=True,
              help="readings averaged per ChiL reading and per product")
@click.option("--entries", default="0,1", show_default=True, metavar="LOW,HIGH",
              help="range of the random symmetric matrices' entries")
@click.option("--sizes", default=None, metavar="N[,N...]",
              help="matrix sizes (default 4,8,16 with 100, 100, 20 matrices; --quick 4,8 with 20, 5)")
@click.option("--matrices", type=click.IntRange(1, 10_000), default=None, help="matrices per size (with --sizes)")
@click.option("--correct-steps", type=click.IntRange(0, 100), default=3, show_default=True,
              help="ChiL steps on the bank before each Rayleigh product, against the drift of the power iterations "
                   "(0: none)")
@click.option("--scaling", type=click.Choice(["paper", "fit"]), default="paper", show_default=True,
              help="matrix -> transmission map: paper = A / max|A| in [-1, 1] (Supplementary 8); fit = each tile's "
                   "own entry range onto the whole transmission window")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE", help="override a twin parameter")
@handle_errors
def fig4_cmd(out, quick, seed, n_average, entries, sizes, matrices, correct_steps, scaling, params):
    """Eigenvectors/eigenvalues of random symmetric matrices by power iteration on the bank (Fig. 4)."""
    from chil.experiments.fig4 import FULL_SIZES, PAPER, QUICK_SIZES, run_fig4

    try:
        low, high = (float(v) for v in entries.split(","))
    except ValueError:
        raise ValueError(f"--entries {entries!r}: expected LOW,HIGH, e.g. --entries -1,1")
    size_map = None
    if sizes is not None:
        default = QUICK_SIZES if quick else FULL_SIZES
        try:
            ns = [int(v) for v in sizes.split(",")]
        except ValueError:
            raise ValueError(f"--sizes {sizes!r}: expected comma-separated integers, e.g. --sizes 4,8")
        if any(n < 1 for n in ns):
            raise ValueError(f"--sizes {sizes!r}: sizes must be >= 1")
        size_map = {n: matrices or default.get(n, 20) for n in ns}
    rec = run_fig4(out=Path(out), quick=quick, seed=seed, n_average=n_average, low=low, high=high, sizes=size_map,
                   params=build_params("paper-4x4", None, None, params), command=_command_line(),
                   correct_steps=correct_steps, scaling=scaling)
    click.echo(f"{'n':>3} {'matrices':>8} {'eigvec err':>11} {'eigval err':>11} {'decomp err':>11}")
    for r in rec["sizes"].values():
        click.echo(f"{r['n']:>3} {r['n_matrices']:>8} {r['eigvec_error_mean']:>11.3g} {r['eigval_error_mean']:>11.3g} "
                   f"{r['decomposition_error_mean']:>11.3g}")
    click.echo(f"paper (4x4, 100 matrices): {PAPER['eigvec_error_mean']:.2g} {PAPER['eigval_error_mean']:.2g} "
               f"{PAPER['decomposition_error_mean']:.2g}")
    click.echo(f"record: {Path(out) / 'fig4.json'}")


@click.command("fig5")
@click.option("--out", type=click.Path(file_okay=False), required=True, help="folder for fig5.json and the panels")
@click.option("--quick", is_flag=True, help="200 test images instead of 1000")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--mnist-dir", type=click.Path(file_okay=False), default=None,
              help="folder with the MNIST IDX test files: test on them (train on all 5000 bundled digits)")
@click.option("--download", "download_url", default=None, metavar="URL",
              help="download the IDX test files from this mirror into --mnist-dir first (verified)")
@click.option("--n-test", type=click.IntRange(1, 10_000), default=None, help="test images (default 1000)")
@click.option("--epochs", type=click.IntRange(1, 1000), default=10, show_default=True, help="training epochs")
@click.option("--monitor-every", type=click.IntRange(1, 10**9), default=10, show_default=True,
              help="images between identity-input monitorings of the bank")
@click.option("--ramp", "ramp_K_per_s", type=float, default=0.01, show_default=True,
              help="temperature ramp during inference, K/s")
@click.option("--n-average", type=click.IntRange(1, 100_000), default=None,
              help="readings averaged per patch product (default: the twin's n_average, 1)")
@click.option("--param", "params", multiple=True, metavar="NAME=VALUE", help="override a twin parameter")
@handle_errors
def fig5_cmd(out, quick, seed, mnist_dir, download_url, n_test, epochs, monitor_every, ramp_K_per_s, n_average,
             params):
    """MNIST photonic neural network: convolution on the bank, FC layers digital (Fig. 5)."""
    from chil.experiments.fig5 import run_fig5

    if download_url:
        from chil.apps.mnist import download

        if mnist_dir is None:
            raise ValueError("--download needs --mnist-dir (where to put the files)")
        download(mnist_dir, base_url=download_url)
    rec = run_fig5(out=Path(out), quick=quick, seed=seed, mnist_dir=mnist_dir, n_test=n_test, epochs=epochs,
                   monitor_every=monitor_every, ramp_K_per_s=ramp_K_per_s, n_average=n_average,
                   params=build_params("paper-4x4", None, None, params), command=_command_line())
    click.echo(f"data: train {rec['data']['train']}; test {rec['data']['test']}")
    click.echo(f"digital accuracy {rec['digital_accuracy']:.1%}, photonic accuracy {rec['photonic_accuracy']:.1%}, "
               f"confusion matrices identical: {rec['confusion_identical']} ({rec['n_test']} test images)")
    ramp = rec["temperature_ramp"]["monitored"]
    click.echo(f"under a {ramp_K_per_s} K/s ramp with monitoring: {ramp['photonic_accuracy']:.1%}, identical: "
               f"{ramp['confusion_identical']} ({ramp['corrections']} corrections)")
    click.echo(f"record: {Path(out) / 'fig5.json'}")
