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
    from chil.control.bringup import bring_up

    up = bring_up(catalogue.make("paper-spread"), tune=False)
    plan = up.plan
    assert not plan.tunable and not plan.feasible
    bad = plan.feasibility().unreachable
    assert bad and all(r.reason for r in bad)
    np.testing.assert_array_equal(plan.wavelengths_nm, catalogue.make("paper-spread").channel_wavelengths_nm)
