"""Temperature profiles, drift in the twin, Fig. 3 pieces, recovery and the right-branch switch (Fig. S3)."""

import numpy as np
import pytest

import catalogue
from chil.control.methods.lut import build_lut
from chil.experiments.figures.fig3 import chil_at_offset, lut_at_offset, recovery
from chil.experiments.figures.figs3 import phases, run_figs3
from chil.experiments.targets import random_targets
from chil.twin.ambient import (
    ConstantTemperature,
    RampTemperature,
    SampledTemperature,
    StepTemperature,
    SumTemperature,
    parse_profile,
    random_walk,
)


def test_profiles_are_functions_of_lab_time():
    t = np.array([0.0, 0.5, 1.0, 2.0])
    assert np.allclose(ConstantTemperature(1.5).offset_K(t), 1.5)
    assert np.allclose(StepTemperature(after_K=2.0, at_s=1.0).offset_K(t), [0, 0, 2, 2])
    ramp = RampTemperature(rate_K_per_s=0.5, start_K=-1.0, start_s=0.5, stop_s=1.5)
    assert np.allclose(ramp.offset_K(t), [-1.0, -1.0, -0.75, -0.5])
    both = SumTemperature((ConstantTemperature(1.0), StepTemperature(after_K=2.0, at_s=1.0)))
    assert np.allclose(both.offset_K(t), [1, 1, 3, 3])


def test_random_walk_is_seeded_and_has_the_requested_spread():
    a = random_walk(np.random.default_rng(1), sigma_K_per_sqrt_s=0.1, duration_s=400.0, step_s=1.0)
    b = random_walk(np.random.default_rng(1), sigma_K_per_sqrt_s=0.1, duration_s=400.0, step_s=1.0)
    assert np.array_equal(a.offsets_K, b.offsets_K)
    steps = np.diff(a.offsets_K)
    assert 0.08 < np.std(steps) < 0.12
    assert a.offset_K(1e6) == a.offsets_K[-1]  # held after the horizon


@pytest.mark.parametrize("bad", ["ramp:1", "step:x@1", "warm:3", "walk:"])
def test_parse_profile_rejects_malformed_text(bad):
    with pytest.raises(ValueError, match="Allowed"):
        parse_profile(bad, rng=np.random.default_rng(0))


def test_parse_profile_forms():
    assert parse_profile("ramp:1/min").offset_K(60.0) == pytest.approx(1.0)
    assert parse_profile("step:2@0.5").offset_K(1.0) == 2.0
    with pytest.raises(ValueError, match="strictly increasing"):
        SampledTemperature(np.array([0.0, 0.0]), np.array([1.0, 2.0]))


def test_drift_happens_during_a_run_and_moves_every_resonance():
    chip = catalogue.make("paper-quiet", ambient=RampTemperature(rate_K_per_s=1.0))
    p = np.full((4, 4), 5.0)
    chip.set_controls(p)
    r0 = chip.bank.resonance_nm(p, chip.delta_T_K())
    chip.measure(np.eye(4)[0], n_average=500)  # 0.5 s of integration: the clock advances the ramp
    shift = chip.bank.resonance_nm(p, chip.delta_T_K()) - r0
    dt = chip.time_s - 0.01
    assert np.all(shift > 0)
    assert np.allclose(shift, 0.08 * dt, rtol=0.05)  # dlambda/dT ~ 0.08 nm/K, small per-ring spread
    assert np.std(shift) > 0


def test_chil_with_22C_model_stays_precise_while_the_lut_fails(paper_prepared):
    rng = np.random.default_rng(3)
    targets = random_targets(rng, (20, 4, 4))
    for dT in (-1.0, 1.0):
        rec = chil_at_offset(paper_prepared, targets, delta_T_C=dT, method="chil+realign", seed=1)
        assert rec["bits"] > 8.5 and rec["feasible_fraction"] == 1.0
    prep = catalogue.prepared("paper-2x1")
    lut = build_lut(prep.chip, prep.model, k=50)
    t2 = random_targets(rng, (20, 2, 1))
    at0 = lut_at_offset(prep, lut, t2, delta_T_C=0.0)["bits"]
    at2 = lut_at_offset(prep, lut, t2, delta_T_C=2.0)["bits"]
    assert at2 < 3.0 < at0


