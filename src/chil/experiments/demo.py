"""``chil demo``: one ring characterised, the cold chip initialised, then the default method, the paper's
ChiL rule and the lookup table on one random target — on the twin or on a lab bench."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chil.control import DEFAULT_METHOD
from chil.experiments.targets import random_targets
from chil.files import atomic_write_json
from chil.metrics import bit_precision
from chil.progress import task
from chil.session import prepare

#: The methods the demo runs, in order, with their display names.
DEMO_METHODS = ((DEFAULT_METHOD, f"{DEFAULT_METHOD} (default)"), ("chil", "chil (paper's rule)"), ("lut", "LUT (k=50)"))


def run_demo(
    chip, *, seed: int = 0, out: Path = Path("chil-demo"), quiet: bool = False, preparation: dict | None = None
) -> dict:
    """Run the demo on ``chip`` (any :class:`chil.chip.Chip`); write demo.png and demo.json to ``out``.

    ``preparation``: :func:`chil.prepare`'s arguments (default: its defaults, which decide whether the chip needs a
    bring-up)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=quiet)
    twin = hasattr(chip, "true_weights")
    with task("demo: characterising one ring and initialising the cold chip (bring-up where it needs one)"):
        prep = prepare(chip, **(preparation or {}))
    m = prep.model
    console.print(f"preparation: {prep.preparation}")
    for f in prep.findings:
        console.print(f"  {f.level}: {f.text()}", markup=False)
    truth = f" (twin: {chip.bank.gamma_nm_per_mA2[m.ring]:.4f})" if twin else ""
    console.print(
        f"one-ring model from ring {m.ring}: gamma = {m.gamma_nm_per_mA2:.4f} nm/mA^2{truth}, |dW/dP| in "
        f"[{m.g_min_per_mA2:.3f}, {m.g_max_per_mA2:.3f}] /mA^2"
    )
    target = random_targets(np.random.default_rng(seed + 1), (chip.rows, chip.cols))
    results: dict = {}
    rows: list[dict] = []
    with task("demo: programming with each method", total=len(DEMO_METHODS)) as t:
        for method, label in DEMO_METHODS:
            res = prep.program(target, method=method, calibration=None if method == "lut" else prep.calibration)
            results[method] = res
            rows.append(
                {
                    "method": method,
                    "label": label,
                    "bits": res.bits,
                    "true_bits": float(bit_precision(chip.true_weights(res.p_mA2), target, axis=None))
                    if twin
                    else None,
                    "iterations": int(np.max(res.iterations)),
                    "iterations_to_9bit": int(np.max(res.iterations_to(9.0))),
                    "measurements": res.counters.measurements,
                    "calibration_measurements": res.calibration.measurements,
                    "lab_time_s": res.counters.lab_time_s + res.calibration.lab_time_s,
                    "outcome": res.outcome.name,
                    "stop_reason": res.stop_reason.name,
                }
            )
            t.advance(note=f"{method}: {res.bits:.2f} bit")
    table = Table(title=f"{'twin' if twin else 'bench'}, seed {seed}: one random target, {chip.rows * chip.cols} rings")
    for col in ("method", "bits", "true bits", "iterations", "measurements (+calibration)", "lab time"):
        table.add_column(col, justify="right")
    for r in rows:
        true = "-" if r["true_bits"] is None else f"{r['true_bits']:.2f}"
        table.add_row(
            r["label"],
            f"{r['bits']:.2f}",
            true,
            str(r["iterations"]),
            f"{r['measurements']} (+{r['calibration_measurements']})",
            f"{r['lab_time_s']:.1f} s",
        )
    console.print(table)
    out.mkdir(parents=True, exist_ok=True)
    fig_path = out / "demo.png"
    _figure(target, results, fig_path)
    atomic_write_json(
        out / "demo.json",
        {
            "seed": seed,
            "chip": "twin" if twin else "bench",
            "preparation": prep.preparation,
            "findings": [f.as_dict() for f in prep.findings],
            "records": rows,
            "model": m.to_json(),
        },
    )
    console.print(f"figure: {fig_path}   record: {out / 'demo.json'}")
    return {"records": rows}


def _figure(target, results: dict, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot([0, 1], [0, 1], color="0.7", lw=1)
    colors = {DEFAULT_METHOD: "C0", "chil": "C1", "lut": "0.5"}
    for method, label in DEMO_METHODS[::-1]:
        res = results[method]
        ax[0].scatter(
            target.ravel(), res.weights.ravel(), color=colors[method], s=18, label=f"{label} ({res.bits:.1f} bit)"
        )
    ax[0].set(xlabel="target weight", ylabel="measured weight", title=f"{target.size} rings, one target")
    ax[0].legend(fontsize=8)
    for method, label in DEMO_METHODS[:2]:
        bits = results[method].history.bits
        ax[1].plot(np.arange(len(bits)), bits, "o-", color=colors[method], label=label)
    ax[1].axhline(results["lut"].bits, color="0.5", ls="--", label="LUT")
    ax[1].axhline(9, color="k", lw=0.8, ls=":")
    ax[1].set(xlabel="iteration", ylabel="measured precision (bit)", title="convergence")
    ax[1].legend(fontsize=8)
    fig.suptitle("regenerate: chil demo")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
