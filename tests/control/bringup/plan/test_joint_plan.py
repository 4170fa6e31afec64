"""The channel plan's joint check: two targets of one row that exclude each other at the spacing rules' channels
are found out, and the plan moves the channels where the identified rings then miss fewer of them."""

import numpy as np
import pytest

from chil import prepare
from chil.control.bringup.plan.arrange import RingModel
from chil.control.bringup.plan.joint_plan import JOINT_MAX_COLS, joint_check
from chil.control.bringup.plan.make_plan import check_jointly, make_plan
from chil.control.bringup.plan.reach import AiryRings, FractionHeater
from chil.experiments.sweeps import chip_params, task_trials
from chil.metrics import bit_precision
from chil.twin import make_twin


def _row(spacing_nm: float) -> tuple[RingModel, np.ndarray]:
    """Two rings of one row, each 0.3 nm blue of its channel when cold, channels ``spacing_nm`` apart."""
    lam = np.array([1550.0, 1550.0 + spacing_nm])
    rings = AiryRings.lorentzian(lambda0_nm=(lam - 0.3)[None], fsr_nm=20.0, depth=0.99, fwhm_nm=0.15)
    heater = FractionHeater(shift_per_mA2_nm=np.full((1, 2), 0.025), crosstalk=0.0, p_max_mA2=100.0)
    model = RingModel(rings, heater, np.full((1, 2), 1e3), 1e4, (1500.0, 1600.0), np.zeros((1, 2)))
    return model, lam


def test_a_neighbour_dip_on_the_channel_at_the_top_target_is_a_joint_miss():
    close, lam = _row(0.45)
    check = joint_check(close, lam, (0.05, 0.9))
    # the red ring at the top of the range sits ~0.3 nm blue of its channel: on the blue ring's channel
    assert check.configurations == 4 and check.pairs > 0 and not check.ring_ok[0, 0]
    apart, lam = _row(1.5)
    assert joint_check(apart, lam, (0.05, 0.9)).pairs == 0


def _sweep_chip(seed: int, sigma_nm: float = 0.5):
    task = dict(name="fab_resonance_sigma_nm", value=sigma_nm, seed=seed, rows=4, cols=4, trials=8, fixed={})
    return task, make_twin(chip_params(task), seed=seed)


@pytest.fixture(scope="module")
def moved():
    """Chip 15 of the 4 x 4 yield sweep at 0.5 nm: the spacing rules rule a ring out (2.6 true bits)."""
    task, chip = _sweep_chip(15)
    session = prepare(chip)
    return task, chip, session


def test_the_plan_moves_channels_where_two_targets_of_a_row_exclude_each_other(moved):
    task, chip, session = moved
    plan = session.plan
    assert plan is not None and plan.options.get("joint_search") is True
    assert any("joint search" in n for n in plan.notes)
    rules = make_plan(chip, session.model, ring_map=plan.ring_map, joint_max_cols=0)  # the spacing rules alone
    assert "joint_search" not in rules.options
    before, after = check_jointly(chip, session.model, rules), check_jointly(chip, session.model, plan)
    assert after.pairs < before.pairs and plan.options["joint_pairs_failing"] < before.pairs
    assert not rules.feasible  # the spacing rules ruled a ring out
    assert np.all(np.diff(plan.wavelengths_nm) > 0) and plan.feasible
    trial, targets, p0 = task_trials(task, chip, session.init)
    res = session.on(trial).program(targets, p0_mA2=p0, target_bits=9.0)
    assert bit_precision(trial.true_weights(res.p_mA2), targets, axis=None) >= 9.0


def test_the_spacing_rules_channels_are_kept_where_the_rings_reach_every_corner():
    _, chip = _sweep_chip(0, sigma_nm=0.3)
    session = prepare(chip, bringup="auto")
    assert "joint_search" not in session.plan.options and "joint_pairs_failing" not in session.plan.options


def test_wider_rows_keep_the_spacing_rules():
    assert JOINT_MAX_COLS == 4
    _, chip = _sweep_chip(1)
    model = prepare(chip, bringup="none").model
    rmap = prepare(chip, bringup="auto").plan.ring_map
    plan = make_plan(chip, model, ring_map=rmap, joint_max_cols=3)  # a 4-ring row is wider than 3
    assert "joint_pairs_failing" not in plan.options
