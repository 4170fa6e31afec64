"""Fig. S3 (Supplementary 7): the right-branch switch when the chip is 2 degC warmer.

One ring whose zero-current resonance sits 0.3 nm blue of its laser at 22 degC: at
+2 degC its weight at P = 0 is below the paper's target 0.9367, so the target cannot be
reached on the left branch. ChiL (model and initialisation from 22 degC) starts on the
left branch, lowers the current to 0 (phase 1), jumps to P = p_switch = 20 mA^2 (phase 2)
and converges on the right branch (phase 3).
"""

from __future__ import annotations

import numpy as np

from chil.control import program
from chil.experiments.pipeline import trial_chip, twin_of
from chil.session import prepare
from chil.twin import TwinChip, make_twin
from chil.twin.ambient import ConstantTemperature
from chil.twin.params import paper_4x4

__all__ = ["ONE_RING", "run_figs3", "phases"]

#: Target of the paper's example (Supplementary 7).
PAPER_TARGET = 0.9367


def ONE_RING(**overrides):
    """A single ring on its own laser (no fabrication offset), resonance 0.3 nm blue of its laser at 0 mA, 22 degC."""
    kw = dict(
        rows=1, cols=1, wavelengths_nm=(1542.2,), radius_um=(20.0,), design_detuning_nm=-0.3, fab_resonance_sigma_nm=0.0
    )
    kw.update(overrides)
    return paper_4x4(**kw)


def phases(p_mA2, *, p_switch_mA2: float) -> np.ndarray:
    """Phase (1, 2, 3) of every measured iteration: before the switch, the switch, after it."""
    p = np.asarray(p_mA2, dtype=float)
    jump = np.nonzero((np.abs(p[1:] - p_switch_mA2) < 1e-9) & (p[:-1] <= 1e-9))[0]
    out = np.ones(len(p), int)
    if len(jump):
        k = int(jump[0]) + 1
        out[k] = 2
        out[k + 1 :] = 3
    return out


def run_figs3(
    *,
    seed: int = 0,
    delta_T_C: float = 2.0,
    target: float = PAPER_TARGET,
    start_fraction: float = 0.5,
    max_iterations: int = 30,
    params=None,
) -> dict:
    """Program one ring to ``target`` at ``delta_T_C``; start at ``start_fraction`` x its 22 degC W = 0 current."""
    params = ONE_RING() if params is None else params
    prep = prepare(make_twin(params, seed=seed), bringup="none", preparation="paper")
    chip = trial_chip(prep, 1, seed=seed, ambient=ConstantTemperature(float(delta_T_C)))
    p0 = start_fraction * np.asarray(prep.init.p_mA2)[None]
    res = program(chip, np.full((1, 1, 1), target), prep.model, method="chil", p0_mA2=p0, max_iterations=max_iterations)
    p = res.history.p_mA2[:, 0, 0, 0]
    w = res.history.weights[:, 0, 0, 0]
    ph = phases(p, p_switch_mA2=prep.model.p_switch_mA2)
    # panel (a): the measured tuning curve at the same temperature (own laser)
    sweep = TwinChip(
        twin_of(prep).bank, np.random.default_rng([seed, 5]), ambient=ConstantTemperature(float(delta_T_C))
    )
    grid = np.linspace(0.0, 30.0, 151)
    curve = []
    for v in grid:
        sweep.set_controls(np.full((1, 1), v))
        curve.append(float(sweep.measure(np.ones(1), n_average=16)[0]))
    return {
        "delta_T_C": float(delta_T_C),
        "target": float(target),
        "p_mA2": p,
        "current_mA": np.sqrt(p),
        "weights": w,
        "phase": ph,
        "final_weight": float(res.weights[0, 0, 0]),
        "outcome": res.outcome.name,
        "stop_reason": res.stop_reason.name,
        "switched": bool(np.any(ph == 2)),
        "iterations": int(res.iterations[0]),
        "curve_p_mA2": grid,
        "curve_w": np.asarray(curve),
        "model": prep.model.to_json(),
        "seed": seed,
    }


def plot_figs3(rec: dict, path) -> None:
    """Draw Fig. S3 (tuning curve, current and weight of the three phases) from its record to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {1: "C0", 2: "C2", 3: "C3"}
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].plot(
        np.sqrt(rec["curve_p_mA2"]),
        rec["curve_w"],
        color="0.6",
        lw=1,
        label=f"tuning curve, +{rec['delta_T_C']:g} degC",
    )
    for k in (1, 2, 3):
        sel = rec["phase"] == k
        ax[0].plot(rec["current_mA"][sel], rec["weights"][sel], "o", color=colors[k], ms=4, label=f"phase {k}")
    ax[0].axhline(rec["target"], color="k", ls=":", lw=0.8)
    ax[0].set(xlabel="current I (mA)", ylabel="weight", title="(a) search point on the tuning curve")
    ax[0].legend(fontsize=7)
    it = np.arange(len(rec["p_mA2"]))
    for k in (1, 2, 3):
        sel = rec["phase"] == k
        ax[1].plot(it[sel], rec["current_mA"][sel], "o-", color=colors[k], ms=4)
        ax[2].plot(it[sel], rec["weights"][sel], "o-", color=colors[k], ms=4)
    ax[1].set(xlabel="iteration", ylabel="current I (mA)", title="(b) current")
    ax[2].axhline(rec["target"], color="k", ls=":", lw=0.8)
    ax[2].set(
        xlabel="iteration",
        ylabel="measured weight",
        title=f"(c) weight: target {rec['target']:.4f}, final {rec['final_weight']:.4f}",
    )
    fig.suptitle(f"Fig. S3 - regenerate: chil reproduce figs3 --out DIR --seed {rec['seed']}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
