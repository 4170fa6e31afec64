"""Continuous tracking, drift compensation and the tracking API's validation."""

import numpy as np
import pytest

import catalogue
from chil import prepare
from chil.control import program
from chil.control.tracking.track import (
    TrackingConfig,
    common_shift_nm,
    compensate_drift,
    correct,
    model_gradient,
    reference_dips,
    track,
)
from chil.metrics import bit_precision
from chil.twin import make_twin
from chil.twin.ambient import RampTemperature, StepTemperature


def test_model_gradient_shape(paper_prepared):
    m = paper_prepared.model
    g = model_gradient(m, np.array([0.0, 0.25, 0.5, 1.0]))
    assert np.all(g < 0)
    assert abs(g[1]) == pytest.approx(m.g_max_per_mA2)
    assert np.all(np.abs(g) >= m.g_min_per_mA2)
    assert np.all(model_gradient(m, 0.5, sign=+1) > 0)


def test_common_shift_resolves_more_than_half_the_channel_spacing():
    lasers = np.array([1542.2, 1542.9, 1543.6, 1544.3])
    dips = lasers + 0.42  # each ring's nearest dip-to-laser would be its neighbour's (0.28 nm away)
    assert common_shift_nm(dips, lasers, max_shift_nm=0.6) == pytest.approx(0.42, abs=0.003)
    assert common_shift_nm(np.zeros(0), lasers, max_shift_nm=0.6) == 0.0


def _programmed(seed=1):
    prep = prepare(make_twin(catalogue.params("paper"), seed=seed), preparation="paper")
    chip = prep.chip
    target = np.random.default_rng(seed).uniform(0.1, 0.9, (4, 4))
    res = program(chip, target, prep.model)
    chip.set_controls(res.p_mA2)
    return prep, chip, target


def test_compensation_and_correction_recover_a_step():
    prep, chip, target = _programmed()
    ref = reference_dips(chip)
    assert np.all(np.isfinite(ref))
    chip.ambient = StepTemperature(after_K=-2.0, at_s=chip.time_s)
    broken = float(bit_precision(chip.true_weights(), target))
    out = compensate_drift(chip, prep.model, ref)
    assert np.allclose(out["common_shift_nm"][0], -0.16, atol=0.02)
    c = correct(chip, target, prep.model, grad=model_gradient(prep.model, target), max_steps=10, eta=0.8)
    assert broken < 5 and c.result.bits > 8.5


def test_a_ring_without_heat_to_give_back_is_mirrored_onto_the_other_branch():
    """Seed 3's ring (1, 0) holds 6.2 mA^2 but needs ~8 less after +2.5 degC: its way back needs P < 0."""
    errors = {}
    for allow in (False, True):
        prep, chip, target = _programmed(seed=3)
        ref = reference_dips(chip)
        chip.ambient = StepTemperature(after_K=2.5, at_s=chip.time_s)
        out = compensate_drift(chip, prep.model, ref, allow_mirror=allow)
        errors[allow] = np.abs(chip.true_weights() - target)
        assert out["mirrored"][1, 0] == allow and np.sum(out["mirrored"]) == int(allow)
    laser = chip.channel_wavelengths_nm
    assert out["goal_nm"][1, 0] == pytest.approx(2 * laser[0] - ref[1, 0])
    assert out["branch_sign"][1, 0] == 1.0 and np.all(np.delete(out["branch_sign"].ravel(), 4) == -1.0)
    assert errors[False][1, 0] > 0.1 and errors[True][1, 0] < 0.02  # the same weight, on the right branch


def test_track_keeps_precision_under_a_slow_ramp_and_reports_overhead():
    prep, chip, target = _programmed(seed=2)
    chip.ambient = RampTemperature(rate_K_per_s=1 / 60, start_s=chip.time_s)
    res = track(
        chip,
        target,
        prep.model,
        duration_s=20.0,
        compute=lambda c, s: c.advance(s),
        config=TrackingConfig(duty_cycle=0.2),
        probe=lambda c: float(bit_precision(c.true_weights(), target)),
    )
    assert res.total_time_s >= 20.0
    assert np.any(res.corrected_steps > 0)  # 0.33 K of drift needs corrections
    assert np.median(res.probes_before) > 8.5
    compute_s = res.total_time_s - res.monitor_time_s - res.correction_time_s
    assert res.monitor_time_s / (res.monitor_time_s + compute_s) == pytest.approx(0.2, abs=0.02)  # the duty cycle
    assert res.overhead_fraction > res.monitor_time_s / res.total_time_s  # corrections come on top
    s = res.summary()
    assert s["cycles"] == len(res.time_s) and s["measurements"] > 0


def test_without_corrections_the_ramp_degrades_the_bank():
    prep, chip, target = _programmed(seed=2)
    chip.ambient = RampTemperature(rate_K_per_s=1 / 60, start_s=chip.time_s)
    res = track(
        chip,
        target,
        prep.model,
        duration_s=20.0,
        compute=lambda c, s: c.advance(s),
        config=TrackingConfig(duty_cycle=0.2, threshold_bits=-np.inf, stop_bits=-np.inf),
        probe=lambda c: float(bit_precision(c.true_weights(), target)),
    )
    assert np.all(res.corrected_steps == 0)
    assert res.probes_before[-1] < 7.0


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(duty_cycle=0.0), "duty_cycle"),
        (dict(max_steps=0), "max_steps"),
        (dict(threshold_bits=9.5, stop_bits=9.0), "stop_bits"),
    ],
)
def test_tracking_config_validation(kw, match):
    with pytest.raises(ValueError, match=match):
        TrackingConfig(**kw)


def test_track_refuses_a_batched_chip(paper_prepared):
    from chil.experiments.pipeline import trial_chip

    chip = trial_chip(paper_prepared, 2, seed=0)
    with pytest.raises(ValueError, match="unbatched"):
        track(chip, np.full((4, 4), 0.5), paper_prepared.model, duration_s=1.0, compute=lambda c, s: None)


def test_track_command_writes_plot_and_record(tmp_path):
    import json

    from click.testing import CliRunner

    from chil.cli.main import cli

    out = tmp_path / "trk"
    r = CliRunner().invoke(cli, ["track", "--profile", "ramp:-1/min", "--duration", "3", "--out", str(out)])
    assert r.exit_code == 0, r.output
    rec = json.loads((out / "tracking.json").read_text())
    assert (out / "tracking.png").is_file()
    assert rec["runs"][0]["total_time_s"] >= 3.0 and 0 < rec["summary"]["overhead_fraction"] < 1
    bad = CliRunner().invoke(cli, ["track", "--profile", "ramp:1", "--duration", "1", "--out", str(out)])
    assert bad.exit_code == 2 and "Allowed" in bad.output
