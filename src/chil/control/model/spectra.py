"""Resonance finding in measured through-port spectra."""

from __future__ import annotations

import numpy as np

__all__ = ["find_dips", "nearest_dips", "dip_widths_nm", "track_dip", "robust_line_fit"]


def find_dips(
    wavelength_nm, spectrum, *, max_level: float = 0.6, min_prominence: float = 0.2, min_separation_nm: float = 0.05
) -> np.ndarray:
    """Wavelengths (nm, ascending) of the resonance dips of a through-port spectrum.

    A dip is a minimum below ``max_level`` that stands at least ``min_prominence`` below the
    spectrum on both sides (so that noise between two overlapping resonances is not a dip);
    its position is refined by a parabola through the three samples around the minimum.
    """
    from scipy.signal import find_peaks

    wl = np.asarray(wavelength_nm, dtype=float)
    s = np.asarray(spectrum, dtype=float)
    sm = np.convolve(s, np.ones(5) / 5, mode="same")  # light smoothing against OSA noise
    sm[:2], sm[-2:] = s[:2], s[-2:]
    step = float(np.median(np.diff(wl))) if len(wl) > 1 else 1.0
    idx, _ = find_peaks(
        -sm, height=-max_level, prominence=min_prominence, distance=max(1, int(round(min_separation_nm / step)))
    )
    out = []
    for k in idx:
        if k < 1 or k > len(s) - 2:
            continue
        y0, y1, y2 = sm[k - 1], sm[k], sm[k + 1]
        denom = y0 - 2 * y1 + y2
        shift = 0.5 * (y0 - y2) / denom if denom > 0 else 0.0
        out.append(wl[k] + np.clip(shift, -1, 1) * (wl[k + 1] - wl[k]))
    return np.asarray(out)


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
    out = []
    for d in np.atleast_1d(dips_nm):
        k = int(np.argmin(np.abs(wl - d)))
        half = (1.0 + s[k]) / 2
        lo = k
        while lo > 0 and s[lo] < half:
            lo -= 1
        hi = k
        while hi < len(s) - 1 and s[hi] < half:
            hi += 1
        out.append(wl[hi] - wl[lo])
    return np.asarray(out)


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
