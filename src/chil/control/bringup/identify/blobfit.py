"""Cold resonances of rings whose dips merge, from a joint fit of every coded spectrum (for :mod:`decode`).

Two or three rings of one row within a line width or two of each other make one cold dip; the
decoder knows which columns are in it (their codes) but only roughly where each one sits. Every
coded pattern moves a known subset of them by a measured shift, so the spectra of all patterns
near the merged dip and near where its rings went pin each ring down. The model is a product of
Lorentzian dips (-ln T adds up), each at its cold resonance plus, in pattern b, the common
crosstalk shift of the row and, if its column is heated there, the measured probe shift; the fit
(``scipy.optimize.least_squares``) moves the merged rings' resonances and depths only, with the
row's other rings held where they were found.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_merged_rings"]


def fit_merged_rings(
    grid, ell_row, heated, shifts_nm, mu_row_nm, positions, depths, members, *, fwhm_nm: float, ell_floor: float
) -> np.ndarray:
    """Refined cold resonances (nm) of the rings ``members`` (column indices) of one row.

    ``ell_row`` (1 + 2 B, L): -ln T of the row in the cold and coded patterns; ``heated`` (2 B, cols);
    ``shifts_nm`` (2 B,) measured probe shifts; ``mu_row_nm`` (2 B,) crosstalk shift of the row;
    ``positions`` / ``depths`` (cols,): every ring's current estimate (NaN: not found, left out).
    Returns ``positions`` with the members' entries replaced by the fit (unchanged if it fails).
    """
    from scipy.optimize import least_squares

    grid = np.asarray(grid, dtype=float)
    pos = np.array(positions, dtype=float)
    dep = np.clip(np.nan_to_num(np.array(depths, dtype=float), nan=0.9), 0.3, 0.999)
    members = [int(m) for m in members if np.isfinite(pos[m])]
    if not members:
        return pos
    shift = np.vstack(
        [
            np.zeros(len(pos)),
            np.asarray(heated, float) * np.asarray(shifts_nm)[:, None] + np.asarray(mu_row_nm)[:, None],
        ]
    )  # (1 + 2 B, cols): each ring's shift per pattern
    # the data: near every member, where it sits in each pattern
    half = 2.5 * fwhm_nm
    p_parts, k_parts = [], []
    for p in range(len(shift)):
        mk = np.flatnonzero(np.any([np.abs(grid - (pos[m] + shift[p, m])) < half for m in members], axis=0))
        p_parts.append(np.full(mk.size, p))
        k_parts.append(mk)
    p_idx, k_idx = np.concatenate(p_parts), np.concatenate(k_parts)
    if k_idx.size == 0:
        return pos
    wl, data = grid[k_idx], ell_row[p_idx, k_idx]
    # the rings whose dips reach the data (members, and fixed neighbours)
    reach = np.isfinite(pos) & np.any(np.abs(pos[None, :] + shift[p_idx][:, :] - wl[:, None]) < 4 * fwhm_nm, axis=0)
    ring = np.flatnonzero(reach)
    fixed = np.setdiff1d(ring, members)
    ring_shift = shift[p_idx][:, ring].T  # (rings, points)
    free = np.searchsorted(ring, members)

    def residual(x):
        c, a = pos[ring].copy(), dep[ring].copy()
        c[free], a[free] = x[: len(members)], x[len(members) :]
        u = 2.0 * (wl[None, :] - (c[:, None] + ring_shift)) / fwhm_nm
        model = -np.sum(np.log(np.clip(1.0 - a[:, None] / (1.0 + u**2), 1e-6, None)), axis=0)
        return np.minimum(model, ell_floor) - data

    x0 = np.r_[pos[members], dep[members]]
    lo = np.r_[pos[members] - 3 * fwhm_nm, np.full(len(members), 0.3)]
    hi = np.r_[pos[members] + 3 * fwhm_nm, np.full(len(members), 0.9999)]
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    del fixed
    try:
        sol = least_squares(
            residual,
            x0,
            bounds=(lo, hi),
            max_nfev=60,
            x_scale=np.r_[np.full(len(members), fwhm_nm), np.full(len(members), 0.1)],
        )
    except ValueError:
        return pos
    if sol.status > 0 or sol.nfev >= 60:
        pos[members] = sol.x[: len(members)]
    return pos


def row_model_ell(grid, centres, depths, shifts, fsr_nm, fwhm_nm: float, ell_floor: float) -> np.ndarray:
    """-ln T (P, L) of one row's rings (``centres``, ``depths`` (n,), NaN left out) in P patterns that move
    ring r by ``shifts[p, r]``; every resonance order within the grid (``fsr_nm`` (n,)), Lorentzian dips."""
    grid = np.asarray(grid, dtype=float)
    ok = np.isfinite(centres)
    out = np.zeros((len(shifts), grid.size))
    if not np.any(ok):
        return out
    k = np.arange(-2, 3)
    fsr = np.nan_to_num(np.asarray(fsr_nm, float)[ok], nan=1e9)
    pos = (
        np.asarray(centres)[ok][None, :, None]
        + np.asarray(shifts)[:, ok][:, :, None]
        + k[None, None, :] * fsr[None, :, None]
    )  # (P, n, k)
    for p in range(len(shifts)):
        u = 2.0 * (grid[None, :] - pos[p].reshape(-1, 1)) / fwhm_nm
        a = np.repeat(np.asarray(depths)[ok], len(k))[:, None]
        out[p] = -np.sum(np.log(np.clip(1.0 - a / (1.0 + u**2), 1e-6, None)), axis=0)
    return np.minimum(out, ell_floor)


def find_missing_ring(
    grid, ell_row, shifts, centres, depths, fsr_nm, col: int, *, fwhm_nm: float, ell_floor: float
) -> float:
    """Where ring ``col`` of a row sits (nm, NaN if nowhere), from what its row's found rings leave
    unexplained: a ring at lambda0 adds absorption at lambda0 + ``shifts[p, col]`` in every pattern p,
    so the lower quartile over patterns of the unexplained -ln T at those places peaks at its cold resonance
    (a ring that shares a dip with a found one shows up in the patterns that move them apart)."""
    step = float(grid[1] - grid[0])
    known = np.array(centres, dtype=float)
    known[col] = np.nan
    left = np.clip(
        np.asarray(ell_row) - row_model_ell(grid, known, depths, shifts, fsr_nm, fwhm_nm, ell_floor), 0.0, None
    )  # (P, L)
    n = grid.size
    idx = np.arange(n)[None, :] + np.rint(np.asarray(shifts)[:, col] / step)[:, None].astype(int)
    inside = (idx >= 0) & (idx < n)
    seen = np.where(inside, np.take_along_axis(left, np.clip(idx, 0, n - 1), axis=1), np.nan)
    # a ring is there in every pattern (but may hide under a saturated neighbour in a few): the lower
    # quartile over patterns, not the median, so that a dip that stays put (an open heater) is not taken
    low = np.percentile(np.where(np.isnan(seen), -1e9, seen), 25, axis=0)  # outside the scan: never
    score = np.convolve(np.maximum(low, 0.0), np.ones(5) / 5, mode="same")
    k = int(np.argmax(score))
    return float(grid[k]) if score[k] > 0.25 * ell_floor else float("nan")


def _ring_ell(grid, centre, depth, shift_p, fsr, fwhm_nm) -> np.ndarray:
    """-ln T (P, L) of one ring at cold ``centre`` (all orders within the grid) moved by ``shift_p`` (P,)."""
    k = np.arange(-2, 3) * (fsr if np.isfinite(fsr) else 1e9)
    pos = centre + np.asarray(shift_p)[:, None] + k[None, :]  # (P, k)
    u = 2.0 * (grid[None, None, :] - pos[:, :, None]) / fwhm_nm
    return -np.sum(np.log(np.clip(1.0 - depth / (1.0 + u**2), 1e-6, None)), axis=1)


def _candidates(grid, left, shift_col, fwhm_nm, ell_floor, n_best: int = 4) -> list:
    """The best few cold positions for a ring in what is left unexplained: peaks of the median over
    patterns of the unexplained -ln T where a ring of this column would sit."""
    step = float(grid[1] - grid[0])
    n = grid.size
    idx = np.arange(n)[None, :] + np.rint(np.asarray(shift_col) / step)[:, None].astype(int)
    seen = np.where((idx >= 0) & (idx < n), np.take_along_axis(left, np.clip(idx, 0, n - 1), axis=1), np.nan)
    seen = np.where(np.isnan(seen), -np.inf, seen)
    med = np.median(seen, axis=0)  # -inf where most patterns put the ring outside the scan
    score = np.nan_to_num(np.convolve(np.where(np.isfinite(med), med, 0.0), np.ones(5) / 5, mode="same"))
    out: list = []
    sep = max(1, int(fwhm_nm / step))
    for k in np.argsort(score)[::-1]:
        if score[k] < 0.2 * ell_floor or len(out) >= n_best:
            break
        if all(abs(k - m) > sep for m in out):
            out.append(int(k))
    return [float(grid[k]) for k in out]


def reassign_row(grid, ell_row, shifts, centres, depths, fsr_nm, check, *, fwhm_nm: float, ell_floor: float):
    """Cold resonances of one row after a likelihood check of the rings in ``check`` (column indices).

    Each checked ring is taken out of the row's forward model (every found ring, every pattern); the
    places where a ring of its column explains what is left (:func:`_candidates`) and its present
    position compete, and the one that leaves the smallest squared residual of -ln T over every
    pattern wins (a wrong assignment -- a ring placed on a neighbour's dip -- leaves that neighbour's
    absorption unexplained in the patterns that move them apart). Returns (centres, moved mask).
    """
    grid = np.asarray(grid, dtype=float)
    pos = np.array(centres, dtype=float)
    dep = np.array(depths, dtype=float)
    fsr = np.asarray(fsr_nm, dtype=float)
    moved = np.zeros(len(pos), bool)
    data = np.asarray(ell_row, dtype=float)
    for j in check:
        if not np.isfinite(pos[j]):
            continue
        others = pos.copy()
        others[j] = np.nan
        base = row_model_ell(grid, others, dep, shifts, fsr, fwhm_nm, np.inf)  # unclipped, additive
        left = np.clip(data - np.minimum(base, ell_floor), 0.0, None)
        best, best_cost = pos[j], None
        for c in [pos[j]] + _candidates(grid, left, shifts[:, j], fwhm_nm, ell_floor):
            model = np.minimum(base + _ring_ell(grid, c, dep[j], shifts[:, j], fsr[j], fwhm_nm), ell_floor)
            cost = float(np.sum((model - data) ** 2))
            if best_cost is None or cost < 0.9 * best_cost:  # a move must explain clearly more
                best, best_cost = c, cost if best_cost is None or c == pos[j] else cost
        if best != pos[j]:
            pos[j], moved[j] = best, True
    return pos, moved
