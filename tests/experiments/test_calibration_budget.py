"""The prototype initialisation of tools/benchmarks/calibration_budget.py: two sweeps in all, then readings."""

import numpy as np
from tools.benchmarks.calibration_budget import prototype_initialise

from chil.control.model.build import build_model, cold_spectra
from chil.twin import make_twin, paper_4x4


def test_prototype_aligns_the_paper_chip_with_one_sweep_beyond_the_models():
    chip = make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=1)
    spectra, grid = cold_spectra(chip)
    model = build_model(chip, spectra=spectra, grid=grid)
    assert chip.counters.spectra == 1
    init, coupling = prototype_initialise(chip, model, spectra=spectra, grid=grid)
    assert chip.counters.spectra == 2 and init.counters.spectra == 1
    assert init.chil.bits >= 9.0 and not init.chil.flagged_rings
    assert np.all(coupling.coef >= 0) and coupling.coarse  # 16 rings: one near and one far coefficient
    assert chip.counters.lab_time_s < 2.5  # on the twin's clock: 2 sweeps of 0.5 s and readings
