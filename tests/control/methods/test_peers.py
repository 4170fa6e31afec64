"""Peer methods of Table 1 on a seeded twin: convergence and measurement counts."""

import numpy as np
import pytest

from chil.control import program
from chil.control.methods.dither import walsh_codes
from chil.control.methods.lut_crosstalk import build_crosstalk_lut
from chil.experiments.pipeline import trial_chip, true_bits
from chil.experiments.targets import random_targets


@pytest.fixture(scope="module")
def setup(paper_prepared):
    targets = random_targets(np.random.default_rng(11), (8, 4, 4))
    return paper_prepared, targets, np.broadcast_to(paper_prepared.init.p_mA2, targets.shape)


def test_walsh_codes_are_zero_mean_and_orthogonal():
    c = walsh_codes(5)
    assert c.shape == (8, 5)
    np.testing.assert_allclose(c.sum(axis=0), 0)
    np.testing.assert_allclose(c.T @ c, 8 * np.eye(5))


def test_finite_difference_converges_and_counts(setup):
    prep, targets, p0 = setup
    chip = trial_chip(prep, len(targets), seed=1)
    res = program(chip, targets, prep.model, method="finite-difference", p0_mA2=p0, eta=0.8, delta_mA2=1.0)
    assert res.bits >= 9.0 and true_bits(chip, res) >= 9.0
    k = int(res.iterations.max())
    n, cols = 16, 4
    # k + 1 iterates of cols readings, N probe readings after each of the first k, and the verification reading
    assert res.counters.readings == (k + 1) * cols + k * n + cols
    assert res.counters.spectra == 0


def test_dither_improves_and_counts(setup):
    prep, targets, p0 = setup
    chip = trial_chip(prep, len(targets), seed=2)
    start_rmse = np.sqrt(np.mean((chip.true_weights() - targets) ** 2))
    res = program(chip, targets, prep.model, method="dither", p0_mA2=p0, amplitude_mA2=1.0, max_iterations=6)
    length, k = len(walsh_codes(4)), int(res.iterations.max())
    # k + 1 iterates and the verification reading (cols readings each), L dithers of cols readings after k of them
    assert res.counters.readings == (k + 2) * 4 + k * length * 4
    assert np.sqrt(np.mean((chip.true_weights(res.p_mA2) - targets) ** 2)) < start_rmse


def test_lut_crosstalk_measures_n_squared_and_programs_once(paper_prepared):
    prep = paper_prepared
    cal = build_crosstalk_lut(prep.chip, prep.model, k=20)
    n, cols = 16, 4
    assert cal.crosstalk.shape == (n, n)
    np.testing.assert_allclose(np.diag(cal.crosstalk), 1.0)
    assert cal.counters.readings == 20 * n + (n + 1) * cols  # tables + baseline + one weight readout per heater
    targets = random_targets(np.random.default_rng(12), (4, 4, 4))
    chip = trial_chip(prep, 4, seed=3)
    res = program(chip, targets, prep.model, method="lut-crosstalk", calibration_data=cal)
    assert res.stop_reason.name == "ONE_SHOT" and res.counters.readings == cols
    assert res.calibration.measurements == cal.counters.measurements
    with pytest.raises(ValueError, match="unbatched"):
        build_crosstalk_lut(chip, prep.model)


def test_compare_command_writes_records(tmp_path):
    import json

    from click.testing import CliRunner

    from chil.cli.main import cli

    out = tmp_path / "b"
    r = CliRunner().invoke(
        cli, ["compare", "--out", str(out), "--sizes", "2", "--trials", "2", "--methods", "chil,lut,finite-difference"]
    )
    assert r.exit_code == 0, r.output
    recs = json.loads((out / "compare.json").read_text())["records"]
    assert [x["method"] for x in recs] == ["chil", "lut", "finite-difference"]
    keys = {
        "method",
        "rows",
        "cols",
        "bits",
        "true_bits",
        "iterations",
        "measurements",
        "lab_time_s",
        "cpu_time_s",
        "delta_T_C",
    }
    for x in recs:
        assert keys <= set(x) and x["rows"] * x["cols"] == 2
        assert x["measurements"] > x["calibration_measurements"] > 0
    bad = CliRunner().invoke(cli, ["compare", "--out", str(out), "--sizes", "3"])
    assert bad.exit_code == 2 and "allowed" in bad.output
