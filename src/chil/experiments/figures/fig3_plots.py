"""Fig. 3 panels and tables from a ``run_fig3`` record (the plots and Markdown of ``chil reproduce fig3``)."""

from __future__ import annotations

from typing import Any

import numpy as np


def plot_fig3(rec: dict, out, *, command: str) -> list:
    """fig3a (tuning curves), fig3b (precision vs offset), fig3cd (recovery), fig3_wide (+-5 degC)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, name):
        fig.suptitle(f"regenerate: {command}", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / name, dpi=120)
        plt.close(fig)
        paths.append(out / name)

    tc = rec["tuning_curves"]
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for dT, w in tc["weights"].items():
        ax.plot(
            tc["current_mA"],
            w,
            label=f"{22 + float(dT):g} degC",
            color={0.0: "k", 2.0: "C3", -2.0: "C0"}.get(float(dT)),
        )
    ax.set(xlabel="current I (mA)", ylabel="measured weight", title=f"(a) ring {tuple(tc['ring'])}")
    ax.legend()
    save(fig, "fig3a.png")

    fig, ax = plt.subplots(figsize=(5.5, 4))
    paper = [r for r in rec["records"] if r.get("sweep") == "paper"]
    for method, style in (("chil", "o-C0"), ("chil+realign", "s--C2"), ("lut", "^-C7")):
        pts = sorted((r["delta_T_C"], r["bits"]) for r in paper if r["method"] == method)
        if pts:
            x, y = zip(*pts, strict=True)
            ax.plot(
                x,
                y,
                style[:-2],
                color=style[-2:],
                label={"lut": "LUT (2x1, 22 degC)", "chil": "ChiL (4x4)", "chil+realign": "ChiL + realign (4x4)"}[
                    method
                ],
            )
    ax.axhline(9, color="k", ls=":", lw=0.8)
    ax.set(xlabel="temperature offset from 22 degC (K)", ylabel="measured precision (bit)", title="(b) precision")
    ax.legend(fontsize=8)
    save(fig, "fig3b.png")

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for a, r in zip(ax, rec["recovery"], strict=False):
        for h in r["histories"]:
            a.plot(np.arange(len(h)) + 2, h, color="C0", alpha=0.4, lw=0.8)
        a.axhline(9, color="k", ls=":", lw=0.8)
        a.set(
            xlabel="heater updates after the step (2 compensation rounds, then ChiL)",
            title=f"({'c' if r['step_C'] > 0 else 'd'}) step {r['step_C']:+g} degC: median "
            f"{r['median_updates_to_9bit']} updates to 9 bit",
        )
    ax[0].set_ylabel("measured precision (bit)")
    save(fig, "fig3cd.png")

    wide = [r for r in rec["records"] if r.get("sweep") == "wide"]
    names = sorted({r["preset"] for r in wide})
    if names:
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for k, name in enumerate(names):
            for method, ls in (("chil", ":"), ("chil+realign", "-")):
                wide_pts = sorted(
                    (r["delta_T_C"], r["bits_feasible"] or np.nan, r["feasible_fraction"])
                    for r in wide
                    if r["preset"] == name and r["method"] == method
                )
                x, b, f = zip(*wide_pts, strict=True)
                ax[0].plot(x, b, ls, marker="o", ms=3, color=f"C{k}", label=f"{name} {method}")
                if method == "chil+realign":
                    ax[1].plot(x, f, ls, marker="o", ms=3, color=f"C{k}", label=name)
        ax[0].axhline(9, color="k", ls=":", lw=0.8)
        ax[0].set(xlabel="offset (K)", ylabel="precision of feasible targets (bit)", title="+-5 degC sweep")
        ax[1].set(xlabel="offset (K)", ylabel="feasible fraction of targets", title="feasible region (realigned ChiL)")
        ax[0].legend(fontsize=6)
        ax[1].legend(fontsize=7)
        save(fig, "fig3_wide.png")
    return paths


def markdown_tables(rec: dict) -> str:
    """The Fig. 3 numbers as Markdown tables (written next to fig3.json by the CLI)."""
    lines = [
        "| offset (K) | ChiL 4x4 (bit) | ChiL + realign 4x4 (bit) | LUT 2x1 (bit) | ChiL trials reaching 9 bit | "
        "ChiL+realign trials reaching 9 bit |",
        "|---|---|---|---|---|---|",
    ]
    paper: dict[Any, Any] = {}
    for r in rec["records"]:
        if r.get("sweep") == "paper":
            paper.setdefault(r["delta_T_C"], {})[r["method"]] = r
    for dT in sorted(paper):
        m = paper[dT]
        lines.append(
            f"| {dT:+.1f} | {m['chil']['bits']:.2f} | {m['chil+realign']['bits']:.2f} | {m['lut']['bits']:.2f} | "
            f"{m['chil']['reached_9bit_fraction']:.2f} | {m['chil+realign']['reached_9bit_fraction']:.2f} |"
        )
    lines += [
        "",
        "| preset | method | offset (K) | bits (all) | bits (feasible targets) | feasible fraction | "
        "infeasible rings by reason |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rec["records"]:
        if r.get("sweep") != "wide":
            continue
        bf = "-" if r["bits_feasible"] is None else f"{r['bits_feasible']:.2f}"
        reasons = ", ".join(f"{k} {v}" for k, v in r["infeasible_rings"].items() if v) or "-"
        lines.append(
            f"| {r['preset']} | {r['method']} | {r['delta_T_C']:+.0f} | {r['bits']:.2f} | {bf} | "
            f"{r['feasible_fraction']:.2f} | {reasons} |"
        )
    lines += [
        "",
        "| step (K) | seeds | median heater updates to 9 bit | reached 9 bit | median lab time to 9 bit (s) | "
        "skipped seeds |",
        "|---|---|---|---|---|---|",
    ]
    for r in rec["recovery"]:
        t = "-" if r["median_lab_time_to_9bit_s"] is None else f"{r['median_lab_time_to_9bit_s']:.2f}"
        lines.append(
            f"| {r['step_C']:+.1f} | {len(r['seeds'])} | {r['median_updates_to_9bit']} | "
            f"{r['reached_fraction']:.2f} | {t} | {sorted(r['skipped_seeds']) or '-'} |"
        )
    lines += ["", "| preset | offsets with every target feasible (K) |", "|---|---|"]
    for name, fr in rec["feasible_range"].items():
        lines.append(f"| {name} | {fr['all_feasible_C']} |")
    return "\n".join(lines) + "\n"
