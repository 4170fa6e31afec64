"""Ring identification in two coded sweeps: every column's heater at its own level (the default of :mod:`.identify`).

The binary codes of :mod:`.identify` heat half of the columns by one probe per pattern and need 2 B of them
(B ~ log2(cols) + 1). Here each pattern heats column j by a *level* L_pj (0, 1, 2, ...) times one probe, so a
ring of column j moves by its own level's shift in every pattern: P patterns of L levels tell L^P - 1 columns
apart (:func:`level_codes`: two patterns for up to 24 columns, a column's code never all zeros). Up to 8
columns each column is heated in one pattern only (its code (l, 0) or (0, l)), so every pattern leaves half of
the rings where they were and measures the crosstalk they feel.

Decoding (:func:`decode_levels`), in -ln T (the rings of a row add up), every row at once:

1. the crosstalk shift of the rings a pattern leaves unheated: the cross-correlation of the pattern with the
   cold spectrum at small lags, per row; the shift per level: the one at which the columns' hypotheses below
   explain the most absorption (a gain over the expected shift, from a few rows);
2. per column j and wavelength c, the evidence that a ring of column j sits at c: the least of the cold
   absorption at c and, in every pattern, the absorption where that ring would be (c plus its level's shift
   plus the crosstalk shift, within a tolerance for the spread of tuning efficiencies) -- a ring is where it
   shows in every spectrum;
3. per column, the strongest such place (and its other resonance orders one FSR away), checked against the
   row's forward model (:mod:`.levels_fit`): rings whose absorption in some spectrum is claimed by another
   place are moved where the row's spectra are explained best; rings that share a cold dip are placed by a
   joint fit of every spectrum (:func:`.blobfit.fit_merged_rings`).
"""

from __future__ import annotations

import numpy as np

from chil.control.bringup.identify.decode import lag_of_peak, log_absorption

__all__ = ["level_codes", "level_patterns", "decode_levels", "choose_level_shift"]

#: Highest level of a pattern: the probe of the highest level is at most 0.8 P_max.
MAX_LEVEL = 4


def level_codes(cols: int) -> np.ndarray:
    """(P, cols) integer levels: column j's heater is at ``codes[p, j]`` probes in pattern p.

    Up to 2 x ``MAX_LEVEL`` columns: two patterns, column j heated in pattern j % 2 only at level j // 2 + 1
    (neighbouring columns in different patterns). Beyond: the fewest patterns P with (MAX_LEVEL + 1)^P - 1 >= cols,
    every code distinct and never all zeros, neighbouring columns' codes far apart."""
    if cols < 1:
        raise ValueError(f"cols must be >= 1, got {cols}")
    if cols == 1:
        return np.ones((1, 1), dtype=int)
    if cols <= 2 * MAX_LEVEL:
        codes = np.zeros((2, cols), dtype=int)
        codes[np.arange(cols) % 2, np.arange(cols)] = np.arange(cols) // 2 + 1
        return codes
    n = MAX_LEVEL + 1
    p = 2
    while n**p - 1 < cols:
        p += 1
    pool = np.array(np.unravel_index(np.arange(1, n**p), (n,) * p))  # (P, n^P - 1), never all zeros
    pool = pool[:, np.argsort(pool.max(axis=0) * 100 + pool.sum(axis=0), kind="stable")][:, : max(cols, 1)]
    # neighbouring columns (the rings most often confused) get codes that differ the most
    order = [0]
    left = list(range(1, pool.shape[1]))
    while left:
        last = pool[:, order[-1]]
        k = max(left, key=lambda c: (int(np.sum(np.abs(pool[:, c] - last))), -c))
        order.append(k)
        left.remove(k)
    return pool[:, order]


def level_patterns(cols: int, probe_mA2: float) -> tuple[np.ndarray, np.ndarray]:
    """(1 + P, cols) heater powers (mA^2): the cold pattern, then every coded one (level x ``probe_mA2``); and the
    codes (P, cols)."""
    codes = level_codes(cols)
    return np.vstack([np.zeros((1, cols)), codes * float(probe_mA2)]), codes


def choose_level_shift(l0_rows, step_nm: float, fwhm_nm: float, levels: int) -> float:
    """The shift per level (nm): from 2.2 to 3.5 line widths, where the cold spectra hold the fewest pairs of dips
    one, two, ... levels apart (their autocorrelation summed over rows), so that a moved dip seldom lands on
    another ring's."""
    import scipy.fft

    x = np.asarray(l0_rows, dtype=float)
    n = x.shape[-1]
    size = scipy.fft.next_fast_len(2 * n, real=True)
    f = scipy.fft.rfft(x - x.mean(axis=-1, keepdims=True), size, axis=-1)
    corr = scipy.fft.irfft(f * np.conj(f), size, axis=-1).sum(axis=0)[:n]
    at = lambda d: float(np.interp(d / step_nm, np.arange(n), corr))  # noqa: E731
    options = np.linspace(2.2, 3.5, 14) * fwhm_nm
    cost = [
        sum(max(at(ell * d + e * fwhm_nm) for e in (-0.3, 0.0, 0.3)) for ell in range(1, levels + 1)) for d in options
    ]
    return float(options[int(np.argmin(cost))])


