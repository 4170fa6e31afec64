"""Decoding coded heater perturbations into per-ring resonances (the numerics of :mod:`.identify`).

Input: a cold spectrum and 2 B coded spectra of every row (pattern 2b heats the columns whose code
has bit b set, pattern 2b + 1 the others, with a different probe). Work in the log domain, where
the -ln T of the rings of a row add up. For every pattern and wavelength lambda inside a cold dip:

* the common red shift mu of the unheated rings (crosstalk) is the cross-correlation peak of the
  pattern's spectrum with the cold one at small lags, per row;
* a dip that stays is found at lambda + mu; one that moves, at lambda + mu + d (d = the shift the
  model expects, within a tolerance for the spread of tuning efficiencies);
* evidence of a move = (what left lambda + what arrived at lambda + d) / (2 x cold -ln T): 1 for a
  ring that moved, 0 for one that stayed, 1/2 where only part of the dip moved (two rings).

A bit is the vote direct - complement (+1: the column's bit is set, -1: clear). Regions of a row's
cold dips that vote the same way in every bit form one ring (or one order of it); a region with
unclear bits holds several rings that differ in those bits, and takes the columns that are missing
elsewhere in the row and match its clear bits.
"""

from __future__ import annotations

import numpy as np

from chil.control.bringup.identify.decode_assign import (
    agreement_matrix,
    assign_row,
    fsr_estimate,
    moved_dip_nm,
    ring_entry,
    row_segments,
    unexplained_dips,
)
from chil.control.bringup.identify.decode_refine import refine_rings

__all__ = ["decode_rows", "log_absorption", "lag_of_peak", "moved_dip_nm", "single_dip_linewidth_nm"]


def log_absorption(spectra) -> tuple[np.ndarray, float]:
    """-ln T of spectra (P, rows, L), normalised to each row's off-resonance level and floored where noise
    makes T meaningless; and the floor's -ln T."""
    s = np.asarray(spectra, dtype=float)
    base = np.percentile(s, 90, axis=-1, keepdims=True)
    t = s / np.where(base > 0, base, 1.0)
    noise = 1.4826 * np.median(np.abs(np.diff(t[0], axis=-1))) / np.sqrt(2)
    floor = max(0.005, 5.0 * float(noise))
    return -np.log(np.clip(t, floor, None)), float(-np.log(floor))


def lag_of_peak(a0, ab, lags) -> np.ndarray:
    """Per row, the lag (samples, within ``lags``) at which ``ab`` best matches ``a0`` moved red: the peak
    of their cross-correlation (FFT, O(L log L) per row), refined by a parabola."""
    import scipy.fft

    n = a0.shape[-1]
    size = scipy.fft.next_fast_len(2 * n, real=True)
    corr = scipy.fft.irfft(
        np.conj(scipy.fft.rfft(a0, size, axis=-1)) * scipy.fft.rfft(ab, size, axis=-1), size, axis=-1
    )
    lags = np.asarray(lags, dtype=int)
    score = corr[:, lags]
    i = np.argmax(score, axis=-1)
    lo, hi = np.clip(i - 1, 0, len(lags) - 1), np.clip(i + 1, 0, len(lags) - 1)
    r = np.arange(len(i))
    y0, y1, y2 = score[r, lo], score[r, i], score[r, hi]
    den = y0 - 2 * y1 + y2
    frac = np.where((den < 0) & (lo < i) & (hi > i), 0.5 * (y0 - y2) / np.where(den < 0, den, -1.0), 0.0)
    return lags[i] + frac


def _shifted(a, shift_samples) -> np.ndarray:
    """a[row, i + shift[row]] (nearest sample); NaN outside the window."""
    n = a.shape[-1]
    shift = np.broadcast_to(np.asarray(shift_samples, dtype=float), a.shape[:1])
    idx = np.arange(n)[None, :] + np.rint(shift)[:, None].astype(int)
    out = np.take_along_axis(a, np.clip(idx, 0, n - 1), axis=-1)
    return np.where((idx >= 0) & (idx < n), out, np.nan)


def cold_linewidth_nm(grid, spectrum_rows) -> float:
    """Full width at half depth (nm) of the narrow dips of the cold spectra (rows, L): the lower quartile of
    the measured widths, the rings' own line width (merged dips are wider, and common at large spread)."""
    from chil.control.model.spectra import dip_widths_nm, find_dips

    widths = []
    for s in np.asarray(spectrum_rows, dtype=float):
        dips = find_dips(grid, s)
        if len(dips):
            widths.extend(dip_widths_nm(grid, s, dips).tolist())
    widths = [w for w in widths if w > 0]
    return float(np.percentile(widths, 25)) if widths else float("nan")


