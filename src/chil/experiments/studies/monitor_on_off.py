"""Healthy chip: every iterative method with the health monitor on and off gives the same precision."""

from __future__ import annotations

import numpy as np

from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.session import prepare
from chil.twin import make_twin, paper_4x4


def run(*, seed: int, targets: int, draws: tuple, methods: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    prep = prepare(make_twin(paper_4x4(), seed=seed), bringup="none", preparation="paper")
    out = []
    for method in methods:
        for draw in draws:
            t = random_targets(np.random.default_rng(draw), (targets, 4, 4))
            for checks in (True, False):
                res, chip = run_trials(prep, t, method=method, seed=draw, health=checks)
                out.append(
                    {
                        "method": method,
                        "targets_seed": draw,
                        "checks": "on" if checks else "off",
                        "bits": res.bits,
                        "true_bits": true_bits(chip, res),
                        "median_iterations": float(np.median(res.iterations)),
                        "flagged": len(res.flagged_rings),
                        "common_mode": len(res.common_mode),
                    }
                )
    return out


STUDY = Study(
    "monitor-on-off",
    "healthy paper-4x4: precision with the health monitor's checks on and off",
    run,
    options={"seed": 1, "targets": 100, "draws": (3, 4, 5), "methods": ("chil-fast", "chil")},
    columns=(
        ("method", "method", ""),
        ("targets_seed", "targets seed", "d"),
        ("checks", "checks", ""),
        ("bits", "measured bits", ".3f"),
        ("true_bits", "true bits", ".3f"),
        ("median_iterations", "median iterations", ".0f"),
        ("flagged", "flagged", "d"),
        ("common_mode", "common-mode events", "d"),
    ),
)
