"""The channel plan: reachable rings, channel spacing, other resonance orders, infeasibility reports, JSON."""

import numpy as np
import pytest

import catalogue
from chil.chip import LimitError
from chil.control.bringup.identify.identify import identify
from chil.control.bringup.initialise import initialise
from chil.control.bringup.plan.make_plan import PLAN_SCHEMA, ChannelPlan, apply_plan, make_plan
from chil.control.model.build import build_model


@pytest.fixture(scope="module")
def spread_plan():
    chip = catalogue.make("paper-spread")
    model = build_model(chip)
    rmap = identify(chip, model)
    return chip, model, rmap, make_plan(chip, model, ring_map=rmap)


def test_plan_makes_every_ring_reachable_within_the_lasers_and_keeps_channels_apart(spread_plan):
    chip, model, rmap, plan = spread_plan
    fixed = make_plan(chip, model, ring_map=rmap, tune=False)
    assert not fixed.feasible and fixed.unreachable_rings()  # at the design channels some rings are out of reach
    np.testing.assert_array_equal(fixed.wavelengths_nm, chip.channel_wavelengths_nm)
    assert plan.feasible and plan.unreachable_rings() == []
    lam = plan.wavelengths_nm
    tuning = chip.laser_tuning
    assert np.all((lam >= tuning.min_nm) & (lam <= tuning.max_nm))
    assert np.all(np.diff(lam) >= 3 * rmap.fwhm_nm - 1e-9)  # several line widths apart
    # every ring's resonance, of the order the plan uses, can be put on its laser with 0 <= P <= P_max
    heat_mA2 = plan.heat_nm / rmap.ring_shift_nm_per_mA2()
    assert np.all(heat_mA2 > 0) and np.all(heat_mA2 < chip.limits.p_max_mA2)
    w_lo, w_hi = plan.target_range
    assert np.all(plan.weight_min <= w_lo) and np.all(plan.weight_max >= w_hi)
    # no other resonance order of any ring of a row within 2.5 line widths of another channel
    fsr = rmap.ring_fsr_nm()
    on_laser = lam[None, :]
    for k in (-1, 1):
        other = on_laser + k * fsr
        gap = np.abs(other[:, :, None] - lam[None, None, :])
        assert np.min(gap) > 2.5 * rmap.fwhm_nm


def test_the_plan_uses_other_resonance_orders_where_the_heater_range_allows():
    chip = catalogue.make("paper-spread", seed=1)
    model = build_model(chip)
    plan = make_plan(chip, model)
    rmap = plan.ring_map
    assert plan.feasible
    np.testing.assert_allclose(plan.cold_nm, rmap.lambda0_nm + plan.order * rmap.ring_fsr_nm())
    other = plan.order != 0
    assert np.any(other)  # some rings use a resonance one FSR away from the one nearest their design channel
    # ... because the nearer one could not be put on the plan's channel with 0 <= P <= P_max
    heat_nearest = plan.wavelengths_nm[None, :] - rmap.lambda0_nm - plan.crosstalk_heat_nm
    reach = rmap.ring_shift_nm_per_mA2() * chip.limits.p_max_mA2
    assert np.all((heat_nearest[other] < 0) | (heat_nearest[other] > reach[other]))


def test_no_plan_exists_and_the_report_names_the_rings_and_what_they_can_still_reach():
    chip = catalogue.make("paper-weak-heaters")  # 0.6 nm of heater range for 0.5 nm of spread
    model = build_model(chip)
    plan = make_plan(chip, model, joint_max_cols=0)  # the spacing rules' evaluation of every ring's reach
    assert not plan.feasible
    joint = make_plan(chip, model, ring_map=plan.ring_map)  # searched again for the joint check: still no plan
    assert not joint.feasible and all(r.reason for r in joint.feasibility().unreachable)
    bad = plan.feasibility().unreachable
    assert len(bad) == len(plan.unreachable_rings()) >= 2
    for r in bad:
        assert r.reason and not r.reachable
        lo, hi = r.weight_range
        assert 0 <= lo <= hi <= 1 and (lo > plan.target_range[0] or hi < plan.target_range[1])
    text = plan.report()
    assert "cannot reach" in text and "UNREACHABLE" in text and str(bad[0].ring) in text


def test_apply_plan_tunes_the_lasers_and_initialise_follows_each_ring(spread_plan):
    chip, model, rmap, plan = spread_plan
    fresh = catalogue.make("paper-spread")
    with pytest.raises(ValueError, match="apply it first"):
        initialise(fresh, model, plan=plan)
    apply_plan(fresh, plan)
    np.testing.assert_allclose(fresh.channel_wavelengths_nm, plan.wavelengths_nm, atol=1e-4)
    init = initialise(fresh, model, plan=plan)
    on = fresh.bank.resonance_nm(init.p_mA2) - fresh.bank.channel_nm
    assert np.max(np.abs(on)) < 0.01  # every ring on its own laser (W = 0)
    fixed = catalogue.make("paper-spread")
    fixed_params = fixed.params.with_overrides(tunable_lasers=0)
    from chil.twin import make_twin

    with pytest.raises(LimitError, match="fixed"):
        apply_plan(make_twin(fixed_params, seed=2), plan)


def test_plan_round_trips_through_json_and_bad_files_are_refused(spread_plan, tmp_path):
    _, _, _, plan = spread_plan
    path = tmp_path / "plan.json"
    plan.save(path)
    assert PLAN_SCHEMA in path.read_text()
    back = ChannelPlan.load(path)
    np.testing.assert_allclose(back.wavelengths_nm, plan.wavelengths_nm)
    np.testing.assert_array_equal(back.order, plan.order)
    assert back.feasible == plan.feasible and back.report() == plan.report()
    assert back.feasibility().as_dict()["unreachable"] == plan.feasibility().as_dict()["unreachable"]
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "something else"}')
    with pytest.raises(ValueError, match="not a chil channel plan"):
        ChannelPlan.load(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        ChannelPlan.load(bad)
    with pytest.raises(ValueError, match="does not exist"):
        ChannelPlan.load(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="target_range"):
        make_plan(catalogue.make("paper"), None, ring_map=plan.ring_map, target_range=(0.9, 0.1))
