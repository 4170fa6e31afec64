"""The default preparation decides whether a chip needs a bring-up (issue 23): the failures a new user met on
chips the project had not seen -- a crash out of the default call, a false hardware fault, a one-ring model
fitted to its neighbour's dip, rings mis-identified without a word -- reproduced with ``bringup="none"`` and
handled by the default, on the twin and on the independent chip model."""

import dataclasses

import numpy as np
import pytest

import catalogue
from chil import prepare
from chil.experiments.compare import compare_params
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.twin import make_twin, paper_4x4
from chil.twin.faults import OpenHeater
from chil.twin.twin_chip import TwinChip
from independent_chip import make_independent


def _true_bits(chip, session, seed=3):
    target = random_targets(np.random.default_rng(seed), (chip.rows, chip.cols))
    res = session.program(target)
    return res, float(bit_precision(chip.true_weights(res.p_mA2), target, axis=None))


def _misplaced(plan, chip) -> int:
    fsr = chip.bank.fsr_nm
    err = (plan.ring_map.lambda0_nm - chip.bank.lambda0_nm + fsr / 2) % fsr - fsr / 2
    return int(np.sum(~(np.abs(err) < 0.05)))


def _edited(edit, seed=1):
    """The paper chip (seed 1) with its cold resonances edited by ``edit(lam, chip)``."""
    base = make_twin(paper_4x4(), seed=seed)
    lam = base.bank.lambda0_nm.copy()
    edit(lam, base)
    return TwinChip(dataclasses.replace(base.bank, lambda0_nm=lam), np.random.default_rng(7))


def test_an_easy_chip_is_prepared_exactly_as_without_the_check():
    """The decision costs no measurement: where the cold spectra and the initialisation show nothing wrong the
    default preparation is the fast one, spectrum for spectrum."""
    checked, plain = catalogue.make("paper"), catalogue.make("paper")
    a, b = prepare(checked), prepare(plain, bringup="none")
    assert a.preparation == "check: fast" and b.preparation == "fast" and a.plan is None
    assert checked.counters.spectra == plain.counters.spectra == 2 * checked.rows
    np.testing.assert_array_equal(a.init.p_mA2, b.init.p_mA2)
    assert not [f for f in a.findings if f.problem]


@pytest.mark.parametrize(
    "make",
    [
        lambda: make_twin(compare_params(4, 4).with_overrides(fab_resonance_sigma_nm=0.6), seed=7),
        lambda: make_independent(4, 4, seed=8, sigma_nm=0.5, tunable=True),
    ],
    ids=["twin-0.6nm", "independent-0.5nm"],
)
def test_a_ring_that_never_reaches_its_laser_does_not_escape_prepare(make):
    """Issue 23, "Why" 1: the model ring's resonance did not reach its laser up to P = 100 mA^2 and the RuntimeError
    escaped the README's default call. Now the default brings the chip up, and ``bringup="none"`` (the paper's
    procedure) prepares what it can and says what to do next, in the session and in the result."""
    from chil.control.model.build import build_model

    with pytest.raises(RuntimeError, match="did not reach its laser"):
        build_model(make())  # the failure, reproduced
    plain = prepare(make(), bringup="none")
    assert any("did not reach its laser" in f.cause and "--plan" in f.advice for f in plain.findings if f.problem)
    res, _ = _true_bits(plain.chip, plain)
    assert "did not reach its laser" in res.message and "--plan" in res.message
    checked = prepare(make())
    assert checked.preparation == "check: bring-up auto" and checked.plan is not None
    assert any(f.step == "model" for f in checked.findings)


def test_a_ring_on_the_wrong_dip_is_not_a_hardware_fault():
    """Issue 23, "Why" 2: without a plan, rings assigned to the wrong dips do not respond at their lasers and the run
    ended FAULT (exit 4) on a chip with no broken heater. The default identifies them instead."""
    make = lambda: make_independent(4, 4, seed=5, sigma_nm=0.8, tunable=True)  # noqa: E731
    plain = prepare(make(), bringup="none")
    res, _ = _true_bits(plain.chip, plain, seed=5)
    assert res.outcome.name == "FAULT"  # the failure, reproduced (the paper's procedure keeps it)
    assert any(f.problem and "--plan" in f.advice for f in plain.findings)
    checked = prepare(make())
    res, _ = _true_bits(checked.chip, checked, seed=5)
    assert checked.plan is not None and res.outcome.name != "FAULT"


def test_an_open_heater_stays_a_hardware_fault():
    """A heater that moves no dip anywhere in the scan is hardware evidence: the check says so, does not bring the
    chip up for it, and the run ends FAULT."""
    chip = catalogue.make("paper")
    chip.faults.append(OpenHeater([(1, 2)], shape=(chip.rows, chip.cols)))
    session = prepare(chip)
    assert session.plan is None and session.preparation == "check: fast"
    dead = [f for f in session.findings if "moved no dip" in f.cause]
    assert dead and dead[0].rings == ((1, 2),) and dead[0].problem
    res, _ = _true_bits(chip, session)
    assert res.outcome.name == "FAULT" and "(1, 2)" in res.message


