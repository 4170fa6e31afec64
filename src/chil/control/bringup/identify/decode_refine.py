"""After the code decoding (:mod:`.decode`): measured shifts and the positions of rings that share dips.

``refine_rings`` takes the decoder's rings of every row and

1. measures how far heated rings really moved (each isolated ring's own ratio is kept: its heater's
   tuning efficiency relative to the others);
2. places rings that share a cold dip from where they went when heated alone;
3. fits every group of rings closer than two line widths jointly to all coded spectra
   (:func:`chil.control.bringup.identify.blobfit.fit_merged_rings`);
4. looks for columns no region was assigned to in what the found rings leave unexplained;
5. checks every ring decoded with low confidence against the row's forward model
   (:func:`chil.control.bringup.identify.blobfit.reassign_row`).
"""

from __future__ import annotations

import numpy as np

from chil.control.bringup.identify.decode_assign import moved_dip_nm

__all__ = ["refine_rings"]


def refine_rings(grid, ell, heated, shifts_nm, mu_nm, rings, *, fwhm_nm: float, ell_max: float, fsr: float) -> float:
    """Refine ``rings`` in place (steps 1-5 of the module docstring); returns the measured shift over
    ``shifts_nm`` (median)."""
    gain = _gain(grid, ell, heated, shifts_nm, mu_nm, rings, fwhm_nm)
    _refine_positions(grid, ell, heated, shifts_nm, mu_nm, rings, gain, fwhm_nm)
    _fit_shared(grid, ell, heated, gain * shifts_nm, mu_nm, rings, fwhm_nm, ell_max)
    _find_missing(grid, ell, heated, gain * shifts_nm, mu_nm, rings, fwhm_nm, ell_max, fsr)
    _check_assignments(grid, ell, heated, gain * shifts_nm, mu_nm, rings, fwhm_nm, ell_max, fsr)
    _stayed_shifts(grid, ell, heated, mu_nm, rings, fwhm_nm)
    return gain


def _stayed_shifts(grid, ell, heated, mu_nm, rings, fwhm_nm) -> None:
    """Per isolated ring, its own red shift in every pattern that does not heat it (the crosstalk it
    feels, which depends on where it sits on the die): ``r["stayed"]`` (2 B,), NaN where heated."""
    for i, row in enumerate(rings["found"]):
        for j, r in enumerate(row):
            if not r or r["shared"]:
                continue
            out = np.full(len(heated), np.nan)
            for b in np.flatnonzero(~heated[:, j]):
                pos = moved_dip_nm(grid, ell[1 + b][i], r["best"] + mu_nm[b, i], 0.5 * fwhm_nm)
                out[b] = pos - r["best"]
            r["stayed"] = out


def _moved(grid, ell, heated, shifts_nm, mu_nm, i, j, lam, gain, fwhm_nm):
    """Where ring (i, j) at cold ``lam`` went in every pattern that heats it: (pattern, shift d, position)."""
    out = []
    for b in np.flatnonzero(heated[:, j]):
        d = float(shifts_nm[b])
        pos = moved_dip_nm(grid, ell[1 + b][i], lam + mu_nm[b, i] + gain * d, 0.12 * d + 0.5 * fwhm_nm)
        out.append((b, d, pos))
    return out


def _gain(grid, ell, heated, shifts_nm, mu_nm, rings, fwhm_nm) -> float:
    """Measured shift of a heated ring over ``shifts_nm``: median over isolated rings and patterns; each
    isolated ring's own median is kept as ``r["gain"]`` (its own tuning efficiency, relative)."""
    ratios = []
    for i, row in enumerate(rings["found"]):
        for j, r in enumerate(row):
            if r and not r["shared"]:
                mine = [
                    (pos - r["best"] - mu_nm[b, i]) / d
                    for b, d, pos in _moved(grid, ell, heated, shifts_nm, mu_nm, i, j, r["best"], 1.0, fwhm_nm)
                    if np.isfinite(pos)
                ]
                if len(mine) >= 2:
                    r["gain"] = float(np.median(mine))
                ratios += mine
    return float(np.median(ratios)) if ratios else 1.0