def test_a_branch_switch_is_not_mistaken_for_a_common_mode_change(paper_prepared):
    """+1.5 degC after realignment: rings whose resonance cannot go blue enough jump to the right branch.

    The jump's crosstalk moves the neighbours' weights; the common-mode check used to take that for a
    coupling change and undo the switch, leaving the ring held at P = 0 (7.5 bit instead of 9.5)."""
    targets = random_targets(np.random.default_rng(1), (60, 4, 4))
    rec = chil_at_offset(paper_prepared, targets, delta_T_C=1.5, method="chil+realign", seed=0)
    assert rec["bits"] > 9.2 and rec["infeasible_rings"]["NOT_CONVERGED"] == 0


def test_recovery_from_a_step_reaches_9_bits():
    rec = recovery(step_C=-2.0, n_seeds=2)
    assert rec["reached_fraction"] == 1.0
    assert all(a < 6 for a in rec["bits_after_step"])  # the step really broke the programming
    assert all(u >= 2 for u in rec["updates_to_9bit"])  # compensation rounds are counted


def test_recovery_from_a_warm_step_mirrors_rings_and_names_the_unreachable_ones():
    rec = recovery(step_C=2.0, n_seeds=2, first_seed=4)  # seed 4: all reachable; seed 5: rings (1, 0), (3, 0) not
    assert rec["seeds"] == [4, 5]
    assert 0 < rec["updates_to_9bit"][0] <= 6
    assert rec["updates_to_9bit"][1] == -1 and rec["infeasible_seeds"] == [5]
    rings = rec["infeasible_rings"][1]
    assert [r["index"] for r in rings] == [[0, 1, 0], [0, 3, 0]]
    assert all(r["reason"] == "PAST_LASER" and r["weight"] > r["target"] for r in rings)


def test_right_branch_switch_three_phases():
    rec = run_figs3(seed=0)
    assert rec["switched"]
    ph = rec["phase"]
    assert ph[0] == 1 and np.all(np.diff(ph) >= 0) and ph[-1] == 3
    assert abs(rec["final_weight"] - rec["target"]) < 0.01
    assert rec["p_mA2"][ph == 2][0] == pytest.approx(20.0)


def test_phases_labelling():
    assert list(phases([5.0, 2.0, 0.0, 20.0, 18.0], p_switch_mA2=20.0)) == [1, 1, 1, 2, 3]
    assert list(phases([5.0, 4.0], p_switch_mA2=20.0)) == [1, 1]


def test_reproduce_fig3_quick_writes_the_schema(tmp_path):
    import json

    from click.testing import CliRunner

    from chil.cli.main import cli

    r = CliRunner().invoke(cli, ["reproduce", "fig3", "--quick", "--out", str(tmp_path)])
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "fig3.json").read_text())
    for name in ("fig3a.png", "fig3b.png", "fig3cd.png", "fig3_wide.png", "fig3_tables.md"):
        assert (tmp_path / name).is_file()
    keys = {"method", "rows", "cols", "delta_T_C", "bits", "feasible_fraction"}
    assert rec["records"] and all(keys <= set(x) for x in rec["records"])
    lut = {x["delta_T_C"]: x["bits"] for x in rec["records"] if x["method"] == "lut"}
    assert (rec["records"][0]["rows"], lut[2.0] < 2.0, lut[-2.0] < 2.0) == (4, True, True)
    hot = [x for x in rec["records"] if x.get("sweep") == "wide" and x["delta_T_C"] == 5.0]
    assert all(x["feasible_fraction"] < 0.5 for x in hot)  # +5 degC: resonances pass the lasers
