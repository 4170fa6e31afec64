"""The total heater budget as a constraint (issue 23, "Why" 3): the plan changes or rules rings out where every ring
on its laser needs more than the budget, says so, and nothing any step writes exceeds it -- the bring-up and every
method, on the twin and on the independent chip model."""

import numpy as np
import pytest

from chil import prepare
from chil.control.bringup.plan.make_plan import make_plan
from chil.control.model.one_ring import OneRingModel
from chil.control.registry import METHODS
from chil.experiments.sweeps import oracle_ring_map
from chil.experiments.targets import random_targets
from chil.twin import generated_bank, make_twin
from independent_chip import make_independent


def _budget_chip(budget_mW=1000.0, seed=3):
    """8 x 8 at 0.5 nm of spread: every ring on its laser needs about 1 300 mW."""
    params = generated_bank(rows=8, cols=8, fab_resonance_sigma_nm=0.5, total_power_budget_mW=budget_mW)
    return make_twin(params, seed=seed)


def _watch(chip) -> list:
    """Record the total heater power of every write the chip accepts (it refuses, LimitError, what exceeds it)."""
    seen = []
    write = chip.set_controls

    def spy(p):
        seen.append(float(np.max(chip.limits.total_power(np.asarray(p)))))
        return write(p)

    chip.set_controls = spy
    return seen


@pytest.mark.parametrize(
    "tune,budget_mW", [pytest.param(True, 1000.0, marks=pytest.mark.slow), (False, 600.0)], ids=["tuned", "fixed"]
)
def test_a_plan_above_the_heater_budget_is_changed_and_says_so(tune, budget_mW):
    """With the rings known exactly, a plan whose rings on their lasers need more than the budget fits it (its
    initial controls need at most the budget): the channels move blue where the lasers tune, and rings are ruled
    out and parked where that is not enough; its notes and the parked rings' reasons name the budget."""
    chip = _budget_chip(budget_mW)
    plan = make_plan(chip, OneRingModel.paper(), ring_map=oracle_ring_map(chip), tune=tune)
    need = [n for n in plan.notes if f"the budget is {budget_mW:.0f} mW" in n]
    assert need and float(need[0].split("needs about ")[1].split(" mW")[0]) > budget_mW
    p0 = plan.initial_controls_mA2(p_max_mA2=chip.limits.p_max_mA2)
    assert float(chip.limits.total_power(p0)) <= budget_mW
    assert not plan.feasible and plan.parked().any()
    parked = [tuple(r) for r in np.argwhere(plan.parked())]
    assert all("heater budget" in plan.reasons[i][j] for i, j in parked)
    if tune:
        assert any("channels moved up to" in n and "blue" in n for n in plan.notes)
    else:
        np.testing.assert_array_equal(plan.wavelengths_nm, chip.channel_wavelengths_nm)


@pytest.mark.slow
def test_every_method_and_the_whole_bring_up_stay_within_the_budget():
    """The chip on which `prepare_on(plan="auto")` raised LimitError (6 of 8 chips) and `program()` once more: the
    default preparation and every method run to a result, no write exceeds the budget, and the result keeps the
    plan's notes and names the rings ruled out."""
    chip = _budget_chip()
    seen = _watch(chip)
    session = prepare(chip)
    assert session.plan is not None and any("budget" in n for n in session.plan.notes)
    target = random_targets(np.random.default_rng(1), (8, 8))
    for name in METHODS:
        res = session.program(target, method=name)
        assert any("budget" in n for n in res.plan["notes"]), name
        assert res.plan["unreachable"] and "ruled out" in res.message
        held = [tuple(r) for r in res.plan["parked"]]
        assert held and all(res.p_mA2[r] == session.init.p_mA2[r] for r in held), name
    assert max(seen) <= chip.limits.total_power_mW * (1 + 1e-9)
    for bringup in ("fixed", "none"):
        chip = _budget_chip()
        seen = _watch(chip)
        prepare(chip, bringup=bringup).program(target)
        assert max(seen) <= chip.limits.total_power_mW * (1 + 1e-9), bringup


@pytest.mark.slow
def test_the_independent_model_with_a_binding_budget():
    """The same on the independent chip model (8 x 8, 0.3 nm of spread, 700 mW for about 1 200 mW needed)."""
    chip = make_independent(8, 8, seed=0, sigma_nm=0.3, tunable=True, total_power_mW=700.0)
    seen = _watch(chip)
    session = prepare(chip)
    assert session.plan is not None and session.plan.parked().any()
    target = random_targets(np.random.default_rng(0), (8, 8))
    for name in ("chil-fast", "lut-crosstalk"):
        res = session.program(target, method=name)
        assert res.outcome.name == "INFEASIBLE" and "heater budget" in res.message
    assert max(seen) <= 700.0 * (1 + 1e-9)
