"""Panels of Fig. 2 (one PNG each), drawn from the saved blocks."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, title: str) -> str:
    fig.suptitle(f"{title}\nregenerate: chil reproduce fig2", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path.name


def write_panels(out: Path, blocks: dict, result: dict) -> list[str]:
    """Draw Fig. 2's panels from the blocks of the run into ``out``; returns the file names written."""
    plt = _plt()
    names = []
    a4, _ = blocks["size-4x4"]
    # (b) spectra after alignment
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for i, s in enumerate(a4["aligned_spectra"]):
        ax.plot(a4["wavelength_nm"], 10 * np.log10(np.clip(s, 1e-4, None)), lw=0.8, label=f"row {i + 1}")
    for wl in a4["lasers_nm"]:
        ax.axvline(wl, color="k", ls=":", lw=0.7)
    ax.set(xlabel="wavelength (nm)", ylabel="through port (dB)")
    ax.legend(fontsize=7)
    names.append(
        _save(fig, out / "fig2b_spectra.png", "(b) through-port spectra after initial alignment (dotted: lasers)")
    )
    # (c)-(d) two rings
    a2, m2 = blocks["two-ring"]
    t = a2["targets"][:, :, 0]
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    ax.scatter(a2["lut_w"][:, 0, 0], a2["lut_w"][:, 1, 0], s=6, color="0.6", label=f"LUT {m2['lut']['bits']:.1f} bit")
    ax.scatter(
        a2["chil_w"][:, 0, 0], a2["chil_w"][:, 1, 0], s=6, color="C0", label=f"ChiL {m2['chil']['bits']:.1f} bit"
    )
    ax.scatter(t[:, 0], t[:, 1], s=14, facecolors="none", edgecolors="k", lw=0.5, label="target")
    ax.set(xlabel="weight of MRR 1", ylabel="weight of MRR 2")
    ax.legend(fontsize=7)
    names.append(_save(fig, out / "fig2c_two_ring.png", "(c) target and measured weights, 2 MRRs"))
    fig, ax = plt.subplots(figsize=(5, 3.2))
    err = (a2["chil_w"] - a2["targets"]).ravel()
    ax.hist(err * 1e3, bins=40, color="C0")
    ax.set(xlabel="ChiL weight error (x 1e-3)", ylabel="count")
    names.append(_save(fig, out / "fig2d_errors.png", "(d) weight errors, 2 MRRs, ChiL"))
    # (e) precision vs size
    fig, ax = plt.subplots(figsize=(5, 3.5))
    recs = result["records"]
    for method, color in (("chil", "C0"), ("chil-fast", "C2"), ("lut", "0.5")):
        r = [x for x in recs if x["method"] == method]
        ax.plot([x["rows"] * x["cols"] for x in r], [x["bits"] for x in r], "o-", color=color, label=method)
    ax.axhline(9, color="k", ls=":", lw=0.8)
    ax.set(
        xscale="log",
        xticks=[2, 4, 8, 16],
        xticklabels=["2", "4", "8", "16"],
        xlabel="number of weights",
        ylabel="precision (bit)",
    )
    ax.legend()
    names.append(_save(fig, out / "fig2e_precision.png", "(e) precision vs bank size"))
    # (f) error distribution 4x4 ChiL per ring
    fig, ax = plt.subplots(figsize=(8, 3.2))
    e = (a4["chil_w"] - a4["targets"]).reshape(len(a4["targets"]), -1) * 1e3
    ax.violinplot([e[:, q] for q in range(e.shape[1])], showmedians=True)
    ax.set(xlabel="weight index", ylabel="error (x 1e-3)")
    names.append(_save(fig, out / "fig2f_violin.png", "(f) error distribution, 4x4 bank, ChiL"))
    # (g)-(h) one run
    hp, hw = a4["chil_history_p"][:, 0], a4["chil_history_w"][:, 0]
    k = np.arange(len(hp))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(k, hp.reshape(len(k), -1), lw=1)
    ax.set(xlabel="iteration", ylabel="P = I^2 (mA^2)")
    names.append(_save(fig, out / "fig2g_controls.png", "(g) control variables, one run, 4x4"))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    lines = ax.plot(k, hw.reshape(len(k), -1), lw=1)
    for line, tv in zip(lines, a4["targets"][0].ravel(), strict=False):
        ax.axhline(tv, color=line.get_color(), ls="--", lw=0.6)
    ax.set(xlabel="iteration", ylabel="weight")
    names.append(_save(fig, out / "fig2h_weights.png", "(h) weights, one run, 4x4 (dashed: targets)"))
    # (i) the paper's statistic: the RMSE averaged over the runs, and its precision, per iteration
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    for method, color in (("chil", "C0"), ("chil-fast", "C2")):
        bits = np.asarray(result["convergence_4x4"][method], dtype=float)
        ax.plot(np.arange(len(bits)), bits, "o-", ms=3, color=color, label=f"{method} (9 bit at {_first(bits)})")
    ax.axhline(9, color="k", ls=":", lw=0.8)
    ax.set(xlabel="iteration", ylabel="precision of the mean RMSE (bit)")
    ax.legend(fontsize=7)
    n = len(a4["targets"])
    names.append(_save(fig, out / "fig2i_convergence.png", f"(i) precision of the RMSE averaged over {n} runs, 4x4"))
    return names


def _first(bits) -> str:
    hit = np.nonzero(np.asarray(bits) >= 9.0)[0]
    return f"iteration {hit[0]}" if hit.size else "never"
