"""Calibration of the paper-4x4 twin's two unpublished quantities against the paper's measured precisions.

The twin's physics is fixed by the cited parameters; two quantities are not published and
are calibrated on this grid:

* ``relative_power_noise`` (laser-power + polarisation fluctuation per reading): sets the
  ChiL noise floor; the paper measures ~9.4 bit for 2 rings;
* ``crosstalk_scale`` (multiplier on the cited 3-D-simulation kernel): sets how badly the
  crosstalk-blind LUT does; the paper measures ~5.4 bit for 2 rings and ~1.5 bit for 16.

The chosen values are the BankParams defaults (docs/parameters.md shows this table).
"""

from __future__ import annotations

import numpy as np

from chil.control.model.build import build_model
from chil.experiments.figures.fig2 import Fig2Config, _program_block
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.twin import make_twin, paper_4x4

PAPER = {"chil_2": 9.4, "lut_2": 5.4, "lut_16": 1.5}


def _evaluate(noise: float, scale: float, *, seed: int, n_targets: int) -> dict:
    chip = make_twin(paper_4x4(relative_power_noise=noise, crosstalk_scale=scale), seed=seed)
    model = build_model(chip)
    cfg = Fig2Config(seed=seed, n_targets=n_targets, repeats=1)
    out = {}
    for m, n, key in ((2, 1, "2"), (4, 4, "16")):
        targets = random_targets(np.random.default_rng([seed, m, n]), (n_targets, m, n))
        _, meta = _program_block(cfg, chip.bank.sub_bank(m, n), model, targets, stream=100 + m * n)
        out.update(
            {
                f"chil_{key}": meta["chil"]["bits"],
                f"lut_{key}": meta["lut"]["bits"],
                f"it9_{key}": meta["chil"]["iterations_to_9bit"],
            }
        )
    return out


def run(*, targets: int, seeds: tuple, noise: tuple, scale: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    out = []
    for nz in noise:
        for sc in scale:
            rows = [_evaluate(nz, sc, seed=s, n_targets=targets) for s in seeds]
            mean = {k: float(np.nanmean([r[k] if r[k] is not None else np.nan for r in rows])) for k in rows[0]}
            out.append({"relative_power_noise": nz, "crosstalk_scale": sc, **mean})
    return out


STUDY = Study(
    "twin-calibration",
    "the twin's reading noise and crosstalk scale against the paper's ChiL and LUT precisions "
    f"(paper: ChiL {PAPER['chil_2']} bit at 2 rings, LUT {PAPER['lut_2']} at 2 and {PAPER['lut_16']} at 16)",
    run,
    options={
        "targets": 40,
        "seeds": (0, 1),
        "noise": (0.0005, 0.001, 0.0015, 0.002, 0.0025),
        "scale": (0.75, 1.0, 1.25),
    },
    columns=(
        ("relative_power_noise", "relative_power_noise", "g"),
        ("crosstalk_scale", "crosstalk_scale", "g"),
        ("chil_2", "ChiL 2 rings", ".2f"),
        ("lut_2", "LUT 2 rings", ".2f"),
        ("chil_16", "ChiL 16", ".2f"),
        ("lut_16", "LUT 16", ".2f"),
        ("it9_16", "ChiL iterations to 9 bit (16)", ".1f"),
    ),
)
