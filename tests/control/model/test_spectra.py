"""Dip finding helpers: the vectorised walks and nearest samples against their loop definitions."""

import numpy as np

from chil.control.model.spectra import below_run, dip_widths_nm, find_dips, nearest_index


def _walk_by_loop(s, k, level):
    lo = hi = k
    while lo > 0 and s[lo] < level:
        lo -= 1
    while hi < len(s) - 1 and s[hi] < level:
        hi += 1
    return lo, hi


def test_below_run_is_the_walk_out_of_the_run_below_the_level():
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 50, 300):
        s = np.cumsum(rng.normal(0, 0.2, n))  # long runs, and runs that reach either end
        k = rng.integers(0, n, 40)
        level = rng.normal(0, 1.0, 40)
        level[::7] = np.nan  # NaN: not below, the walk stops where it starts
        lo, hi = below_run(s, k, level, window=4)  # a small window: walks over several windows
        for i in range(40):
            assert (lo[i], hi[i]) == _walk_by_loop(s, int(k[i]), level[i])


def test_nearest_index_is_argmin_of_the_distance_first_of_ties_nan_to_zero():
    grid = np.array([0.0, 1.0, 2.0, 2.5, 4.0])
    values = np.array([-3.0, 0.5, 1.6, 2.25, 3.9, 9.0, np.nan])
    expect = [int(np.argmin(np.abs(grid - v))) for v in values]
    assert nearest_index(grid, values).tolist() == expect == [0, 0, 2, 2, 4, 4, 0]
    assert nearest_index([1.0], [5.0]).tolist() == [0]


def test_dip_widths_of_lorentzian_dips_are_their_full_width_at_half_depth():
    grid = np.arange(1549.0, 1551.0, 0.001)
    fwhm = 0.05
    s = 1.0 - 0.8 / (1.0 + ((grid - 1549.6) / (fwhm / 2)) ** 2) - 0.8 / (1.0 + ((grid - 1550.4) / (fwhm / 2)) ** 2)
    dips = find_dips(grid, s)
    np.testing.assert_allclose(dips, [1549.6, 1550.4], atol=1e-4)
    np.testing.assert_allclose(dip_widths_nm(grid, s, dips), fwhm, atol=2.5e-3)


def test_find_dips_agrees_with_scipys_peak_search_on_plateaus_close_minima_and_noise():
    """The array search of the dip minima is scipy's find_peaks where it is used, and scipy's where it is not."""
    from scipy.signal import find_peaks

    from chil.control.model.spectra import _dip_minima

    rng = np.random.default_rng(3)
    for n in (3, 8, 60, 400):
        for _ in range(200):
            x = -rng.uniform(0, 1, n)
            if rng.uniform() < 0.3:
                x = np.round(x, 1)  # plateaus and equal maxima
            d = int(rng.integers(1, 6))
            want = find_peaks(x, height=-0.6, prominence=0.2, distance=d)[0]
            np.testing.assert_array_equal(_dip_minima(x, height=-0.6, prominence=0.2, distance=d), want)
