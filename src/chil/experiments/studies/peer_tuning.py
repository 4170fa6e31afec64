"""Grid search of the gradient peers' two parameters on paper-4x4 (how their registry defaults were chosen).

Same chip (seed 0), same initialisation, same targets and noise seed for every setting; the
setting with the best true precision is the registry default (chil.control.registry).
"""

from __future__ import annotations

import itertools

import numpy as np

from chil.experiments.compare import compare_params
from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.session import prepare
from chil.twin import make_twin

_AMPLITUDE = {"finite-difference": "delta_mA2", "dither": "amplitude_mA2"}


def run(*, seed: int, targets: int, etas: tuple, amplitudes_mA2: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    prep = prepare(make_twin(compare_params(4, 4), seed=seed))
    t = random_targets(np.random.default_rng(5), (targets, 4, 4))
    out = []
    for method, amp in _AMPLITUDE.items():
        for eta, a in itertools.product(etas, amplitudes_mA2):
            res, chip = run_trials(prep, t, method=method, seed=7, eta=eta, **{amp: a})
            it9 = np.atleast_1d(res.iterations_to(9.0))
            out.append(
                {
                    "method": method,
                    "eta": eta,
                    "amplitude_mA2": a,
                    "bits": res.bits,
                    "true_bits": true_bits(chip, res),
                    "reached_9bit": float(np.mean(it9 >= 0)),
                    "readings": res.counters.readings,
                }
            )
    return out


STUDY = Study(
    "peer-tuning",
    "grid search of the finite-difference and dithering parameters on paper-4x4",
    run,
    options={"seed": 0, "targets": 20, "etas": (0.3, 0.5, 0.8, 1.0), "amplitudes_mA2": (0.3, 1.0, 2.0)},
    columns=(
        ("method", "method", ""),
        ("eta", "eta", "g"),
        ("amplitude_mA2", "perturbation / dither (mA^2)", "g"),
        ("bits", "measured bits", ".2f"),
        ("true_bits", "true bits", ".2f"),
        ("reached_9bit", "trials reaching 9 bit", ".0%"),
        ("readings", "readings", "d"),
    ),
)