def level_probes(
    cols: int, l0_rows, *, step_nm: float, fwhm_nm: float, per_mA2: float, p_cap_mA2: float, shift_nm=None
) -> tuple[np.ndarray, np.ndarray, float]:
    """The level sweeps' (patterns (1 + P, cols) in mA^2, the first all zero; codes (P, cols); the probe per level
    in mA^2): the shift per level ``shift_nm`` (default :func:`choose_level_shift` on the cold spectra's
    -ln T ``l0_rows``) over the expected shift ``per_mA2`` (nm/mA^2), the highest level within ``p_cap_mA2``."""
    top = int(level_codes(cols).max())
    d1 = float(shift_nm) if shift_nm is not None else choose_level_shift(l0_rows, step_nm, fwhm_nm, top)
    probe = min(d1 / per_mA2, p_cap_mA2 / top)
    patterns, codes = level_patterns(cols, probe)
    return patterns, codes, probe


def _shift_rows(a, shift_samples) -> np.ndarray:
    """a[..., row, i + shift[row]] (shift per row, nearest sample; -inf outside the window)."""
    n = a.shape[-1]
    idx = np.arange(n)[None, :] + np.rint(np.asarray(shift_samples, dtype=float))[:, None].astype(int)
    out = np.take_along_axis(a, np.clip(idx, 0, n - 1), axis=-1)
    return np.where((idx >= 0) & (idx < n), out, -np.inf)


def evidence(ell, codes, shift_nm: float, mu_nm, step_nm: float, tol_nm) -> np.ndarray:
    """(cols, rows, L): per column and cold wavelength, the least absorption over the cold spectrum and every
    pattern at the place a ring of that column would be there (step 2 of the module docstring)."""
    from scipy.ndimage import maximum_filter1d

    n_p, cols = codes.shape
    out = np.empty((cols,) + ell.shape[1:])
    cache: dict = {}
    for j in range(cols):
        e = ell[0].copy()
        for p in range(n_p):
            lvl = int(codes[p, j])
            key = (p, lvl)
            if key not in cache:
                half = max(1, int(round((tol_nm + 0.06 * lvl * shift_nm) / step_nm)))
                wide = maximum_filter1d(ell[1 + p], size=2 * half + 1, axis=-1, mode="nearest")
                cache[key] = _shift_rows(wide, (lvl * shift_nm + mu_nm[p]) / step_nm)
            e = np.minimum(e, cache[key])
        out[j] = e
    return out


def _smooth_rows(mu_nm, half: int = 8) -> np.ndarray:
    """A pattern's crosstalk shift per row, as the median of the rows around it (``half`` on each side): the heat
    of a pattern reaches neighbouring rows alike, and one row's correlation peak can be another dip's."""
    mu = np.asarray(mu_nm, dtype=float)
    n = mu.size
    if n <= 2 * half + 1:
        return np.full(n, float(np.median(mu)))
    from numpy.lib.stride_tricks import sliding_window_view

    padded = np.pad(mu, half, mode="edge")
    return np.median(sliding_window_view(padded, 2 * half + 1), axis=-1)


def _gain(ell, codes, shift_nm, mu_nm, step_nm, tol_nm, rows, options) -> float:
    """The gain (measured over expected shift per level) whose hypotheses explain the most absorption on ``rows``."""
    sub = ell[:, rows]
    mu = [m[rows] for m in mu_nm]
    best = [float(np.sum(np.max(evidence(sub, codes, g * shift_nm, mu, step_nm, tol_nm), axis=-1))) for g in options]
    return float(options[int(np.argmax(best))])


def decode_levels(grid, spectra, codes, *, shift_nm: float, fwhm_nm: float, mu_max_nm: float, gain_range=(0.3, 3.0)):
    """Decode (1 + P, rows, L) spectra -- cold, then the level-coded patterns ``codes`` (P, cols) -- into every
    ring's resonance orders (see the module docstring). ``shift_nm``: the shift per level the model expects (the
    real one is measured); ``mu_max_nm``: the largest crosstalk shift looked for. Returns the dict
    :func:`chil.control.bringup.identify.identify._ring_map` reads (as :func:`.decode.decode_rows`)."""
    from chil.control.bringup.identify import levels_fit
    from chil.control.bringup.identify.decode_refine import fsr_from_autocorrelation

    grid = np.asarray(grid, dtype=float)
    spectra = np.asarray(spectra, dtype=float)
    step = float(grid[1] - grid[0])
    codes = np.asarray(codes, dtype=int)
    ell, ell_max = log_absorption(spectra)
    n_p, cols = codes.shape
    rows = ell.shape[1]
    tol = 0.3 * fwhm_nm
    lags = np.arange(0, max(3, int(mu_max_nm / step)))
    mu = [_smooth_rows(lag_of_peak(ell[0], ell[1 + p], lags) * step) for p in range(n_p)]  # (rows,) per pattern
    sample = np.argsort(-np.sum(ell[0] > 0.5 * ell_max, axis=-1), kind="stable")[: min(rows, 24)]
    coarse = np.geomspace(float(gain_range[0]), float(gain_range[1]), 31)
    g = _gain(ell, codes, shift_nm, mu, step, tol, sample, coarse)
    g = _gain(ell, codes, shift_nm, mu, step, tol, sample, g * np.linspace(0.93, 1.07, 15))
    shift = g * shift_nm
    ev = evidence(ell, codes, shift, mu, step, tol)  # (cols, rows, L)
    fsr = fsr_from_autocorrelation(ell[0], step, min_nm=10 * fwhm_nm)
    found = levels_fit.place_rings(grid, ell, ev, codes, shift, mu, fwhm_nm=fwhm_nm, ell_max=ell_max, fsr_nm=fsr)
    fit = levels_fit.refine(grid, ell, codes, shift, mu, found, fwhm_nm=fwhm_nm, ell_max=ell_max, fsr_nm=fsr)
    return {
        **fit,
        "stay_shift_nm": np.asarray(mu),
        "gain": g * fit["gain"],
        "ring_gain": g * fit["ring_gain"],
        "fwhm_nm": float(fwhm_nm),
    }
