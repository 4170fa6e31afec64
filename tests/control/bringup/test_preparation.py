"""The preparation of a cold chip (control/bringup/preparation.py): fewer spectra, the same precision, on the twin
and on the independent chip model."""

import numpy as np
import pytest

import catalogue
from chil import prepare
from chil.control import program
from chil.control.bringup.initialise import initialise
from chil.control.bringup.preparation import uses_tracked_initialisation
from chil.control.model.build import build_model
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision


def _program(chip, model, init, seed=1):
    target = random_targets(np.random.default_rng(seed), (chip.rows, chip.cols))
    res = program(chip, target, model, p0_mA2=init.p_mA2)
    return res, float(bit_precision(chip.true_weights(res.p_mA2), target, axis=None))


def test_fast_preparation_takes_two_spectra_per_row_and_reaches_the_same_precision():
    fast_chip, paper_chip = catalogue.make("paper"), catalogue.make("paper")
    fast, paper = prepare(fast_chip, preparation="fast"), prepare(paper_chip, preparation="paper")
    model_f, init_f, model_p, init_p = fast.model, fast.init, paper.model, paper.init
    # one cold sweep serves the model and the initialisation, one spectral correction, then readings
    assert fast_chip.counters.spectra == 2 * fast_chip.rows
    assert paper_chip.counters.spectra >= 4 * paper_chip.rows
    assert fast_chip.counters.lab_time_s < 0.6 * paper_chip.counters.lab_time_s
    assert init_f.spectra_aligned.size == 0 and init_p.spectra_aligned.shape[0] == paper_chip.rows
    res_f, true_f = _program(fast_chip, model_f, init_f)
    res_p, true_p = _program(paper_chip, model_p, init_p)
    assert res_f.reached and res_p.reached and true_f >= 9.0 and true_p >= 9.0


def test_the_reading_check_falls_back_to_spectra_when_the_rings_are_far_from_their_lasers():
    """On a generated 8 x 8 bank the heaters' common-mode crosstalk leaves every ring far from its
    laser after the cold estimate: the check reads that and the spectral rounds run."""
    chip = catalogue.make("gen-8x8")
    model = build_model(chip)
    before = chip.counters.spectra
    initialise(chip, model, check_by_reading=True, record_aligned=False)
    assert chip.counters.spectra - before > chip.rows  # cold spectra and at least one spectral round
    assert not uses_tracked_initialisation(chip)  # 64 rings: the fast preparation uses this initialisation


def test_fast_preparation_tracks_the_initialisation_of_large_banks():
    from chil.twin import generated_bank, make_twin

    assert uses_tracked_initialisation(make_twin(generated_bank(rows=16, cols=8), seed=0))


def test_fast_preparation_on_the_independent_model():
    chip = catalogue.make_independent("indep")
    session = prepare(chip)
    res, true_bits = _program(chip, session.model, session.init)
    assert res.reached and true_bits >= 9.0


def test_unknown_preparation_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown preparation 'quick'; allowed: fast, paper"):
        prepare(catalogue.make("paper"), preparation="quick")
