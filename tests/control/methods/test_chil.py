"""The paper's ChiL rule (eqs. 1-2, Supplementary 7) as a programming method."""

import numpy as np
import pytest

import catalogue
from chil.control import OneRingModel, program
from chil.control.method import Problem
from chil.control.methods.chil import Chil
from chil.control.model.build import build_model
from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.targets import random_targets


def test_chil_reaches_9_bits_on_the_paper_chip(paper_prepared):
    targets = random_targets(np.random.default_rng(3), (12, 4, 4))
    res, chip = run_trials(paper_prepared, targets, method="chil", seed=3, max_iterations=50)
    assert res.method == "chil" and res.bits >= 9.0 and true_bits(chip, res) >= 9.0
    assert np.median(res.iterations_to(9.0)) <= 20
    assert res.reached


def test_chil_on_a_generated_8x8_bank_from_cold():
    prep = catalogue.prepared("gen-8x8")
    targets = random_targets(np.random.default_rng(4), (4, 8, 8))
    res, _ = run_trials(prep, targets, method="chil", seed=4, max_iterations=50)
    assert res.bits >= 9.0


def test_one_step_is_the_papers_newton_step():
    """Eq. 2 with the clamped secant of eq. 1, element-wise, from two told iterates."""
    model = OneRingModel.paper()
    limits = catalogue.make("paper").limits
    target = np.full((4, 4), 0.5)
    opt, problem = Chil(max_step_mA2=None), Problem(target=target, model=model, limits=limits)
    s = opt.init(problem, np.full((4, 4), 10.0))
    s = opt.tell(problem, s, np.full((4, 4), 10.0), np.full((4, 4), 0.30))
    np.testing.assert_allclose(s.p_mA2, 10.0 - 0.5 * (0.30 - 0.5) / -model.g_max_per_mA2)
    p1 = s.p_mA2.copy()
    s = opt.tell(problem, s, p1, np.full((4, 4), 0.305))  # secant 0.005 / (p1 - 10) ~ -0.011 is below G_min: clamped
    g = -model.g_min_per_mA2
    np.testing.assert_allclose(s.grad, g)
    np.testing.assert_allclose(s.p_mA2, np.clip(p1 - 0.5 * (0.305 - 0.5) / g, 0, 100))


def test_right_branch_switch_when_the_target_is_out_of_reach_on_the_left():
    """Supplementary 7: warm chip, target above the zero-current weight -> jump to P_switch."""
    from chil.twin import ConstantTemperature, TwinChip

    cold = catalogue.make("paper-quiet")
    model = build_model(cold)
    bank = cold.bank.sub_bank(1, 1)
    detuning = bank.channel_nm[0] - bank.lambda0_nm[0, 0]
    warm_K = (detuning - 0.04) / bank.dlambda_dT_nm_per_K[0, 0]  # resonance 0.04 nm blue of the laser at P = 0
    chip = TwinChip(bank, np.random.default_rng(0), ambient=ConstantTemperature(warm_K))
    w0 = chip.true_weights(np.zeros((1, 1)))[0, 0]
    target = np.array([[0.8]])
    assert w0 < 0.5  # out of reach on the left branch
    res = program(chip, target, model, method="chil", p0_mA2=np.array([[2.0]]), max_iterations=60)
    p = res.history.p_mA2[:, 0, 0]
    k0 = int(np.argmax(p <= 1e-9))
    assert p[k0] == 0 and p[k0 + 1] == model.p_switch_mA2  # phase 1 ends at P = 0, phase 2 jumps
    assert res.bits > 9 and res.p_mA2[0, 0] > 0


def test_optional_step_limit_caps_every_update(paper_prepared):
    prep = paper_prepared
    chip = catalogue.make("paper")
    target = random_targets(np.random.default_rng(8), (4, 4))
    cap = prep.model.linewidth_mA2 / 4
    res = program(chip, target, prep.model, method="chil", p0_mA2=prep.init.p_mA2, max_step_mA2=cap, max_iterations=15)
    assert np.max(np.abs(np.diff(res.history.p_mA2, axis=0))) <= cap + 1e-9
    with pytest.raises(ValueError, match="max_step_mA2"):
        program(chip, target, prep.model, method="chil", max_step_mA2=-1.0)


def test_rule_options_are_checked():
    with pytest.raises(ValueError, match=r"eta must be in \(0, 1\], got 2"):
        Chil(eta=2)
    with pytest.raises(ValueError, match="max_step_mA2"):
        Chil(max_step_mA2=float("nan"))


def test_a_nan_reading_keeps_the_rings_control_and_gradient():
    limits = catalogue.make("paper").limits
    opt, problem = Chil(), Problem(target=np.full((4, 4), 0.5), model=OneRingModel.paper(), limits=limits)
    s = opt.tell(problem, opt.init(problem, np.full((4, 4), 10.0)), np.full((4, 4), 10.0), np.full((4, 4), 0.3))
    w = np.full((4, 4), 0.35)
    w[1, 2] = np.nan
    s2 = opt.tell(problem, s, s.p_mA2, w)
    assert s2.p_mA2[1, 2] == s.p_mA2[1, 2] and s2.grad[1, 2] == s.grad[1, 2]
    assert np.all(np.isfinite(s2.p_mA2))
