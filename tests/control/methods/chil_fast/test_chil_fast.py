"""chil-fast, the default method (control/methods/chil_fast/): line-shape steps on a crosstalk Jacobian learned from the
readings, side by side with today's line-shape method and the paper's rule, on the twin and on a chip model
written independently of it (tests/independent_chip.py)."""

import numpy as np
import pytest

import catalogue
from chil.control import DEFAULT_METHOD, StartHint, program
from chil.control.bringup.initialise import initialise
from chil.control.driver import drive
from chil.control.method import Problem
from chil.control.methods.chil_fast.chil_fast import ChilFast
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel
from chil.control.stop import StopRule
from chil.experiments.pipeline import run_trials, trial_chip, true_bits
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from independent_chip import make_independent


def test_default_method_is_the_coupled_controller():
    assert DEFAULT_METHOD == "chil-fast" and ChilFast.name == "chil-fast"


def test_three_iterations_to_9_bits_on_the_paper_chip_fewer_than_today(paper_prepared):
    targets = random_targets(np.random.default_rng(3), (12, 4, 4))
    runs = {
        m: run_trials(paper_prepared, targets, method=m, seed=5, target_bits=9.0)
        for m in ("chil", "chil-lineshape", "chil-fast")
    }
    it = {m: np.median(r.iterations_to(9.0)) for m, (r, _) in runs.items()}
    fast, chip = runs["chil-fast"]
    assert np.all(fast.iterations_to(9.0) >= 0) and it["chil-fast"] <= 3 < it["chil-lineshape"] < it["chil"]
    assert set(fast.trial_stop_reason) == {fast.stop_reason} and fast.stop_reason.name == "TARGET_REACHED"
    assert true_bits(chip, fast) >= 9.0
    assert fast.counters.readings < runs["chil-lineshape"][0].counters.readings


def test_run_to_the_noise_floor_gives_more_than_10_true_bits(paper_prepared):
    targets = random_targets(np.random.default_rng(4), (8, 4, 4))
    res, chip = run_trials(paper_prepared, targets, method="chil-fast", seed=6)
    assert true_bits(chip, res) >= 10.0 and res.reached


def test_three_iterations_on_an_independent_chip_model():
    chip = make_independent(4, 4, seed=2)
    model = build_model(chip)
    init = initialise(chip, model)
    targets = random_targets(np.random.default_rng([2, 2]), (6, 4, 4))
    trial = chip.for_trials(6, seed=3)
    res = program(trial, targets, model, p0_mA2=np.broadcast_to(init.p_mA2, targets.shape), target_bits=9.0)
    assert res.method == "chil-fast" and np.median(res.iterations_to(9.0)) <= 3
    assert bit_precision(trial.true_weights(res.p_mA2), targets, axis=None) >= 9.0


def test_the_crosstalk_it_learns_is_the_chips():
    prep = catalogue.prepared("gen-8x8")
    targets = random_targets(np.random.default_rng(7), (2, 8, 8))
    chip = trial_chip(prep, 2, seed=8)
    problem = Problem(target=targets, model=prep.model, limits=chip.limits, channels_nm=chip.channel_wavelengths_nm)
    states = []
    drive(
        chip,
        ChilFast(),
        problem,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        stop_rule=StopRule(max_iterations=3, patience=5),
        callback=lambda rs: states.append(rs.method_state),
    )
    learned = states[-1].fit.coupling
    assert np.all(learned.coef >= 0) and not learned.coarse
    dp = np.random.default_rng(9).uniform(-6, 0, (8, 8))  # a first-step-like move of every heater
    heat = (bank_matrix(chip) @ dp.ravel()).reshape(8, 8) - dp  # the twin's crosstalk (the test may look)
    assert np.sqrt(np.mean((learned.apply(dp)[0] - heat) ** 2)) < 0.25 * np.sqrt(np.mean(heat**2))


def bank_matrix(chip):
    return chip.bank.crosstalk.matrix


def test_without_crosstalk_learning_it_needs_more_iterations_on_a_large_die():
    prep = catalogue.prepared("gen-8x8")
    targets = random_targets(np.random.default_rng(10), (6, 8, 8))
    learned, _ = run_trials(prep, targets, method="chil-fast", seed=11, target_bits=9.0)
    alone, _ = run_trials(prep, targets, method="chil-fast", seed=11, target_bits=9.0, coupling="none")
    assert np.median(learned.iterations_to(9.0)) < np.median(alone.iterations_to(9.0))


def test_a_branch_hint_starts_rings_on_the_right_branch():
    from chil.chip import ChipLimits

    limits = ChipLimits(np.full((1, 2), 100.0), np.full((1, 2), 380.0), 1000.0)
    problem = Problem(target=np.full((1, 2), 0.5), model=OneRingModel.paper(), limits=limits)
    s = ChilFast().init(problem, np.full((1, 2), 10.0), hint=StartHint(slope_sign=np.array([[1.0, -1.0]])))
    assert s.rings.branch.tolist() == [[-1.0, 1.0]] and s.rings.aim.tolist() == [[-1.0, 1.0]] and s.branch_known


def test_bad_options_are_refused():
    for kw, match in (
        ({"eta": 0}, "eta"),
        ({"floor_average": 0}, "floor_average"),
        ({"coupling": "dense"}, "coupling"),
        ({"gain_forget": 2}, "gain_forget"),
    ):
        with pytest.raises(ValueError, match=match):
            ChilFast(**kw)
    with pytest.raises(TypeError):  # hyperparameters only, by name: the problem goes to init
        ChilFast(OneRingModel.paper())  # type: ignore[misc]
    from chil.chip import ChipLimits

    limits = ChipLimits(np.full((2, 2), 100.0), np.full((2, 2), 380.0), 1000.0)
    bad = Problem(target=np.zeros((2, 2)), model=OneRingModel.paper(), limits=limits, channels_nm=[1550.0])
    with pytest.raises(ValueError, match="one wavelength"):
        ChilFast().init(bad, np.zeros((2, 2)))
