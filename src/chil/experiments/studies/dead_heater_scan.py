"""One dead (open-circuit) heater at every position of the paper-4x4 twin: precision of the other 15 rings.

For each ring, the heater is opened after initialisation and the targets are programmed; per
dead ring: the precision of the healthy (unflagged) rings, the measured and true (twin ground
truth) precision pooled over the other 15 rings, in how many trials the dead ring was named, and
how many other rings were flagged.
"""

from __future__ import annotations

import numpy as np

from chil.control import program
from chil.experiments.pipeline import trial_chip
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.session import prepare
from chil.twin import faults, make_twin, paper_4x4


def run(*, seed: int, targets: int, method: str) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    prep = prepare(make_twin(paper_4x4(), seed=seed), bringup="none", preparation="paper")
    t = random_targets(np.random.default_rng([seed, 1]), (targets, 4, 4))
    out = []
    for ring in np.ndindex(4, 4):
        chip = trial_chip(prep, targets, seed=seed)
        chip.faults.append(faults.OpenHeater([ring], shape=(4, 4)))
        res = program(chip, t, prep.model, method=method, p0_mA2=np.broadcast_to(prep.init.p_mA2, t.shape))
        others = np.ones((4, 4), bool)
        others[ring] = False
        out.append(
            {
                "dead_ring": list(ring),
                "method": method,
                "bits_healthy": res.bits_healthy,
                "others_bits": float(bit_precision(res.weights[:, others], t[:, others], axis=None)),
                "others_true_bits": float(bit_precision(chip.true_weights()[:, others], t[:, others], axis=None)),
                "named": sum(1 for k in res.flagged_rings if k[1:] == ring),
                "trials": targets,
                "other_flags": sum(1 for k in res.flagged_rings if k[1:] != ring),
            }
        )
    return out


STUDY = Study(
    "dead-heater-scan",
    "a dead heater at each of the 16 positions of paper-4x4: what the other rings reach",
    run,
    options={"seed": 0, "targets": 30, "method": "chil-fast"},
    columns=(
        ("dead_ring", "dead ring", ""),
        ("bits_healthy", "healthy rings (bit)", ".2f"),
        ("others_bits", "other 15 measured (bit)", ".2f"),
        ("others_true_bits", "other 15 true (bit)", ".2f"),
        ("named", "trials naming it", "d"),
        ("other_flags", "other flags", "d"),
    ),
)
