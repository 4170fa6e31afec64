"""The physics limit of the yield sweeps: channels certified under the twin's full physics with the true rings."""

import dataclasses

import numpy as np

import catalogue
from chil.control.bringup.plan.reach import MatrixHeater
from chil.experiments.physics_limit import TrueChip, certify, physics_limit, true_chip


def test_a_spread_chip_has_channels_that_the_twin_itself_confirms():
    chip = catalogue.make("paper-spread")
    truth = true_chip(chip)
    res = physics_limit(truth, (0.05, 0.90))
    assert res.feasible and res.upper and res.candidates > 0
    lam = res.channels_nm
    lo, hi = truth.model.laser_range_nm
    assert np.all(np.diff(lam) > 0) and lo <= lam[0] and lam[-1] <= hi
    assert certify(truth, lam, (0.05, 0.90))  # every configuration's solved controls give the targets on the twin
    assert not certify(truth, chip.channel_wavelengths_nm - 3.0, (0.05, 0.90))  # far blue of every ring: no


def test_heaters_too_weak_for_any_channel_make_the_upper_bound_fail():
    chip = catalogue.make("paper-spread")
    truth = true_chip(chip)
    b = chip.bank
    weak = MatrixHeater(gamma_nm_per_mA2=b.gamma_nm_per_mA2, matrix=b.crosstalk.matrix, p_max_mA2=0.5)
    model = dataclasses.replace(truth.model, heater=weak, crosstalk_bound_nm=np.zeros(b.lambda0_nm.shape))
    res = physics_limit(TrueChip(model=model, weights=truth.weights), (0.05, 0.90))
    assert not res.feasible and not res.upper and res.channels_nm is None
