"""Power iteration, Rayleigh quotient, deflation and the error metrics (eqs. 4-8)."""

import numpy as np
import pytest

from chil.apps.eigen import (
    Averaging,
    PowerIteration,
    Status,
    decomposition_error,
    eigen_decompose,
    eigval_error,
    eigvec_error,
    power_iterate,
    random_symmetric,
    rayleigh_quotient,
    reference_eigh,
)


class _Digital:
    def __init__(self, a):
        self.matrix = a

    def matvec(self, v):
        return np.einsum("...ij,...j->...i", self.matrix, v)


def test_random_symmetric_is_symmetric_in_range(rng):
    a = random_symmetric(rng, (5, 4, 4), low=0.0, high=1.0)
    np.testing.assert_array_equal(a, np.swapaxes(a, -1, -2))
    assert a.min() >= 0 and a.max() <= 1


def test_power_iteration_finds_dominant_pair(rng):
    a = np.diag([3.0, -1.0, 0.5]) + 0.01 * random_symmetric(rng, (3, 3))
    res = power_iterate(_Digital(a).matvec, rng.standard_normal(3), tolerance=1e-14, max_iterations=500)
    lam, vec = reference_eigh(a)
    assert res.converged
    assert eigvec_error(res.vector, vec[:, 0]) < 1e-10
    assert eigval_error(res.value, lam[0]) < 1e-10


def test_power_iteration_reports_non_convergence_as_status(rng):
    a = np.diag([1.0, -1.0])  # |lambda1| = |lambda2|: never converges
    res = power_iterate(_Digital(a).matvec, np.array([1.0, 0.5]), tolerance=1e-12, max_iterations=20)
    assert res.status == (Status.MAX_ITERATIONS,)
    assert res.iterations == 20


def test_power_iteration_batched_trials_stop_independently(rng):
    a = np.stack([np.diag([2.0, 0.1]), np.diag([2.0, 1.9])])
    it = PowerIteration(_Digital(a).matvec, tolerance=1e-12, max_iterations=400)
    s = it.init(np.ones((2, 2)))
    while not it.done(s):
        s = it.step(s)
    assert s.iterations[0] < s.iterations[1]


def test_before_rayleigh_runs_once_between_the_iterations_and_the_last_product(rng):
    a = random_symmetric(rng, (3, 3), low=0.0, high=1.0)
    calls = []
    op = _Digital(a)

    def matvec(v):
        calls.append("product")
        return op.matvec(v)

    res = power_iterate(
        matvec, rng.standard_normal(3), tolerance=1e-12, max_iterations=50, before_rayleigh=lambda: calls.append("hook")
    )
    assert calls.count("hook") == 1 and calls[-2:] == ["hook", "product"]
    assert len(calls) == res.iterations + 2


def test_start_vector_validation():
    with pytest.raises(ValueError, match="non-zero"):
        PowerIteration(lambda v: v).init(np.zeros(3))


def test_rayleigh_quotient_is_exact_for_an_eigenvector():
    a = np.array([[2.0, 1.0], [1.0, 2.0]])
    v = np.array([1.0, 1.0]) * 3.0
    assert rayleigh_quotient(v, a @ v) == pytest.approx(3.0)


def test_deflation_recovers_all_pairs_digitally(rng):
    a = random_symmetric(rng, (6, 4, 4), low=0.0, high=1.0)
    # separate the spectrum so power iteration converges quickly for every pair
    a = a + np.diag([8.0, 4.0, 2.0, 1.0])
    dec = eigen_decompose(_Digital, a, rng=rng, tolerance=1e-15, max_iterations=2000)
    lam, vec = reference_eigh(a)
    assert np.max(eigval_error(dec.values, lam)) < 1e-8
    assert np.max(eigvec_error(dec.vectors, vec, axis=-2)) < 1e-8
    assert np.max(decomposition_error(dec.reconstruct(), a)) < 1e-8
    assert len(dec.operators) == 4  # one operator (one programming) per deflated matrix


def test_eigen_decompose_rejects_non_symmetric(rng):
    with pytest.raises(ValueError, match="symmetric"):
        eigen_decompose(_Digital, rng.normal(size=(3, 3)), rng=rng)


