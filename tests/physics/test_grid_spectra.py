"""The angle-addition spectra of chil.physics.grid_spectra against the add-drop formula sample by sample."""

import numpy as np
import pytest

from chil.physics import ring as ringphys
from chil.physics.grid_spectra import through_product_on_grid, uniform_step_nm


def _direct(r1, r2, a, res, fsr, grid):
    phi = ringphys.round_trip_phase(wavelength_nm=grid, resonance_nm=res[..., None], fsr_nm=fsr[..., None])
    return np.prod(ringphys.through_power(r1=r1[..., None], r2=r2[..., None], a=a[..., None], phi=phi), axis=-2)


@pytest.mark.parametrize("points", [1, 2, 7, 64, 1001, 3500])
def test_the_product_on_a_uniform_grid_equals_the_formula_sample_by_sample(points):
    rng = np.random.default_rng(points)
    shape = (3, 5, 8)  # trials, rows, rings of a row
    res = rng.uniform(1545.0, 1555.0, shape)
    fsr = rng.uniform(8.0, 12.0, shape)
    r1, r2 = rng.uniform(0.9, 0.99, shape), rng.uniform(0.9, 0.99, shape)
    a = rng.uniform(0.98, 0.999, shape)
    start, step = 1540.3, 0.002 * 3500 / points
    grid = start + step * np.arange(points)
    got = through_product_on_grid(
        r1=r1, r2=r2, a=a, resonance_nm=res, fsr_nm=fsr, start_nm=start, step_nm=step, points=points
    )
    assert got.shape == (3, 5, points)
    np.testing.assert_allclose(got, _direct(r1, r2, a, res, fsr, grid), rtol=1e-9, atol=1e-12)
    assert np.all((got >= 0) & (got <= 1))


def test_scalar_coefficients_broadcast_against_the_resonances():
    res = np.array([[1550.0, 1551.3]])
    got = through_product_on_grid(
        r1=0.97, r2=0.97, a=0.99, resonance_nm=res, fsr_nm=10.0, start_nm=1549, step_nm=0.01, points=301
    )
    grid = 1549 + 0.01 * np.arange(301)
    full = np.full(res.shape, 1.0)
    np.testing.assert_allclose(got, _direct(0.97 * full, 0.97 * full, 0.99 * full, res, 10.0 * full, grid), atol=1e-12)
    assert got[0, 100] == pytest.approx(float(np.min(got)), abs=1e-3)  # the deeper dip sits at 1550 nm


def test_a_grid_is_uniform_only_when_every_sample_sits_on_start_plus_k_step():
    assert uniform_step_nm(np.arange(1540.0, 1550.0, 0.002)) == pytest.approx(0.002)
    assert uniform_step_nm(np.linspace(1540.0, 1550.0, 11)) == pytest.approx(1.0)
    bent = np.linspace(1540.0, 1550.0, 11)
    bent[5] += 1e-6
    assert uniform_step_nm(bent) is None
    assert uniform_step_nm([1550.0]) is None and uniform_step_nm([2.0, 1.0]) is None
    assert uniform_step_nm(np.zeros((2, 3))) is None