def _fit_shared(grid, ell, heated, shifts_nm, mu_nm, rings, fwhm_nm, ell_max) -> None:
    """Rings that share a dip, and every ring within two line widths of them: a joint fit of all patterns
    (:func:`chil.control.bringup.identify.blobfit.fit_merged_rings`)."""
    from chil.control.bringup.identify.blobfit import fit_merged_rings

    for i, row in enumerate(rings["found"]):
        pos = np.array([r["best"] if r else np.nan for r in row])
        depths = np.array([r["depth"] if r else np.nan for r in row])
        near = np.abs(pos[:, None] - pos[None, :]) < 2 * fwhm_nm  # NaN compares False
        for j0 in [j for j, r in enumerate(row) if r and r["shared"]]:
            group = {j0}
            while True:  # the rings linked to j0 through neighbours closer than two line widths
                grown = group | {int(k) for g in group for k in np.flatnonzero(near[g])}
                if grown == group:
                    break
                group = grown
            if all(row[j].get("fitted") for j in group):
                continue
            new = fit_merged_rings(
                grid,
                ell[:, i],
                heated,
                shifts_nm,
                mu_nm[:, i],
                pos,
                depths,
                sorted(group),
                fwhm_nm=fwhm_nm,
                ell_floor=ell_max,
            )
            for j in group:
                r = row[j]
                r["orders"] = [float(new[j]) if o == r["best"] else o for o in r["orders"]]
                r["best"], r["fitted"] = float(new[j]), True
                pos[j] = new[j]


def _check_assignments(grid, ell, heated, shifts_nm, mu_nm, rings, fwhm_nm, ell_max, fsr, below: float = 0.6) -> None:
    """Rings decoded with confidence below ``below``: a likelihood check against the row's forward model
    (:func:`chil.control.bringup.identify.blobfit.reassign_row`); a ring that moves is refitted with its neighbours."""
    from chil.control.bringup.identify.blobfit import fit_merged_rings, reassign_row

    for i, row in enumerate(rings["found"]):
        check = [j for j, r in enumerate(row) if r and r["confidence"] < below]
        if not check:
            continue
        shift = np.vstack([np.zeros(len(row)), heated * shifts_nm[:, None] + mu_nm[:, i][:, None]])
        pos = np.array([r["best"] if r else np.nan for r in row])
        depths = np.array([r["depth"] if r else np.nan for r in row])
        typical = float(np.nanmedian(depths)) if np.any(np.isfinite(depths)) else 0.95
        depths = np.clip(np.where(np.isfinite(depths), depths, typical), 0.3, 0.999)
        new, moved = reassign_row(
            grid, ell[:, i], shift, pos, depths, np.full(len(row), fsr), check, fwhm_nm=fwhm_nm, ell_floor=ell_max
        )
        for j in np.flatnonzero(moved):
            group = sorted({int(j)} | {int(m) for m in np.flatnonzero(np.abs(new - new[j]) < 2 * fwhm_nm)})
            fitted = fit_merged_rings(
                grid, ell[:, i], heated, shifts_nm, mu_nm[:, i], new, depths, group, fwhm_nm=fwhm_nm, ell_floor=ell_max
            )
            for m in group:
                r = row[m]
                r["orders"] = [float(fitted[m]) if o == r["best"] else o for o in r["orders"]]
                r["best"] = float(fitted[m])
            new = np.where(np.isin(np.arange(len(row)), group), fitted, new)


def _find_missing(grid, ell, heated, shifts_nm, mu_nm, rings, fwhm_nm, ell_max, fsr) -> None:
    """Columns no region was assigned to: look for them in what the row's found rings leave unexplained
    (:func:`chil.control.bringup.identify.blobfit.find_missing_ring`), then fit them jointly with their neighbours."""
    from chil.control.bringup.identify.blobfit import find_missing_ring, fit_merged_rings

    for i, row in enumerate(rings["found"]):
        missing = [j for j, r in enumerate(row) if r is None]
        if not missing:
            continue
        shift = np.vstack([np.zeros(len(row)), heated * shifts_nm[:, None] + mu_nm[:, i][:, None]])
        depths = np.array([r["depth"] if r else np.nan for r in row])
        typical = float(np.nanmedian(depths)) if np.any(np.isfinite(depths)) else 0.95
        fsr_row = np.full(len(row), fsr if np.isfinite(fsr) else np.nan)
        for j in missing:
            pos = np.array([r["best"] if r else np.nan for r in row])
            lam = find_missing_ring(
                grid,
                ell[:, i],
                shift,
                pos,
                np.where(np.isfinite(depths), depths, typical),
                fsr_row,
                j,
                fwhm_nm=fwhm_nm,
                ell_floor=ell_max,
            )
            if not np.isfinite(lam):
                continue
            pos[j], depths[j] = lam, typical
            group = sorted({j} | {int(m) for m in np.flatnonzero(np.abs(pos - lam) < 2 * fwhm_nm)})
            new = fit_merged_rings(
                grid, ell[:, i], heated, shifts_nm, mu_nm[:, i], pos, depths, group, fwhm_nm=fwhm_nm, ell_floor=ell_max
            )
            row[j] = {
                "orders": [float(new[j])],
                "best": float(new[j]),
                "shared": True,
                "confidence": 0.3,
                "depth": typical,
            }
            for m in group:
                if m != j and row[m]:
                    row[m]["orders"] = [float(new[m]) if o == row[m]["best"] else o for o in row[m]["orders"]]
                    row[m]["best"] = float(new[m])


