"""Initialisation from a cold chip (Supplementary 5): every ring on its laser."""

import numpy as np

import catalogue
from chil.control.bringup.initialise import initialise_tracked
from chil.control.model.build import build_model


def test_initialisation_aligns_every_ring_from_a_cold_chip(paper_prepared):
    chip = paper_prepared.chip
    res = chip.bank.resonance_nm(paper_prepared.init.p_mA2) - chip.bank.channel_nm
    assert np.max(np.abs(res)) < 0.02  # nm: every ring sits on its laser
    assert np.all(chip.true_weights(paper_prepared.init.p_mA2) < 0.02)
    assert paper_prepared.init.chil.method == "chil"  # the paper's alignment rule, target W = 0


def test_initialisation_works_on_a_generated_8x8_bank():
    prep = catalogue.prepared("gen-8x8")
    res = prep.chip.bank.resonance_nm(prep.init.p_mA2) - prep.chip.bank.channel_nm
    assert np.max(np.abs(res)) < 0.03


def test_tracked_initialisation_aligns_a_generated_bank():
    chip = catalogue.make("gen-8x8")
    model = build_model(chip)
    init = initialise_tracked(chip, model)
    assert init.chil.history.rmse[-1] < 0.01  # every ring on its laser: W ~ 0
    assert init.p_mA2.shape == (8, 8) and np.all(init.p_mA2 >= 0)
    assert init.counters.spectra == 8 * (1 + 4 + 1)  # cold, 4 tracked rounds, aligned
