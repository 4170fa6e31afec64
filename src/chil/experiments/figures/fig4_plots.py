"""Fig. 4 panels from a ``run_fig4`` record (the figures of ``chil reproduce fig4``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def fig4_figures(record: dict, out: Path) -> None:
    """Draw Fig. 4's panels (errors against size, one example's convergence) from its record into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cmd = record["command"]
    r4 = record["sizes"].get("4") or next(iter(record["sizes"].values()))
    n = r4["n_pairs"]
    # (b) box plot of per-pair errors
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.8))
    ev, el = np.asarray(r4["eigvec_error_per_pair"]), np.asarray(r4["eigval_error_per_pair"])
    floor = 1e-12
    ax[0].boxplot([np.maximum(ev[:, i], floor) for i in range(n)], tick_labels=[f"v{i + 1}" for i in range(n)])
    ax[1].boxplot([np.maximum(el[:, i], floor) for i in range(n)], tick_labels=[f"λ{i + 1}" for i in range(n)])
    if r4["decomposition_error"] is not None:
        ax[2].boxplot([np.maximum(np.asarray(r4["decomposition_error"]), floor)], tick_labels=["A_rec"])
    titles = ("eigenvector error (eq. 6)", "eigenvalue error (eq. 7)", "decomposition RMS (eq. 8)")
    for a_, title in zip(ax, titles, strict=True):
        a_.set_yscale("log")
        a_.set_title(title)
    fig.suptitle(
        f"Fig. 4b: {r4['n_matrices']} random {r4['n']}x{r4['n']} matrices, {n} pairs; regenerate: {cmd}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(out / "fig4b_errors.png", dpi=110)
    plt.close(fig)
    # (c) first eigenvector / eigenvalue, (d) reconstruction
    ex = r4["example"]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    idx = np.arange(r4["n"])
    ax[0].plot(idx, ex["v1_numpy"], "o", mfc="none", ms=10, label="numpy")
    ax[0].plot(idx, ex["v1_chip"], "x", color="C3", label="chip")
    if len(idx) <= 16:
        ax[0].set(xticks=idx, xticklabels=[f"v1{i + 1}" for i in idx])
    ax[0].set(
        xlabel="component index",
        ylabel="component",
        title=f"Fig. 4c: λ1 chip {ex['lambda1_chip']:.5f}, numpy {ex['lambda1_numpy']:.5f}",
    )
    ax[0].legend()
    a_m, rec = np.asarray(ex["matrix"]).ravel(), np.asarray(ex["reconstructed"]).ravel()
    ax[1].plot(a_m, "o", mfc="none", ms=9, color="C0", label="A")
    ax[1].plot(rec, ".", color="C3", label="A_rec (chip)")
    partial = "" if r4["n_pairs"] == r4["n"] else f" from {r4['n_pairs']} of {r4['n']} pairs only"
    ax[1].set(xlabel="element (row-major)", ylabel="value", title=f"Fig. 4d: reconstructed matrix{partial}")
    ax[1].legend()
    fig.suptitle(f"regenerate: {cmd}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig4cd_example.png", dpi=110)
    plt.close(fig)
    # error growth with size
    sizes = sorted(record["sizes"].values(), key=lambda r: r["n"])
    if len(sizes) > 1:
        fig, ax = plt.subplots(figsize=(5, 3.8))
        ns = [r["n"] for r in sizes]
        for key, label in (
            ("eigvec_error_mean", "eigenvector (v1)"),
            ("eigval_error_mean", "eigenvalue (λ1)"),
            ("decomposition_error_mean", "decomposition"),
        ):
            ax.plot(ns, [np.nan if r[key] is None else r[key] for r in sizes], "o-", label=label)
        ax.set(
            xscale="log",
            yscale="log",
            xticks=ns,
            xlabel="matrix size n",
            ylabel="mean error",
            title="error growth with size (tiled on the bank)",
        )
        ax.set_xticklabels([str(v) for v in ns])
        ax.legend(fontsize=8)
        fig.suptitle(f"regenerate: {cmd}", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "fig4_sizes.png", dpi=110)
        plt.close(fig)