def test_a_dead_heater_is_told_from_the_crosstalk_of_the_other_rows():
    """On a 16 x 16 die, one ring of every row heated at once moves every dip of every row a little (crosstalk);
    a heater gives hardware evidence only where no dip moved beyond that common shift."""
    from chil.control.bringup.heater_check import heaters_move_dips
    from chil.control.bringup.initialise import _grid
    from chil.twin import preset

    chip = make_twin(preset("gen-16x16"), seed=0)
    chip.faults.append(OpenHeater([(3, 0)], shape=(16, 16)))
    moved = heaters_move_dips(chip, [(i, 0) for i in range(16)], grid=_grid(chip))
    assert [r for r, ok in moved.items() if not ok] == [(3, 0)]
    assert chip.counters.spectra == 2 * chip.rows  # a reference and one sweep for one ring of every row


@pytest.mark.slow
def test_a_model_ring_fitted_to_its_neighbours_dip_does_not_mislead_the_identification():
    """Issue 23, "Why" 4: the default ring's resonance sits far from its laser and its model was taken on another
    ring's dip (gamma 0.0006 against 0.0247 nm/mA^2). Driven by it the identification misplaced most rings; sized
    from the die (one sweep, every heater on), it places them, and the model is made again on a confirmed ring."""
    from chil.control.bringup.identify.identify import identify
    from chil.control.model.build import build_model

    make = lambda: make_twin(compare_params(4, 4).with_overrides(fab_resonance_sigma_nm=0.8), seed=23)  # noqa: E731
    chip = make()
    wrong = build_model(chip)
    assert wrong.gamma_nm_per_mA2 < 0.1 * float(np.median(chip.bank.gamma_nm_per_mA2))
    rmap = identify(chip, wrong)
    assert rmap.shift_per_mA2_nm < 0.5 * float(np.median(chip.bank.gamma_nm_per_mA2))  # the failure, reproduced
    chip = make()
    session = prepare(chip)
    assert any("probes sized from the die" in f.cause for f in session.findings)
    assert _misplaced(session.plan, chip) <= 1
    shift = session.plan.ring_map.shift_per_mA2_nm
    assert abs(shift / float(np.median(chip.bank.gamma_nm_per_mA2)) - 1) < 0.1
    assert abs(session.model.gamma_nm_per_mA2 / float(np.median(chip.bank.gamma_nm_per_mA2)) - 1) < 0.1


def _swap(lam, chip):  # rings (1, 1) and (1, 2) in each other's place: the cold spectra look as designed
    lam[1, [1, 2]] = lam[1, [2, 1]]


def _beyond(lam, chip):  # ring (2, 3) past the scan's red edge: three dips for four rings, one shared by two heaters
    lam[2, 3] = chip.channel_wavelengths_nm[3] + 1.0


@pytest.mark.slow
@pytest.mark.parametrize("edit,rings", [(_swap, [(1, 1), (1, 2)]), (_beyond, [(2, 2), (2, 3)])], ids=["swap", "shared"])
def test_rings_misidentified_by_the_order_assignment_are_identified_or_named(edit, rings):
    """Issue 23, "Why" 8: a swapped pair and two heaters given one dip went unnoticed by the default path. The
    paper's procedure now names them; the default identifies every ring and programs the chip."""
    plain = prepare(_edited(edit), bringup="none")
    _, bits = _true_bits(plain.chip, plain)
    assert bits < 6  # the failure, reproduced
    named = {r for f in plain.findings if f.problem for r in f.rings}
    assert set(rings) <= named
    chip = _edited(edit)
    checked = prepare(chip)
    assert checked.preparation == "check: bring-up auto"
    assert _misplaced(checked.plan, chip) == 0
    assert _true_bits(chip, checked)[1] >= 9


@pytest.mark.slow
def test_a_ring_the_plan_ruled_out_that_reaches_its_targets_is_reported_so():
    """Issue 23, "Why" 5 (the report's side): the plan rules out a ring of this 0.8 nm chip that then reaches its
    targets. The run is not INFEASIBLE, reaches 9 bits, and its report says the ring was ruled out and reached
    them all the same."""
    chip = make_twin(compare_params(4, 4).with_overrides(fab_resonance_sigma_nm=0.8), seed=24)
    session = prepare(chip)
    out = session.plan.unreachable_rings()
    assert out
    res, bits = _true_bits(chip, session, seed=0)
    assert res.reached and res.outcome.name != "INFEASIBLE" and bits >= 9
    assert [tuple(r) for r in res.plan["reached_anyway"]] == out and "all the same" in res.message