def single_dip_linewidth_nm(grid, spectrum_rows) -> float:
    """Full width at half depth (nm) of the rings' own dips in the cold spectra (rows, L).

    A dip is taken as one ring's when its width at half depth agrees (within 10 %) with the width its
    steepest flank gives a Lorentzian of its depth (2 x 0.6495 x depth / max slope): two or three rings
    merged into one dip -- common at large fabrication spread -- make it wider at half depth but keep
    the steep outer flanks of single rings. The median over those single dips; where fewer than three
    are single, the median of the flank widths (never above the lower quartile of the half-depth widths,
    which merging only inflates)."""
    s = np.atleast_2d(np.asarray(spectrum_rows, dtype=float))
    parts = [_dip_widths_of_rows(np.asarray(grid, dtype=float), s[i : i + 64]) for i in range(0, len(s), 64)]
    half_nm, flank_nm = (np.concatenate([p[j] for p in parts]) for j in (0, 1))
    if not half_nm.size:
        return float("nan")
    single = np.abs(half_nm / flank_nm - 1.0) < 0.1
    if np.sum(single) >= 3:
        return float(np.median(half_nm[single]))
    return float(min(np.median(flank_nm), np.percentile(half_nm, 25)))


def _dip_widths_of_rows(g, s):
    """(half-depth widths, flank widths) in nm of the dips of rows ``s`` (rows, L) normalised to their 90th
    percentile, for :func:`single_dip_linewidth_nm` (dips with a positive depth, width and flank only)."""
    from chil.control.model.lineshape import LORENTZ_MAX_SLOPE
    from chil.control.model.spectra import below_run, find_dips, nearest_index

    n = g.size
    base = np.percentile(s, 90, axis=-1)
    t = s / np.where(base > 0, base, 1.0)[:, None]
    sm = np.stack([np.convolve(row, np.ones(5) / 5, mode="same") for row in t])
    sm[:, :2], sm[:, -2:] = t[:, :2], t[:, -2:]
    # every row's dips, as indices into the rows laid end to end
    k = np.concatenate([i * n + nearest_index(g, find_dips(g, row)) for i, row in enumerate(t)]).astype(int)
    slope = np.append(np.asarray(np.gradient(sm, float(g[1] - g[0]), axis=-1)).ravel(), 0.0)
    t, sm = t.ravel(), sm.ravel()
    a = 1.0 - sm[k]
    wh = _half_depth_width(np.tile(g, len(s)), t, k, row_length=n)
    lo, hi = below_run(sm, k, 1.0 - 0.1 * a, row_length=n)
    falling = -np.minimum.reduceat(slope, np.stack([lo, k + 1], axis=1).ravel())[::2] if k.size else k
    rising = np.maximum.reduceat(slope, np.stack([k, hi + 1], axis=1).ravel())[::2] if k.size else k
    steepest = np.maximum(falling, rising)
    ok = (wh > 0) & (steepest > 0) & (a > 0)
    return wh[ok], 2.0 * LORENTZ_MAX_SLOPE * a[ok] / steepest[ok]


