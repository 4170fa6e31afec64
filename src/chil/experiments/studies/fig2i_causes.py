"""Why the paper's rule needs more iterations to 9 bits on the twin than "about 10" (Fig. 2i).

The paper's statistic: the precision of the RMSE averaged over the experiments, at every
iteration. This study recomputes it on paper-4x4 (chip seed 0, the same targets) for the
paper's rule and the default method while switching off one suspect at a time: the reading
noise (all of it, or two thirds), the one-linewidth step cap, the thermal crosstalk (half,
none), and with eta = 1 instead of the paper's 0.5. It also records the precision of the
noise-free weights at the same controls (twin ground truth), which tells a controller slowed
by noisy readings from a statistic lowered by them.
"""

from __future__ import annotations

import numpy as np

from chil.experiments.convergence import convergence_statistics
from chil.experiments.pipeline import run_trials
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.session import prepare
from chil.twin import make_twin, paper_4x4

VARIANTS = {
    "twin as calibrated": {},
    "no reading noise, no wander": dict(
        relative_power_noise=0.0, detector_noise_mW=0.0, ambient_wander_K_per_sqrt_s=0.0
    ),
    "reading noise / 3": dict(relative_power_noise=0.0006),
    "crosstalk x 0.5": dict(crosstalk_scale=0.5),
    "no crosstalk": dict(crosstalk_scale=0.0),
}
RUNS: tuple[tuple[str, dict], ...] = (
    ("chil", {}),
    ("chil", {"max_step_mA2": None}),
    ("chil", {"eta": 1.0}),
    ("chil-fast", {}),
)


def run(*, seed: int, targets: int, iterations: int, variants: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    t = random_targets(np.random.default_rng([seed, 50]), (targets, 4, 4))
    out = []
    for name in variants:
        prep = prepare(make_twin(paper_4x4(**VARIANTS[name]), seed=seed), bringup="none", preparation="paper")
        for method, opts in RUNS:
            res, chip = run_trials(
                prep, t, method=method, seed=seed + 1, max_iterations=iterations, patience=iterations, **opts
            )
            stats = convergence_statistics(res, true_weights=chip.true_weights)
            out.append(
                {
                    "twin": name,
                    "method": method,
                    "options": ", ".join(f"{k}={v}" for k, v in opts.items()) or "-",
                    **stats,
                }
            )
    return out


STUDY = Study(
    "fig2i-causes",
    "iterations to 9 bits on Fig. 2i's statistic, with one suspect switched off at a time",
    run,
    options={"seed": 0, "targets": 100, "iterations": 30, "variants": tuple(VARIANTS)},
    choices={"variants": tuple(VARIANTS)},
    columns=(
        ("twin", "twin", ""),
        ("method", "method", ""),
        ("options", "options", ""),
        ("iterations_to_9bit_mean_rmse", "mean-RMSE statistic: iteration of 9 bit", "d"),
        ("iterations_to_9bit_median", "median per-trial iteration", "g"),
        ("true_iterations_to_9bit_mean_rmse", "same, noise-free weights", "d"),
        ("bits_mean_rmse_at", "mean-RMSE bits at iterations 4, 8, 12, 16, 20", ".2f"),
    ),
)
