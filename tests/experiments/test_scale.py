"""Scale study (experiments/scale.py): iteration cost split into twin and controller; precision against size."""

import numpy as np

from chil.experiments.scale import SCALE_METHODS, iteration_cost, scale_precision


def test_iteration_cost_splits_the_twins_readings_from_the_controller():
    info = iteration_cost(8, 8, repeats=1)
    assert info["method"] == "chil-fast" and info["crosstalk"] == "DenseCrosstalk"
    assert info["twin_cpu_s"] > 0 and info["controller_cpu_s"] > 0
    assert np.isclose(info["iteration_cpu_s"], info["twin_cpu_s"] + info["controller_cpu_s"])
    assert info["iteration_peak_MB"] > 0


def test_iteration_cost_of_any_registered_method():
    assert iteration_cost(4, 4, repeats=1, method="chil")["method"] == "chil"


def test_scale_precision_compares_todays_methods_with_the_default_from_a_cold_chip():
    out = scale_precision(8, 8, trials=2, methods=SCALE_METHODS)
    assert out["model_cpu_s"] > 0 and out["init_cpu_s"] > 0 and out["calibration_spectra"] > 0
    it = {m: out[m]["median_iterations_to_9bit"] for m in SCALE_METHODS}
    assert it["chil-fast"] <= 3 < it["chil-lineshape"] < it["chil"]
    assert out["chil-fast"]["true_bits"] >= 9.0
    assert len(out["chil-fast"]["bits_per_iteration"]) >= it["chil-fast"] + 1


def test_scale_precision_with_a_plan_reports_every_trial_and_the_rings_ruled_out():
    from chil.experiments.scale import scale_precision_planned

    out = scale_precision_planned(8, 8, trials=2, fab_resonance_sigma_nm=0.3)
    assert len(out["true_bits_per_trial"]) == len(out["true_bits_planned_per_trial"]) == 2
    assert (
        out["plan_unreachable_rings"]
        == len(out["plan_unreachable_first"])
        == sum(out["plan_unreachable_reasons"].values())
    )
    assert all(b >= 9.0 for b in out["true_bits_planned_per_trial"])
    # the weak heaters of a 5 mA limit leave rings out of reach: named, counted, and left out of "kept"
    weak = scale_precision_planned(4, 4, trials=2, fab_resonance_sigma_nm=0.5, i_max_mA=5.0)
    assert not weak["plan_feasible"] and weak["plan_unreachable_rings"] > 0
    assert all(0 <= i < 4 and 0 <= j < 4 for i, j in weak["plan_unreachable_first"])
    assert min(weak["true_bits_planned_per_trial"]) > min(weak["true_bits_per_trial"])
