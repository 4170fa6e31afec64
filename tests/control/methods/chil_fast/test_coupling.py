"""The crosstalk operator learned from steps (chil_fast/coupling.py): features, FFT product, fit, solve."""

import numpy as np
import pytest

from chil.control.methods.chil_fast import coupling as C


def _brute_box(x, r):
    rows, cols = x.shape[-2:]
    out = np.zeros_like(x)
    for i in range(rows):
        for j in range(cols):
            out[..., i, j] = x[..., max(0, i - r) : i + r + 1, max(0, j - r) : j + r + 1].sum(axis=(-2, -1))
    return out


def test_box_sums_match_brute_force(rng):
    x = rng.normal(size=(2, 9, 5))
    out = np.empty((4,) + x.shape)
    C._box_sums_into(out, x, (1, 2, 4, 9))
    for k, r in enumerate((1, 2, 4, 9)):
        np.testing.assert_allclose(out[k], _brute_box(x, r), atol=1e-12)


@pytest.mark.parametrize("shape,coarse", [((3, 7, 5), False), ((2, 4, 4), True), ((9, 1), False), ((1, 6), False)])
def test_fft_product_equals_the_sum_of_features(rng, shape, coarse):
    x = rng.normal(size=shape)
    rows, cols = shape[-2:]
    k = C.Coupling(
        coef=rng.normal(size=shape[:-2] + (C.n_features(rows, cols, coarse=coarse),)),
        gain=np.ones(shape[:-2]),
        coarse=coarse,
    )
    direct = np.einsum("m...ij,...m->...ij", C.coupling_features(x, coarse=coarse), k.coef)
    np.testing.assert_allclose(k.apply(x), direct, atol=1e-12)


def test_kernel_is_symmetric_and_zero_at_the_centre(rng):
    image = C.kernel_image(rng.uniform(size=C.n_features(6, 5, coarse=False)), 6, 5, coarse=False)
    assert image[5, 4] == 0.0
    np.testing.assert_array_equal(image, image[::-1, ::-1])


def test_small_banks_use_the_coarse_operator():
    assert C.is_coarse(4, 4) and not C.is_coarse(8, 8) and not C.is_coarse(64, 16)


@pytest.mark.parametrize("spread", [0.0, 0.03])
def test_fit_recovers_a_translation_invariant_crosstalk_from_one_step(rng, spread):
    rows, cols = 32, 16
    truth = C.Coupling(
        coef=np.array([0.012, 0.010, 0.008, 0.007, 0.005, 0.003, 0.001, 0.0003, 0.0]), gain=np.array(0.025)
    )
    assert truth.coef.size == C.n_features(rows, cols, coarse=False)
    gains = 0.025 * (1 + spread * rng.standard_normal((rows, cols)))  # rings differ: the fit sees a common gain
    dp = -rng.uniform(0, 8, (rows, cols))  # a first step: every ring cools by a random amount
    dd = gains * (dp + truth.apply(dp)) + 2e-4 * rng.standard_normal((rows, cols))
    fit = C.fit_coupling([(dp, dd, np.full((rows, cols), 1 / 2e-4**2))], prior_gain=0.024)
    assert fit.gain == pytest.approx(0.025, rel=0.02)
    heat = truth.apply(dp)
    if spread == 0:
        np.testing.assert_allclose(fit.coef[:6], truth.coef[:6], atol=1e-3)
    assert np.sqrt(np.mean((fit.apply(dp) - heat) ** 2)) < (0.01 + 2 * spread) * np.sqrt(np.mean(heat**2))


def test_tiny_steps_leave_the_prior_physical(rng):
    dp = 1e-4 * rng.standard_normal((8, 8))
    dd = 0.2 * rng.standard_normal((8, 8))  # nonsense: noise far larger than what the step can explain
    fit = C.fit_coupling([(dp, dd, np.full((8, 8), 1 / 2e-4**2))], prior_gain=0.025)
    assert np.all(fit.coef >= 0) and np.all(fit.coef <= 0.25)
    assert 0.25 * 0.025 <= fit.gain <= 4 * 0.025


def test_solve_gives_the_coupled_step_and_honours_fixed_rings(rng):
    rows, cols = 16, 8
    k = C.Coupling(coef=np.array([0.02, 0.015, 0.01, 0.01, 0.006, 0.003, 0.001]), gain=np.array(0.025))
    gains = np.full((rows, cols), 0.025)
    rhs = rng.uniform(-0.1, 0.1, (rows, cols))
    x = C.solve_coupled(rhs, gains, k, tol=1e-10, max_iter=200)
    np.testing.assert_allclose(gains * (x + k.apply(x)), rhs, atol=1e-9)
    fixed = np.zeros((rows, cols), bool)
    fixed[3, 2] = True
    x = C.solve_coupled(rhs, gains, k, fixed=fixed, fixed_step=np.full((rows, cols), -1.5), tol=1e-10, max_iter=200)
    assert x[3, 2] == -1.5
    np.testing.assert_allclose((gains * (x + k.apply(x)))[~fixed], rhs[~fixed], atol=1e-9)


def test_ring_gains_shrink_towards_the_common_gain_for_rings_that_did_not_move():
    k = C.Coupling(coef=np.zeros(2), gain=np.array(0.025), coarse=True)
    dp = np.array([[4.0, 0.0]])
    dd = np.array([[0.12, 0.0]])  # ring 0 moved 0.03 nm/mA^2, ring 1 did not move
    num, den = C.gain_sums(dp, dd, np.ones((1, 2)), k)
    a = C.ring_gains(num, den, k, prior_mA2=1.0)
    assert a[0, 0] == pytest.approx((0.12 * 4 + 0.025) / 17) and a[0, 1] == pytest.approx(0.025)