def _half_depth_width(g, t, k, *, row_length: int | None = None) -> np.ndarray:
    """Full width (nm) at half depth of the dips whose minima are samples ``k`` of ``t`` (unit baseline; with
    ``row_length``, rows laid end to end, ``g`` the wavelength of every sample), the half-depth crossings
    interpolated between samples."""
    from chil.control.model.spectra import below_run

    half = (1.0 + t[k]) / 2
    lo, hi = below_run(t, k, half, row_length=row_length)
    coarse = (lo == hi) | (t[lo] < half) | (t[hi] < half)
    up, down = np.minimum(lo + 1, t.size - 1), np.maximum(hi - 1, 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        left = np.where(t[up] != t[lo], g[lo] + (half - t[lo]) / (t[up] - t[lo]) * (g[up] - g[lo]), g[lo])
        right = np.where(t[down] != t[hi], g[hi] - (half - t[hi]) / (t[down] - t[hi]) * (g[hi] - g[down]), g[hi])
    return np.where(coarse, g[hi] - g[lo], right - left)


def measured_gain(ell, shifts_nm, step, *, low: float = 0.2, high: float = 6.0, mu_max_nm=None) -> float:
    """How far heated rings really moved, relative to ``shifts_nm`` (the model's expectation), from the
    spectra alone: in each pattern the change against the cold spectrum (after the unheated rings'
    common shift) has a departure lobe where a heated ring was and an arrival lobe where it went, so
    the cross-correlation of departures with arrivals peaks at the real shift; pooled over rows and
    patterns on a common axis of lag / expected shift in [``low``, ``high``]. The unheated rings' shift
    is looked for up to ``mu_max_nm`` (per pattern; default 0.15 x the expected shift)."""
    import scipy.fft

    l0 = ell[0]
    g_axis = np.linspace(low, high, 1161)
    total = np.zeros_like(g_axis)
    n = l0.shape[-1]
    size = scipy.fft.next_fast_len(2 * n, real=True)
    shifts_nm = np.asarray(shifts_nm, dtype=float)
    mu_max = 0.15 * shifts_nm if mu_max_nm is None else np.broadcast_to(np.asarray(mu_max_nm, float), shifts_nm.shape)
    for b, d_nm in enumerate(shifts_nm):
        d = d_nm / step
        mu = lag_of_peak(l0, ell[1 + b], np.arange(0, max(3, int(mu_max[b] / step))))
        diff = ell[1 + b] - np.nan_to_num(_shifted(l0, -mu), nan=0.0)
        dep, arr = np.maximum(-diff, 0.0), np.maximum(diff, 0.0)
        corr = scipy.fft.irfft(
            np.conj(scipy.fft.rfft(dep, size, axis=-1)) * scipy.fft.rfft(arr, size, axis=-1), size, axis=-1
        ).sum(axis=0)
        lags = g_axis * d
        ok = lags < n - 1
        total[ok] += np.interp(lags[ok], np.arange(size), corr) / max(float(np.sum(dep * dep)), 1e-12)
    return float(g_axis[int(np.argmax(total))])


def _evidence(ell, shifts_nm, step, fwhm_nm):
    """Move evidence (2 B, rows, L) in [0, 1], its reliability (0, 1/2 or 1: how many of the two spots it
    could use) and the crosstalk shift mu (2 B, rows) in samples."""
    from scipy.ndimage import maximum_filter1d

    l0 = ell[0]
    tol_stay = max(1, int(round(0.3 * fwhm_nm / step)))
    out, rel, mus = [], [], []
    for b, d_nm in enumerate(np.asarray(shifts_nm, dtype=float)):
        lb, d = ell[1 + b], d_nm / step
        mu = lag_of_peak(l0, lb, np.arange(0, max(3, int(0.6 * d))))
        tol_move = tol_stay + max(1, int(round(0.1 * d)))
        stay = _shifted(maximum_filter1d(lb, size=2 * tol_stay + 1, axis=-1, mode="nearest"), mu)
        move = _shifted(maximum_filter1d(lb, size=2 * tol_move + 1, axis=-1, mode="nearest"), mu + d)
        cold_there = _shifted(maximum_filter1d(l0, size=2 * tol_move + 1, axis=-1, mode="nearest"), d)
        dep, arr = l0 - stay, move - cold_there
        # a spot another dip already held (the landing spot) or could move into (the spot left) says
        # nothing in the log domain once the dips saturate: use the other spot alone there
        cold_from = _shifted(maximum_filter1d(l0, size=2 * tol_move + 1, axis=-1, mode="nearest"), -d)
        use_arr = np.isfinite(arr) & (np.nan_to_num(cold_there) < 0.5 * l0)
        use_dep = ~(np.nan_to_num(cold_from) >= 0.5 * l0)
        n = use_arr.astype(float) + use_dep
        e = (np.where(use_dep, dep, 0.0) + np.where(use_arr, np.nan_to_num(arr), 0.0)) / np.maximum(n * l0, 1e-9)
        out.append(np.clip(np.nan_to_num(np.where(n > 0, e, 0.5), nan=0.5), 0.0, 1.0))
        rel.append(n / 2.0)
        mus.append(mu)
    return np.asarray(out), np.asarray(rel), np.asarray(mus)


def decode_rows(
    grid,
    spectra,
    heated,
    *,
    shifts_nm,
    fwhm_nm: float | None = None,
    min_level: float = 0.5,
    clear: float = 0.3,
    mu_max_nm=None,
) -> dict:
    """Decode (1 + 2 B, rows, L) spectra into per-column resonance orders (see the module docstring).

    ``heated`` (2 B, cols) bool: columns heated in each coded pattern; ``shifts_nm`` (2 B,): the shift the
    model expects there (the real one is measured, :func:`measured_gain`); ``fwhm_nm``: the rings' line
    width (default: measured on the cold spectra, :func:`cold_linewidth_nm`). Returns orders_nm
    (rows, cols, K), confidence and depth (rows, cols), the crosstalk shift of unheated rings per
    pattern and row (2 B, rows, nm), the measured shift of heated rings over the model's (``gain``),
    the line width used and the dips no heater moves, per row.
    """
    grid = np.asarray(grid, dtype=float)
    step = float(grid[1] - grid[0])
    heated = np.asarray(heated, dtype=bool)
    spectra = np.asarray(spectra, dtype=float)
    if fwhm_nm is None or not np.isfinite(fwhm_nm):
        fwhm_nm = cold_linewidth_nm(grid, spectra[0])
    if not np.isfinite(fwhm_nm):
        raise RuntimeError("no resonance dip found in the cold spectra; is light reaching the chip?")
    ell, ell_max = log_absorption(spectra)
    g0 = measured_gain(ell, shifts_nm, step, mu_max_nm=mu_max_nm)
    if g0 >= 5.9 or g0 <= 0.21:  # at the edge of the search: the model's shift is far off, search wide
        from chil.control.bringup.identify.decode_refine import measured_gain_wide

        g0 = measured_gain_wide(ell, shifts_nm, step)
    shifts = np.asarray(shifts_nm, dtype=float) * g0
    evidence, rel, mu = _evidence(ell, shifts, step, fwhm_nm)
    # (B, rows, L): +1 moved in the direct pattern, -1 in the complement, each pattern by its reliability
    rd, rc = rel[0::2], rel[1::2]
    vote = np.where(
        rd + rc > 0, (rd * (2 * evidence[0::2] - 1) - rc * (2 * evidence[1::2] - 1)) / np.maximum(rd + rc, 1e-9), 0.0
    )
    trust = (rd + rc) / 2.0
    n_bits = vote.shape[0]
    signs = np.where(heated[0::2].T, 1.0, -1.0)  # (cols, B): +1 where the column moves in the direct pattern
    unclear = (np.abs(vote) <= clear) | (trust < 0.25)
    weight = 1 << np.arange(n_bits)[:, None, None]
    key = np.sum(((vote > 0) & ~unclear) * weight, axis=0) + np.sum(unclear * weight, axis=0) * (1 << n_bits)
    t0 = np.exp(-ell[0])
    min_width, gap = max(2, int(0.2 * fwhm_nm / step)), max(1, int(0.05 * fwhm_nm / step))
    segs = [
        row_segments(
            grid, t0[i], ell[0][i], vote[:, i], trust[:, i], key[i], ell[0][i] > min_level, min_width, gap, clear
        )
        for i in range(len(t0))
    ]
    found = [assign_row(rs, signs) for rs in segs]
    agreements = [agreement_matrix(rs, range(len(rs)), signs) for rs in segs]  # (cols, regions) per row
    fsr = fsr_estimate(segs, found, agreements, 10 * fwhm_nm)
    if not np.isfinite(fsr):  # no cleanly decoded ring showed two orders: the cold spectra's own period
        from chil.control.bringup.identify.decode_refine import fsr_from_autocorrelation

        fsr = fsr_from_autocorrelation(ell[0], step, min_nm=10 * fwhm_nm)
    rings = {
        "found": [
            [
                ring_entry(rs, f, signs[j], fsr, fwhm_nm, ell_max, agreement=agree[j]) if f is not None else None
                for j, f in enumerate(row)
            ]
            for rs, row, agree in zip(segs, found, agreements, strict=True)
        ]
    }
    gain = refine_rings(grid, ell, heated, shifts, mu * step, rings, fwhm_nm=fwhm_nm, ell_max=ell_max, fsr=fsr)
    cols = heated.shape[1]
    n_max = max([len(r["orders"]) for row in rings["found"] for r in row if r] + [1])
    orders = np.full((len(t0), cols, n_max), np.nan)
    conf, depth = np.zeros((len(t0), cols)), np.full((len(t0), cols), np.nan)
    ring_gain = np.full((len(t0), cols), np.nan)
    stayed = np.full((len(t0), cols, len(heated)), np.nan)
    for i, row in enumerate(rings["found"]):
        for j, r in enumerate(row):
            if r:
                orders[i, j, : len(r["orders"])] = sorted(r["orders"])
                conf[i, j], depth[i, j] = r["confidence"], r["depth"]
                ring_gain[i, j] = r.get("gain", np.nan)
                stayed[i, j] = r.get("stayed", np.nan)
    unassigned = unexplained_dips(segs, orders, fsr, fwhm_nm, ell_max)
    return {
        "orders_nm": orders,
        "confidence": conf,
        "depth": depth,
        "stay_shift_nm": mu * step,
        "gain": gain * g0,
        "ring_gain": ring_gain * g0,
        "stayed_nm": stayed,
        "unassigned_nm": unassigned,
        "fwhm_nm": float(fwhm_nm),
    }