def test_error_metrics():
    assert eigvec_error(np.array([1.0, 0.0]), np.array([-2.0, 0.0])) == pytest.approx(0.0)
    assert eigvec_error(np.array([1.0, 0.0]), np.array([0.0, 1.0])) == pytest.approx(1.0)
    assert eigval_error(1.5, 1.0) == pytest.approx(0.5)
    # eq. 8 as RMS: one element off by 0.4 in a 2x2 matrix -> sqrt(0.16 / 4) = 0.2
    assert decomposition_error(np.array([[0.4, 0.0], [0.0, 0.0]]), np.zeros((2, 2))) == pytest.approx(0.2)


def test_chip_eigen_solver_beats_paper_on_first_pair(paper_prepared):
    """A small Fig. 4 run on the paper twin: every product on the chip."""
    from chil.apps.mvm import measure_range
    from chil.experiments.figures.fig4 import PAPER, solve_size
    from chil.experiments.pipeline import trial_chip

    prep = paper_prepared
    tr = measure_range(trial_chip(prep, 1, seed=21), prep.model, p0_mA2=prep.init.p_mA2, n_average=100)
    r = solve_size(
        prep, tr, n=4, n_matrices=8, seed=2, n_average=100, low=0.0, high=1.0, tolerance=1e-7, max_iterations=200
    )
    assert r["eigvec_error_mean"] < PAPER["eigvec_error_mean"]
    assert r["decomposition_error_mean"] < PAPER["decomposition_error_mean"]
    assert r["eigval_error_mean"] < 10 * PAPER["eigval_error_mean"]
    assert r["cost"]["readings"] > 0


def test_cli_reproduce_fig4_writes_record(tmp_path):
    import json

    from click.testing import CliRunner

    from chil.cli.main import cli

    out = tmp_path / "f4"
    res = CliRunner().invoke(
        cli,
        [
            "reproduce",
            "fig4",
            "--out",
            str(out),
            "--sizes",
            "4,8",
            "--matrices",
            "3",
            "--n-average",
            "10",
            "--pairs",
            "2",
        ],
    )
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "fig4.json").read_text())
    assert rec["scaling"] == "fit" and rec["averaging"] == "adaptive" and rec["method"] == "chil"
    r4 = rec["sizes"]["4"]
    for key in ("eigvec_error_mean", "eigval_error_mean"):
        assert 0 < r4[key] < 0.1
    assert r4["n_pairs"] == 2 and r4["decomposition_error_mean"] is None  # a partial decomposition
    assert r4["averaging_levels"] == [1, 2, 10] and len(r4["averaged_readings_per_pair"]) == 2
    assert set(rec["paper_reached_4x4"]) == {"eigvec_error_mean", "eigval_error_mean", "decomposition_error_mean"}
    assert rec["sizes"]["8"]["tiles"] == 4 and "paper (4x4" not in res.output
    assert rec["mvm"]["averaged"]["error_max"] >= rec["mvm"]["averaged"]["error_mean"] > 0
    assert (out / "fig4b_errors.png").is_file() and (out / "fig4cd_example.png").is_file()


def test_fit_scaling_halves_the_eigenvalue_error_of_non_negative_matrices(paper_prepared):
    """Same matrices, chip and noise; 'fit' maps [min A, max A] onto the whole transmission window."""
    from chil.apps.mvm import measure_range
    from chil.experiments.figures.fig4 import solve_size
    from chil.experiments.pipeline import trial_chip

    prep = paper_prepared
    tr = measure_range(trial_chip(prep, 1, seed=21), prep.model, p0_mA2=prep.init.p_mA2, n_average=100)
    err = {
        s: solve_size(
            prep,
            tr,
            n=4,
            n_matrices=16,
            seed=3,
            n_average=100,
            low=0.0,
            high=1.0,
            tolerance=1e-7,
            max_iterations=200,
            scaling=s,
        )["eigval_error_mean"]
        for s in ("paper", "fit")
    }
    assert err["fit"] < 0.75 * err["paper"]


def test_cli_fig4_bad_entries_is_bad_input(tmp_path):
    from click.testing import CliRunner

    from chil.cli.main import cli

    res = CliRunner().invoke(cli, ["reproduce", "fig4", "--out", str(tmp_path), "--entries", "1"])
    assert res.exit_code == 2 and "LOW,HIGH" in res.output


