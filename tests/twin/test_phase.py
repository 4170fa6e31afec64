"""The readings' phase evaluation (twin/phase.py): the heater's phase turned by the temperature's."""

import numpy as np
import pytest

from chil.twin import generated_bank, make_twin
from chil.twin.phase import SERIES_MAX_RAD, rotated


def test_the_series_rotation_equals_the_angle_addition_to_rounding(rng):
    a = rng.uniform(-np.pi, np.pi, 2000)  # small angles: no rounding of a large phase to compare against
    x = rng.uniform(-SERIES_MAX_RAD, SERIES_MAX_RAD, 2000)
    c, s = rotated(cos_rad=np.cos(a), sin_rad=np.sin(a), by_rad=x)
    np.testing.assert_allclose(c, np.cos(a) * np.cos(x) - np.sin(a) * np.sin(x), rtol=0, atol=5e-16)
    np.testing.assert_allclose(s, np.sin(a) * np.cos(x) + np.cos(a) * np.sin(x), rtol=0, atol=5e-16)


def test_a_large_rotation_takes_the_whole_angle_and_needs_it(rng):
    a = rng.uniform(600.0, 700.0, 50)
    x = np.where(np.arange(50) % 2 == 0, 0.3, 0.001)
    c, s = rotated(cos_rad=np.cos(a), sin_rad=np.sin(a), by_rad=x, theta_rad=a)
    far = x > SERIES_MAX_RAD
    np.testing.assert_array_equal(c[far], np.cos(a[far] + x[far]))
    np.testing.assert_allclose(c[~far], np.cos(a[~far] + x[~far]), atol=3e-13)
    np.testing.assert_allclose(s, np.sin(a + x), atol=3e-13)
    with pytest.raises(ValueError, match="theta_rad"):
        rotated(cos_rad=np.cos(a), sin_rad=np.sin(a), by_rad=x)


@pytest.mark.parametrize("delta_T_K", [0.0, 0.02, -0.4, 12.0])
def test_weights_equal_the_resonance_evaluation_to_the_phase_rounding(delta_T_K):
    bank = make_twin(generated_bank(rows=64, cols=16), seed=3).bank  # a bank large enough for the series
    p = np.random.default_rng(4).uniform(0, 30, (64, 16))
    direct = bank.weights_at(bank.resonance_nm(p, delta_T_K))
    np.testing.assert_allclose(bank.weights(p, delta_T_K), direct, rtol=1e-10, atol=1e-12)
