"""Resonance finding in measured through-port spectra."""

from __future__ import annotations

import numpy as np

__all__ = ["find_dips", "nearest_dips", "dip_widths_nm", "nearest_index", "below_run", "track_dip", "robust_line_fit"]


def find_dips(
    wavelength_nm, spectrum, *, max_level: float = 0.6, min_prominence: float = 0.2, min_separation_nm: float = 0.05
) -> np.ndarray:
    """Wavelengths (nm, ascending) of the resonance dips of a through-port spectrum.

    A dip is a minimum below ``max_level`` that stands at least ``min_prominence`` below the
    spectrum on both sides (so that noise between two overlapping resonances is not a dip);
    its position is refined by a parabola through the three samples around the minimum.
    """
    wl = np.asarray(wavelength_nm, dtype=float)
    s = np.asarray(spectrum, dtype=float)
    sm = np.convolve(s, np.ones(5) / 5, mode="same")  # light smoothing against OSA noise
    sm[:2], sm[-2:] = s[:2], s[-2:]
    idx = _dip_minima(-sm, height=-max_level, prominence=min_prominence, distance=_samples(wl, min_separation_nm))
    idx = idx[(idx >= 1) & (idx <= len(s) - 2)]
    y0, y1, y2 = sm[idx - 1], sm[idx], sm[idx + 1]
    denom = y0 - 2 * y1 + y2
    shift = np.divide(0.5 * (y0 - y2), denom, out=np.zeros(idx.size), where=denom > 0)
    return wl[idx] + np.clip(shift, -1, 1) * (wl[idx + 1] - wl[idx])


def _dip_minima(x, *, height: float, prominence: float, distance: int) -> np.ndarray:
    """``scipy.signal.find_peaks(x, height=, prominence=, distance=)``'s peaks, found with array operations where
    that is the same thing: no two neighbouring samples equal (no plateaus) and no two high-enough maxima closer
    than ``distance`` (the separation rule then removes none); otherwise scipy's search itself. The prominences
    are scipy's (``peak_prominences``) in either case."""
    from scipy.signal import find_peaks, peak_prominences

    x = np.ascontiguousarray(x, dtype=float)
    if x.size < 3 or np.any(x[1:] == x[:-1]):
        return find_peaks(x, height=height, prominence=prominence, distance=distance)[0]
    mid = x[1:-1]
    peaks = np.flatnonzero((x[:-2] < mid) & (mid > x[2:]) & (height <= mid)) + 1
    if peaks.size > 1 and distance > 1 and np.min(np.diff(peaks)) < distance:
        return find_peaks(x, height=height, prominence=prominence, distance=distance)[0]
    return peaks[prominence <= peak_prominences(x, peaks)[0]] if peaks.size else peaks


def _samples(wl, separation_nm: float) -> int:
    """How many samples of the median step of ``wl`` make ``separation_nm`` (at least 1). The median step is
    looked for only when the smallest and the largest step round to different counts (a non-uniform grid)."""
    if len(wl) < 2:
        return max(1, int(round(separation_nm)))
    d = np.diff(wl)
    if d.min() > 0:  # an ascending grid: the count of its median step lies between these
        fine, coarse = (max(1, int(round(separation_nm / float(v)))) for v in (d.min(), d.max()))
        if fine == coarse:
            return fine
    return max(1, int(round(separation_nm / float(np.median(d)))))


def nearest_dips(dips_nm, predicted_nm, *, window_nm: float) -> np.ndarray:
    """For each predicted resonance, the nearest dip within ``window_nm`` (NaN where there is none)."""
    dips = np.asarray(dips_nm, dtype=float)
    predicted = np.asarray(predicted_nm, dtype=float)
    if dips.size == 0:
        return np.full(predicted.shape, np.nan)
    k = np.argmin(np.abs(dips[None, :] - predicted[:, None]), axis=1)
    return np.where(np.abs(dips[k] - predicted) <= window_nm, dips[k], np.nan)


def dip_widths_nm(wavelength_nm, spectrum, dips_nm) -> np.ndarray:
    """Full width (nm) of each dip at half its depth below the unit baseline.

    Two resonances closer than their linewidth merge into one dip that is wider than a
    single ring's; the width tells them apart.
    """
    wl = np.asarray(wavelength_nm, dtype=float)
    s = np.asarray(spectrum, dtype=float)
    k = nearest_index(wl, np.atleast_1d(dips_nm))
    lo, hi = below_run(s, k, (1.0 + s[k]) / 2)
    return wl[hi] - wl[lo]