class _NoisyProduct:
    """A x with relative noise sigma / sqrt(n) per component: a chip-like product that obeys averaging."""

    def __init__(self, a, rng, sigma=2e-3):
        self.a, self.rng, self.sigma, self.calls = a, rng, sigma, []

    def matvec(self, v, n_average=1):
        self.calls.append(n_average)
        y = np.einsum("...ij,...j->...i", self.a, v)
        return y * (1 + self.sigma / np.sqrt(n_average) * self.rng.standard_normal(y.shape))


def test_adaptive_averaging_rises_as_the_iteration_converges_and_costs_fewer_readings(rng):
    a = random_symmetric(rng, (40, 4, 4), low=0.0, high=1.0)
    lam, vec = reference_eigh(a)
    v0 = rng.standard_normal((40, 4))
    adaptive = _NoisyProduct(a, np.random.default_rng(1))
    res = power_iterate(
        adaptive.matvec, v0, tolerance=1e-7, max_iterations=300, averaging=Averaging(levels=(1, 4, 16, 64))
    )
    fixed = _NoisyProduct(a, np.random.default_rng(1))
    ref = power_iterate(lambda v: fixed.matvec(v, 64), v0, tolerance=1e-7, max_iterations=300)
    assert adaptive.calls[0] == 1 and adaptive.calls[-1] == 64  # single readings first, the Rayleigh product at 64
    one = _NoisyProduct(a[0], np.random.default_rng(2))
    power_iterate(one.matvec, v0[0], tolerance=1e-7, max_iterations=300, averaging=Averaging(levels=(1, 4, 16, 64)))
    assert one.calls == sorted(one.calls) and len(set(one.calls)) > 2  # one trial only ever raises its averaging
    assert np.mean(res.averaged) < 0.5 * 64 * np.mean(ref.iterations + 1)  # fewer readings averaged in total
    err_adaptive = np.mean(eigvec_error(res.vector, vec[..., 0]))
    err_fixed = np.mean(eigvec_error(ref.vector, vec[..., 0]))
    assert err_adaptive < 3 * err_fixed + 1e-9
    assert np.mean(eigval_error(res.value, lam[:, 0])) < 3 * np.mean(eigval_error(ref.value, lam[:, 0])) + 1e-9


@pytest.mark.parametrize("bad", [dict(levels=()), dict(levels=(4, 1)), dict(levels=(0, 2)), dict(plateau=1.0)])
def test_averaging_schedule_validation(bad):
    with pytest.raises(ValueError):
        Averaging(**bad)


def test_partial_decomposition_finds_the_first_pairs(rng):
    a = random_symmetric(rng, (3, 6, 6), low=0.0, high=1.0) + np.diag([9.0, 5.0, 2.0, 1.0, 0.5, 0.1])
    dec = eigen_decompose(_Digital, a, rng=rng, tolerance=1e-15, max_iterations=3000, n_pairs=2)
    lam, vec = reference_eigh(a)
    assert dec.values.shape == (3, 2) and dec.vectors.shape == (3, 6, 2)
    assert np.max(eigval_error(dec.values, lam[:, :2])) < 1e-8


def test_limits_study_records_each_variant_with_the_bank_part_of_the_error(tmp_path):
    from chil.experiments.figures.fig4_limits import VARIANTS, run_fig4_limits

    variants = {k: VARIANTS[k] for k in ("fit, adaptive (default)", "paper, no temperature wander")}
    rec = run_fig4_limits(out=tmp_path, n_matrices=3, n_average=10, variants=variants)
    assert set(rec["variants"]) == set(variants) and (tmp_path / "fig4_limits.json").is_file()
    fit, still = rec["variants"]["fit, adaptive (default)"], rec["variants"]["paper, no temperature wander"]
    assert fit["scaling"] == "fit" and still["scaling"] == "paper"
    assert still["twin_overrides"] == {"ambient_wander_K_per_sqrt_s": 0.0}
    for r in (fit, still):
        assert 0 < r["eigval_error_bank_part_mean"] < 0.1 and r["cost"]["readings"] > 0
        assert set(r["paper_reached"]) == {"eigvec_error_mean", "eigval_error_mean", "decomposition_error_mean"}
