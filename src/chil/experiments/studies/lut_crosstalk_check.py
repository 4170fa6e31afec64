"""Why lut-crosstalk stays near the plain LUT: its measured matrix at several biases and probes,
then the twin's true thermal matrix (twin-only knowledge) and the identity in its place."""

from __future__ import annotations

import numpy as np

from chil.control.methods.lut_crosstalk import CrosstalkLut, build_crosstalk_lut
from chil.experiments.compare import compare_params
from chil.experiments.pipeline import run_trials, twin_of
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.session import prepare
from chil.twin import make_twin


def run(*, seed: int, targets: int, biases: tuple, probes_mA2: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    prep = prepare(make_twin(compare_params(4, 4), seed=seed))
    n = prep.chip.rows * prep.chip.cols
    x_true = twin_of(prep).bank.crosstalk.matrix
    t = random_targets(np.random.default_rng(0), (targets, 4, 4))
    off = ~np.eye(n, dtype=bool)
    out, cal = [], None
    for bias in biases:
        for probe in probes_mA2:
            cal = build_crosstalk_lut(prep.chip, prep.model, bias_weight=bias, probe_mA2=probe)
            res, _ = run_trials(prep, t, method="lut-crosstalk", seed=2, calibration_data=cal)
            out.append(
                {
                    "matrix": "measured",
                    "bias_weight": bias,
                    "probe_mA2": probe,
                    "bits": res.bits,
                    "matrix_rms_error": float(np.sqrt(np.mean((cal.crosstalk - x_true)[off] ** 2))),
                }
            )
    assert cal is not None, "biases and probes_mA2 must not be empty"
    for label, x in (("true (twin only)", x_true), ("identity (plain LUT)", np.eye(n))):
        res, _ = run_trials(
            prep, t, method="lut-crosstalk", seed=2, calibration_data=CrosstalkLut(cal.lut, x, cal.counters)
        )
        out.append({"matrix": label, "bits": res.bits})
    return out


STUDY = Study(
    "lut-crosstalk-check",
    "lut-crosstalk with measured, true and identity crosstalk matrices on paper-4x4",
    run,
    options={"seed": 0, "targets": 20, "biases": (0.5, 0.7, 0.85), "probes_mA2": (2.0, 4.0, 8.0)},
    columns=(
        ("matrix", "matrix", ""),
        ("bias_weight", "bias weight", "g"),
        ("probe_mA2", "probe (mA^2)", "g"),
        ("matrix_rms_error", "off-diagonal rms error", ".4f"),
        ("bits", "measured bits", ".2f"),
    ),
)
