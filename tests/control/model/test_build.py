"""The one-ring model (Supplementary 4): gamma, gradient range, JSON round trip; the readings procedure."""

import numpy as np
import pytest

import catalogue
from chil.control import OneRingModel
from chil.control.model.build import build_model
from chil.twin import make_twin, paper_4x4
from independent_chip import make_independent


@pytest.mark.parametrize("procedure", ["readings", "paper"])
def test_one_ring_model_recovers_gamma_within_2_percent(procedure):
    for seed in (1, 2, 3):
        chip = catalogue.make("paper", seed=seed)
        model = build_model(chip, procedure=procedure)
        truth = chip.bank.gamma_nm_per_mA2[model.ring]
        assert model.gamma_nm_per_mA2 == pytest.approx(truth, rel=0.02)
        assert 0.005 < model.g_min_per_mA2 < 0.05 and 0.1 < model.g_max_per_mA2 < 0.4  # paper: [0.02, 0.22]


def test_readings_procedure_costs_one_cold_sweep_and_agrees_with_the_papers():
    paper = build_model(make_twin(paper_4x4(), seed=4), procedure="paper")
    chip = make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=4)  # every row in one sweep
    fast = build_model(chip)
    assert chip.counters.spectra == 1 and chip.counters.readings <= 30
    assert fast.ring == paper.ring
    assert fast.gamma_nm_per_mA2 == pytest.approx(paper.gamma_nm_per_mA2, rel=0.005)
    assert fast.g_max_per_mA2 == pytest.approx(paper.g_max_per_mA2, rel=0.1)
    assert fast.g_min_per_mA2 == pytest.approx(paper.g_min_per_mA2, rel=0.2)
    assert np.min(fast.data["tuning_w"]) < 0.02  # a reading at the fitted bottom of the dip


def test_readings_procedure_on_an_independent_chip_model():
    chip = make_independent(4, 4, seed=1)
    model = build_model(chip)
    linear = chip.fab.gamma[model.ring]
    # the heater's shift grows slightly faster than P: the secant to the laser lies a few per cent above
    assert linear < model.gamma_nm_per_mA2 < 1.08 * linear
    assert chip.counters.spectra == 1


def test_unknown_procedure_is_refused():
    with pytest.raises(ValueError, match="unknown model procedure 'fast'; allowed: readings, paper"):
        build_model(catalogue.make("paper"), procedure="fast")


def test_model_json_round_trip(tmp_path):
    model = build_model(catalogue.make("paper"))
    path = tmp_path / "model.json"
    model.save(path)
    again = OneRingModel.load(path)
    assert again == model
    np.testing.assert_allclose(again.data["channel_wavelengths_nm"], model.data["channel_wavelengths_nm"])
    path.write_text('{"schema": "chil.one-ring-model/1", "gamma_nm_per_mA2": 0.02}')
    with pytest.raises(ValueError, match="missing field.*g_min_per_mA2"):
        OneRingModel.load(path)


def test_linewidth_in_p_follows_the_steepest_slope(paper_prepared):
    m = paper_prepared.model
    assert 5.0 < m.linewidth_mA2 < 10.0  # FWHM 0.15 nm / gamma 0.0245 nm/mA^2 ~ 6.3 mA^2
    assert m.linewidth_mA2 == pytest.approx(2 * 0.6495 / m.g_max_per_mA2, rel=1e-4)
