"""A ring's tuning curve from readings (control/model/tuning_curve.py): Lorentzian in P, search, refusals."""

import numpy as np
import pytest

import catalogue
from chil.control.model.tuning_curve import fit_lorentzian_in_p, lorentzian_in_p, tuning_curve


def test_lorentzian_fit_recovers_its_parameters(rng):
    truth = {"p_res_mA2": 31.0, "fwhm_mA2": 6.0, "depth": 0.97, "baseline": 0.985}
    p = np.concatenate([[0.0, 4.0, 16.0], np.linspace(22, 40, 13)])
    w = lorentzian_in_p(p, **truth) + 2e-4 * rng.standard_normal(p.size)
    fit = fit_lorentzian_in_p(p, w, guess={"p_res_mA2": 28.0, "fwhm_mA2": 9.0, "depth": 0.8, "baseline": 1.0})
    for k, v in truth.items():
        assert fit[k] == pytest.approx(v, rel=0.01)


def test_tuning_curve_finds_where_the_resonance_meets_the_laser():
    chip = catalogue.make("paper-quiet")
    ring = (0, 3)
    lam0 = chip.bank.resonance_nm(np.zeros((4, 4)))[ring]
    laser = chip.channel_wavelengths_nm[3]
    curve = tuning_curve(chip, ring, detuning0_nm=laser - lam0, fwhm_nm=0.15)
    assert curve["gamma_nm_per_mA2"] == pytest.approx(chip.bank.gamma_nm_per_mA2[ring], rel=1e-3)
    assert np.all(chip.controls() == 0)  # every heater back off
    assert len(curve["tuning_w"]) <= 30


def test_a_ring_past_its_laser_is_refused():
    chip = catalogue.make("paper-quiet")
    with pytest.raises(RuntimeError, match="not blue of its laser"):
        tuning_curve(chip, (0, 0), detuning0_nm=-0.1, fwhm_nm=0.15)
