"""Bring-up end to end (issue 13): identification + channel plan + initialisation, then the default method,
on the twin and on the independent chip model -- against the pipeline that assigns dips by order."""

import numpy as np

import catalogue
from independent_chip import run_pipeline


def test_twin_chip_with_half_a_nanometre_of_spread_is_brought_up_to_9_bits():
    plain = run_pipeline(catalogue.make("paper-spread"), plan=False)
    planned = run_pipeline(catalogue.make("paper-spread"), plan=True)
    assert plain["true_bits"] < 6  # rings mis-assigned, one red of its laser at the design channels
    assert planned["plan"].feasible and planned["plan"].tunable
    assert planned["true_bits"] >= 9
    assert planned["result"].options["method"] == planned["method"]


def test_the_finding_on_the_independent_model_and_its_cure():
    """Issue 13 measured that, on a model written outside the project, 0.4 nm of spread leaves the present
    pipeline near 3 true bits; here too, and identification + plan bring the same chip to 9 bits."""
    plain = run_pipeline(catalogue.make_independent("indep-spread"), plan=False)
    planned = run_pipeline(catalogue.make_independent("indep-spread"), plan=True)
    assert plain["true_bits"] < 6
    assert planned["plan"].feasible
    assert planned["true_bits"] >= 9


def test_fixed_lasers_report_the_rings_out_of_reach_before_programming():
    from chil.control.bringup.bring_up import bring_up

    up = bring_up(catalogue.make("paper-spread"), tune=False)
    plan = up.plan
    assert not plan.tunable and not plan.feasible
    bad = plan.feasibility().unreachable
    assert bad and all(r.reason for r in bad)
    np.testing.assert_array_equal(plan.wavelengths_nm, catalogue.make("paper-spread").channel_wavelengths_nm)


def test_rings_the_plan_ruled_out_do_not_hold_the_rest_of_the_bank():
    """Fixed lasers leave a ring of the spread chip red of its laser: the plan rules it out. Given a target
    below what it reaches at P = 0, it misses; the other rings are programmed as if it were not there (it is
    not in the stop rule) and the run ends INFEASIBLE, naming it, with the others' precision in
    ``bits_healthy``."""
    from chil.control import program
    from chil.control.bringup.bring_up import bring_up
    from chil.experiments.targets import random_targets

    chip = catalogue.make("paper-spread")
    up = bring_up(chip, tune=False)
    ruled_out = set(up.plan.unreachable_rings())
    assert ruled_out
    target = random_targets(np.random.default_rng(3), (chip.rows, chip.cols))
    for ring in ruled_out:
        target[ring] = 0.02
    res = program(chip, target, up.model, p0_mA2=up.init.p_mA2, plan=up.plan, target_bits=9)
    assert res.outcome.name == "INFEASIBLE" and "ruled out" in res.message
    assert res.iterations <= 4  # stopped once the other rings reached 9 bits, not after `patience`
    assert res.bits < 6 and res.bits_healthy >= 9
    missed = {ring for ring in ruled_out if abs(res.weights[ring] - res.target[ring]) > 0.02}
    assert missed and all(ring in res.flagged_rings for ring in missed), res.flagged_rings
    assert not any(res.healthy[ring] for ring in missed)


def test_a_ring_the_plan_ruled_out_is_looked_for_over_the_whole_scan():
    """On this 8 x 8 die (0.5 nm of spread) the coded patterns put three rings of row 0 far from their dips;
    the plan ruled them out. Heated alone and looked for over the whole scan (not only near where they were
    put), they are found, and the plan then reaches every ring."""
    from chil.control.bringup.bring_up import bring_up
    from chil.twin import generated_bank, make_twin

    chip = make_twin(generated_bank(rows=8, cols=8, fab_resonance_sigma_nm=0.5), seed=21)
    up = bring_up(chip)
    assert up.plan.feasible
    truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
    err = (up.ring_map.lambda0_nm - truth + fsr / 2) % fsr - fsr / 2
    assert np.all(np.abs(err[0, [1, 4, 5]]) < 0.05)


def test_the_economy_bring_up_with_level_codes_takes_a_quarter_of_the_spectra_and_still_programs():
    """One cold sweep serves the model, the identification and the verification; two level patterns identify the
    4 columns; one spectral correction initialises: 4 sweeps on this bench (every row in one) against 16, every
    ring identified and the chip programmed to 9 true bits (chosen through the preparation's options)."""
    from chil import prepare
    from chil.control.bringup.bring_up import bring_up
    from chil.control.bringup.identify.levels import level_codes

    base = bring_up(catalogue.make("paper-spread"))
    chip = catalogue.make("paper-spread")
    session = prepare(chip, bringup="auto", code="levels", economy=True)  # through the front door
    assert session.calibration.spectra == 1 + level_codes(chip.cols).shape[0] + 1 < base.calibration.spectra / 2
    truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
    err = (session.plan.ring_map.lambda0_nm - truth + fsr / 2) % fsr - fsr / 2
    assert session.plan.feasible and np.all(np.abs(err) < 0.05)
    from chil.metrics import bit_precision

    target = np.random.default_rng(3).uniform(0.1, 0.85, (4, 4))
    res = session.program(target, target_bits=9.0)
    assert bit_precision(chip.true_weights(res.p_mA2), target, axis=None) >= 9


def test_an_unknown_identification_code_is_refused_before_anything_is_measured():
    import pytest

    from chil.control.bringup.bring_up import bring_up

    chip = catalogue.make("paper-spread")
    with pytest.raises(ValueError, match="allowed: binary, levels"):
        bring_up(chip, code="ternary")
    assert chip.counters.spectra == 0