def _refine_positions(grid, ell, heated, shifts_nm, mu_nm, rings, gain, fwhm_nm) -> None:
    """Rings that share a cold dip: the cold resonance from where they went when heated (the moved dip,
    less the crosstalk shift and the measured median shift), kept where at least two patterns agree
    within half a line width and the result lies within 3 line widths of the decoded region."""
    for i, row in enumerate(rings["found"]):
        for j, r in enumerate(row):
            if not (r and r["shared"]):
                continue
            est = np.array(
                [
                    pos - mu_nm[b, i] - gain * d
                    for b, d, pos in _moved(grid, ell, heated, shifts_nm, mu_nm, i, j, r["best"], gain, 2 * fwhm_nm)
                ]
            )
            est = est[np.isfinite(est)]
            if est.size >= 2:
                centre = float(np.median(est))
                close = est[np.abs(est - centre) < 0.25 * fwhm_nm]
                if close.size >= 2 and abs(centre - r["best"]) < 3 * fwhm_nm:
                    new = float(np.mean(close))
                    r["orders"] = [new if o == r["best"] else o for o in r["orders"]]
                    r["best"] = new


def measured_gain_wide(ell, shifts_nm, step, *, low: float = 0.05, high: float = 80.0) -> float:
    """:func:`.decode.measured_gain` for a model whose tuning efficiency is far off: without
    the crosstalk compensation (whose search range leans on the model), the departure / arrival
    cross-correlation peaks both at the unheated rings' common shift and, further out, at the heated
    rings' shift; the strong peak at the largest lag (log axis of lag / expected shift, ``low`` to
    ``high``) is taken."""
    import scipy.fft

    l0 = ell[0]
    g_axis = np.geomspace(low, high, 1600)
    total = np.zeros_like(g_axis)
    n = l0.shape[-1]
    size = scipy.fft.next_fast_len(2 * n, real=True)
    for b, d_nm in enumerate(np.asarray(shifts_nm, dtype=float)):
        diff = ell[1 + b] - l0
        dep, arr = np.maximum(-diff, 0.0), np.maximum(diff, 0.0)
        corr = scipy.fft.irfft(
            np.conj(scipy.fft.rfft(dep, size, axis=-1)) * scipy.fft.rfft(arr, size, axis=-1), size, axis=-1
        ).sum(axis=0)
        lags = g_axis * d_nm / step
        ok = (lags < 0.6 * n) & (lags >= 1.0)
        total[ok] += np.interp(lags[ok], np.arange(size), corr) / max(float(np.sum(dep * dep)), 1e-12)
    smooth = np.convolve(total, np.ones(9) / 9, mode="same")
    peaks = np.flatnonzero((smooth[1:-1] >= smooth[:-2]) & (smooth[1:-1] > smooth[2:])) + 1
    strong = peaks[smooth[peaks] >= 0.4 * smooth.max()]
    return float(g_axis[int(strong.max())]) if strong.size else float(g_axis[int(np.argmax(smooth))])


def fsr_from_autocorrelation(l0, step: float, *, min_nm: float) -> float:
    """The period (nm) of the cold spectra: every ring repeats one FSR away, so the autocorrelation of
    -ln T, summed over rows, peaks there (lags from ``min_nm`` to 85 % of the window; NaN if the window
    holds no full period)."""
    import scipy.fft

    n = l0.shape[-1]
    lo, hi = int(min_nm / step), int(0.85 * n)
    if hi <= lo + 2:
        return float("nan")
    x = l0 - np.mean(l0, axis=-1, keepdims=True)
    size = scipy.fft.next_fast_len(2 * n, real=True)
    f = scipy.fft.rfft(x, size, axis=-1)
    corr = scipy.fft.irfft(f * np.conj(f), size, axis=-1).sum(axis=0)[:n]
    corr = corr / np.maximum(n - np.arange(n), 1)  # unbiased: fewer overlapping samples at long lags
    k = lo + int(np.argmax(corr[lo:hi]))
    return float(k * step) if corr[k] > 0.2 * corr[0] else float("nan")
