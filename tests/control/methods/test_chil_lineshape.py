"""chil-lineshape (chil_lineshape.py): line-shape steps, learned per-ring slope, branch switch, growing averaging.

The behaviours every line-shape method must have (branch switch, rings past their lasers, temperature) run
on the default method (chil-fast, control/methods/chil_fast/chil_fast.py) too.
"""

import dataclasses

import numpy as np
import pytest

from chil.control import program
from chil.control.method import Problem
from chil.control.methods.chil_lineshape import ChilLineshape
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.targets import random_targets

METHOD = "chil-lineshape"
BOTH = pytest.mark.parametrize("method", ["chil-lineshape", "chil-fast"])


def test_line_shape_of_paper_model_matches_q():
    shape = LineShape.from_model(OneRingModel.paper())
    assert shape.depth == 1.0  # no tuning curve in the paper model: full-depth dip assumed
    assert 0.1 < shape.fwhm_nm < 0.2  # Q ~ 10 000 at 1543 nm: FWHM ~ 0.15 nm


def test_detuning_is_monotonic_in_weight_and_inverts_the_dip():
    shape = LineShape.from_model(OneRingModel.paper())
    w = np.linspace(0.01, 0.95, 50)
    d = shape.detuning_nm(w)
    assert np.all(np.diff(d) > 0)
    np.testing.assert_allclose(shape.weight(d), w, atol=1e-9)
    np.testing.assert_allclose(shape.weight(-d), w, atol=1e-9)  # same weight on the other branch


def test_fast_beats_paper_chil_iterations(paper_prepared):
    targets = random_targets(np.random.default_rng(3), (12, 4, 4))
    ref, _ = run_trials(paper_prepared, targets, method="chil", seed=5, target_bits=9.0)
    res, _ = run_trials(paper_prepared, targets, method=METHOD, seed=5, target_bits=9.0)
    it_ref = np.median(ref.iterations_to(9.0))
    it = res.iterations_to(9.0)
    assert np.all(it >= 0)
    assert np.median(it) <= 5 < it_ref
    assert res.method == METHOD and res.reached


def test_fast_with_averaging_reaches_10_true_bits(paper_prepared):
    targets = random_targets(np.random.default_rng(4), (12, 4, 4))
    res, chip = run_trials(paper_prepared, targets, method=METHOD, seed=6)
    assert true_bits(chip, res) >= 10.0
    assert res.counters.lab_time_s > res.counters.readings * chip.params.integration_time_s  # averaging was used


def test_fast_rejects_bad_options():
    with pytest.raises(ValueError, match="eta"):
        ChilLineshape(eta=0)
    with pytest.raises(ValueError, match="floor_average"):
        ChilLineshape(floor_average=0)


@BOTH
def test_fast_recovers_rings_pushed_across_resonance_by_temperature(paper_prepared, method):
    from chil.twin.ambient import ConstantTemperature

    targets = random_targets(np.random.default_rng(8), (8, 4, 4))
    res, _ = run_trials(
        paper_prepared, targets, method=method, seed=9, ambient=ConstantTemperature(0.5), target_bits=9.0
    )  # calibrated at 0 K: rings now red of their lasers
    assert res.bits >= 9.0


def _near_laser_bank(ambient=None):
    """2 x 2 generated bank, no fabrication spread, cold resonances 0.12 nm blue of their lasers."""
    from chil.twin import generated_bank, make_twin

    params = generated_bank(rows=2, cols=2, design_detuning_nm=-0.12, fab_resonance_sigma_nm=0.0)
    return make_twin(params, seed=0, ambient=ambient)


@BOTH
def test_fast_switches_a_ring_too_close_to_its_laser_to_the_right_branch(method):
    # at P = 0 ring (0, 0) gives w ~ 0.71: its target 0.9 needs more blue detuning than P >= 0 allows
    chip = _near_laser_bank()
    target = np.array([[0.9, 0.5], [0.5, 0.5]])
    res = program(chip, target, OneRingModel.paper(), method=method, p0_mA2=np.zeros((2, 2)), target_bits=9.0)
    resonance_red_of_laser = chip.bank.resonance_nm(res.p_mA2) > chip.bank.channel_nm
    assert resonance_red_of_laser[0, 0] and not resonance_red_of_laser.ravel()[1:].any()
    assert res.reached and abs(res.weights[0, 0] - 0.9) < 0.005


@BOTH
def test_fast_converges_rings_pushed_past_their_lasers_at_zero_power(method):
    from chil.twin.ambient import ConstantTemperature

    # 2 K warmer: every resonance sits ~0.04 nm red of its laser at P = 0 (right branch, w ~ 0.2)
    chip = _near_laser_bank(ConstantTemperature(2.0))
    assert np.all(chip.bank.resonance_nm(np.zeros((2, 2)), 2.0) > chip.bank.channel_nm)
    target = np.array([[0.9, 0.5], [0.5, 0.5]])
    res = program(chip, target, OneRingModel.paper(), method=method, p0_mA2=np.zeros((2, 2)), target_bits=9.0)
    assert res.reached and res.bits >= 9.0
    assert np.all(res.p_mA2 > 0.5)  # every ring was driven up its right branch


def test_right_branch_switch_only_for_rings_held_at_zero_below_target():
    shape, target = LineShape.from_model(OneRingModel.paper()), np.full((1, 3), 0.8)
    d_target = shape.detuning_nm(target)
    d = shape.detuning_nm(np.array([[0.6, 0.6, 0.95]]))  # below, below, above target
    aim, wanted = ChilLineshape._right_branch_switch(
        shape, target, np.array([[0.0, 5.0, 0.0]]), d, d_target, np.ones((1, 3))
    )
    assert aim.tolist() == [[-1.0, 1.0, 1.0]]  # only the ring at P = 0 that needs P < 0 switches
    assert wanted[0, 0] == pytest.approx(-d_target[0, 0]) and wanted[0, 1] == pytest.approx(d_target[0, 1])


def test_small_own_steps_do_not_flip_a_branch():
    from chil.chip import ChipLimits

    # both rings' detuning fell by 0.02 nm while P fell (wrong sign for the left branch), but ring 0's
    # own step (0.1 mA^2 = 0.0025 nm) is below flip_min_nm: the neighbours' heat may have done it
    limits = ChipLimits(np.full((1, 2), 100.0), np.full((1, 2), 380.0), 1000.0)
    opt, model = ChilLineshape(), OneRingModel.paper()
    state = opt.init(Problem(target=np.full((1, 2), 0.5), model=model, limits=limits), np.full((1, 2), 10.0))
    state = dataclasses.replace(state, p_prev=np.array([[10.1, 11.0]]), d_prev=np.array([[0.05, 0.05]]))
    branch, d, _ = opt._secant(model, state, state.p_mA2, np.array([[0.03, 0.03]]), np.ones((1, 2), bool))
    assert branch.tolist() == [[1.0, -1.0]] and d.tolist() == [[0.03, -0.03]]


def test_a_branch_hint_starts_rings_on_the_right_branch():
    from chil.chip import ChipLimits
    from chil.control import StartHint

    limits = ChipLimits(np.full((1, 2), 100.0), np.full((1, 2), 380.0), 1000.0)
    problem = Problem(target=np.full((1, 2), 0.5), model=OneRingModel.paper(), limits=limits)
    s = ChilLineshape().init(problem, np.full((1, 2), 10.0), hint=StartHint(slope_sign=np.array([[1.0, -1.0]])))
    assert s.branch.tolist() == [[-1.0, 1.0]] and s.aim.tolist() == [[-1.0, 1.0]]
