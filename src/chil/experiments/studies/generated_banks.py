"""Generated banks from a cold chip with only the one-ring model: what `chil program --rows R --cols C --seed S`
gives, per seed, for the default method and the paper's rule (one random target per chip)."""

from __future__ import annotations

import numpy as np

from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.session import prepare
from chil.twin import generated_bank, make_twin


def run(*, rows: int, cols: int, seeds: tuple, methods: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    out = []
    for seed in seeds:
        chip = make_twin(generated_bank(rows=rows, cols=cols), seed=seed)
        prep = prepare(chip)
        target = random_targets(np.random.default_rng(seed + 1), (rows, cols))  # as chil program --seed S
        for method in methods:
            res = prep.program(target, method=method)
            out.append(
                {
                    "rows": rows,
                    "cols": cols,
                    "seed": seed,
                    "method": method,
                    "outcome": res.outcome.name,
                    "stop_reason": res.stop_reason.name,
                    "bits": res.bits,
                    "true_bits": float(bit_precision(chip.true_weights(res.p_mA2), target)),
                    "iterations_to_9bit": int(np.max(res.iterations_to(9.0))),
                    "reached": res.reached,
                }
            )
    return out


STUDY = Study(
    "generated-banks",
    "generated banks from a cold chip: the default method and the paper's rule per seed",
    run,
    options={"rows": 8, "cols": 8, "seeds": (0, 1, 2, 3, 4, 5), "methods": ("chil-fast", "chil")},
    columns=(
        ("rows", "rows", "d"),
        ("cols", "cols", "d"),
        ("seed", "seed", "d"),
        ("method", "method", ""),
        ("bits", "measured bits", ".2f"),
        ("true_bits", "true bits", ".2f"),
        ("iterations_to_9bit", "iterations to 9 bit", "d"),
        ("status", "status", ""),
        ("reached", "reached", ""),
    ),
)