def nearest_index(grid, values) -> np.ndarray:
    """Index of the sample of an ascending ``grid`` nearest each of ``values`` (the first of two equally near,
    and 0 for NaN: as ``np.argmin(np.abs(grid - v))``)."""
    g = np.asarray(grid, dtype=float)
    v = np.asarray(values, dtype=float)
    if g.size < 2:
        return np.zeros(v.shape, dtype=int)
    i = np.clip(np.searchsorted(g, v), 1, g.size - 1)
    k = np.where(np.abs(g[i - 1] - v) <= np.abs(g[i] - v), i - 1, i)
    return np.where(np.isnan(v), 0, k)


def below_run(s, k, level, *, window: int = 64, row_length: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Ends (lo, hi) of the run of samples of ``s`` below ``level`` (one per index) around the indices ``k``:
    walking out from k while s < level, down to 0 and up to len(s) - 1 at most (lo = k or hi = k where
    s[k] itself is not below). Looked for ``window`` samples at a time, all indices at once. With ``row_length``,
    ``s`` is rows of that length one after the other and each walk stays within the row of its index."""
    s = np.asarray(s, dtype=float)
    k = np.asarray(k, dtype=int)
    level = np.broadcast_to(np.asarray(level, dtype=float), k.shape)
    first = np.zeros(k.shape, dtype=int) if row_length is None else k - k % row_length
    last = np.full(k.shape, s.size - 1) if row_length is None else first + row_length - 1
    return _walk(s, k, level, first, -1, window), _walk(s, k, level, last, 1, window)


def _walk(s, k, level, end, direction: int, window: int) -> np.ndarray:
    out = end.copy()
    todo, start = np.flatnonzero(k != end), k.copy()
    while todo.size:
        j = start[todo, None] + direction * np.arange(window)
        stop_at = end[todo, None]
        inside = j > stop_at if direction < 0 else j < stop_at  # the walk stops at the end whatever s is there
        stop = inside & ~(s[np.clip(j, 0, s.size - 1)] < level[todo, None])
        found = stop.any(axis=1)
        out[todo[found]] = j[found, np.argmax(stop[found], axis=1)]
        more = ~found & inside[:, -1]
        start[todo[more]] = j[more, -1] + direction
        todo = todo[more]
    return out


def track_dip(wavelength_nm, spectra, *, max_jump_nm: float = 0.15, edge_nm: float = 0.2) -> np.ndarray:
    """Follow the one dip that moves through a sequence of spectra (a heater sweep).

    At the first step the moving dip is the one next to where the spectrum changed most;
    afterwards the nearest dip to a linear prediction is taken. Returns the dip
    wavelength per spectrum (NaN where it could not be followed).
    """
    wl = np.asarray(wavelength_nm, dtype=float)
    # a resonance entering or leaving the window at its edges is not the one being tuned
    inside = lambda d: d[(d > wl[0] + edge_nm) & (d < wl[-1] - edge_nm)]  # noqa: E731
    dips = [inside(find_dips(wl, s)) for s in spectra]
    pos = np.full(len(spectra), np.nan)
    if len(spectra) < 2 or len(dips[0]) == 0 or len(dips[1]) == 0:
        return pos
    # the tuned ring is where the spectrum changed most between the first two sweep points
    change = np.abs(np.convolve(np.asarray(spectra[1]) - np.asarray(spectra[0]), np.ones(9) / 9, mode="same"))
    where = wl[int(np.argmax(change))]
    pos[1] = dips[1][int(np.argmin(np.abs(dips[1] - where)))]
    if abs(pos[1] - where) > max_jump_nm:
        pos[1] = np.nan
        return pos
    k0 = int(np.argmin(np.abs(dips[0] - where)))
    # at the first point the dip may still be merged with a neighbour's: then leave it out
    pos[0] = dips[0][k0] if abs(dips[0][k0] - where) <= max_jump_nm else np.nan
    for s in range(2, len(spectra)):
        if len(dips[s]) == 0 or not np.isfinite(pos[s - 1]):
            continue
        prev = pos[s - 2] if np.isfinite(pos[s - 2]) else pos[s - 1]
        guess = 2 * pos[s - 1] - prev  # linear prediction (no step known yet: stay)
        k = int(np.argmin(np.abs(dips[s] - guess)))
        if abs(dips[s][k] - guess) < max_jump_nm:
            pos[s] = dips[s][k]
    return pos


def robust_line_fit(x, y, *, n_sigma: float = 3.0):
    """Least-squares line with one pass of outlier rejection (median absolute deviation)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(y)
    slope, icpt = np.polyfit(x[ok], y[ok], 1)
    resid = y - (slope * x + icpt)
    mad = np.median(np.abs(resid[ok])) * 1.4826 + 1e-12
    ok &= np.abs(resid) <= n_sigma * mad
    if ok.sum() >= 3:
        slope, icpt = np.polyfit(x[ok], y[ok], 1)
    return float(slope), float(icpt), ok
