"""Per-ring feasibility diagnosis: heater limit, resonance past the laser, not converged."""

import numpy as np

import catalogue
from chil.control import program
from chil.control.feasibility import Reason, diagnose, line_width_nm
from chil.control.result import Outcome
from chil.experiments.pipeline import trial_chip
from chil.twin import make_twin
from chil.twin.ambient import ConstantTemperature


def test_model_line_width_is_close_to_the_ring(paper_prepared):
    fwhm = line_width_nm(paper_prepared.model)
    assert 0.1 < fwhm < 0.25  # Q = 10 000 at 1.54 um: ~0.15 nm


def test_warm_chip_flags_rings_whose_resonance_passed_the_laser(paper_prepared):
    prep = paper_prepared
    # hot enough that the bluest zero-current resonance is red of its laser, for every ring
    lam0 = prep.init.lambda0_nm  # measured by the controller at 22 degC
    dT = float(np.max(prep.chip.channel_wavelengths_nm - lam0) / 0.08 + 1.0)
    chip = trial_chip(prep, 2, seed=0, ambient=ConstantTemperature(dT))
    chip.set_controls(np.zeros(chip.control_shape))
    target = np.full((2, 4, 4), 0.1)
    checked = program(chip, target, prep.model, method="chil", p0_mA2=np.zeros((2, 4, 4)), max_iterations=12)
    report = diagnose(checked, prep.model, chip.limits)
    assert checked.outcome is Outcome.INFEASIBLE and not checked.reached
    assert {tuple(d["index"]) for d in checked.infeasible} <= {d.index for d in report.rings}
    past = [d for d in report.rings if d.reason is Reason.PAST_LASER]
    assert len(past) >= 8
    assert all(d.weight > d.target for d in past)
    assert all(str(d.index) in str(list(checked.flagged_rings)) or d.index in checked.flagged_rings for d in past)
    assert report.feasible_fraction == 0.0


def test_cold_chip_with_low_current_limit_hits_the_heater_limit(paper_prepared):
    prep = paper_prepared
    params = catalogue.params("paper").with_overrides(i_max_mA=4.0)  # 16 mA^2: far too little for the red columns
    chip = make_twin(params, seed=1, batch=1)  # the catalogue chip's fabrication, lower current limit
    target = np.full((1, 4, 4), 0.3)
    res = program(chip, target, prep.model, method="chil", p0_mA2=np.full((1, 4, 4), 10.0), max_iterations=15)
    report = diagnose(res, prep.model, chip.limits)
    heater = [d for d in report.rings if d.reason is Reason.HEATER_LIMIT]
    assert heater
    # the controller's own 22 degC measurement: those rings need more than 16 mA^2 to reach their laser
    need = (chip.channel_wavelengths_nm - prep.init.lambda0_nm) / prep.model.gamma_nm_per_mA2
    assert all(need[d.index[1:]] > 16.0 for d in heater)
    assert all(d.p_mA2 == 16.0 for d in heater)


def test_a_converged_run_is_feasible(paper_prepared):
    chip = trial_chip(paper_prepared, 3, seed=2)
    target = np.full((3, 4, 4), 0.5)
    res = program(chip, target, paper_prepared.model)
    report = diagnose(res, paper_prepared.model, chip.limits)
    assert report.feasible_fraction == 1.0 and not res.infeasible and res.outcome.name != "INFEASIBLE"


def test_runaway_to_a_limit_is_not_called_infeasible(paper_prepared):
    """A ring that ended at P = 0 although a lower weight was measured elsewhere did not converge."""
    import dataclasses

    chip = trial_chip(paper_prepared, 1, seed=3)
    res = program(chip, np.full((1, 4, 4), 0.5), paper_prepared.model, method="chil", max_iterations=3)
    h = res.history
    p = h.p_mA2.copy()
    w = h.weights.copy()
    p[-1, 0, 0, 0] = 0.0
    w[-1, 0, 0, 0] = 0.95
    fake = dataclasses.replace(res, history=dataclasses.replace(h, p_mA2=p, weights=w))
    report = diagnose(fake, paper_prepared.model, chip.limits)
    d = [r for r in report.rings if r.index == (0, 0, 0)][0]
    assert d.reason is Reason.NOT_CONVERGED
    assert report.feasible_fraction == 1.0
