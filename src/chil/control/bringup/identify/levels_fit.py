"""Placing and refining the rings of the level-coded identification (steps 3 of :mod:`.levels`).

:func:`place_rings` takes, per column and row, the place where a ring of that column shows in every spectrum
most strongly, with its other resonance orders one FSR away; :func:`refine` checks the doubtful ones against
the row's forward model (:func:`chil.control.bringup.identify.blobfit.reassign_row`), and measures each isolated
ring's own shift per level (its tuning efficiency) and the crosstalk shift it felt where its column was not
heated, all rows at once where it can (windows gathered as arrays, not ring by ring).
"""

from __future__ import annotations

import numpy as np

__all__ = ["place_rings", "refine", "dip_centres"]


#: Places per ring kept for the row's forward model to choose from.
CANDIDATES = 4


def candidates(grid, ev, *, fwhm_nm: float, fsr_nm: float, ell_max: float, n: int = CANDIDATES):
    """Per (column, row), the ``n`` strongest places of the evidence ``ev`` (cols, rows, L), at least two line
    widths and (with a known FSR) every order's two line widths apart, strongest first: positions (nm, the
    centroid of the evidence within 10 % of the peak) and evidence, NaN / 0 where fewer than ``n`` stand above
    a quarter of a deep dip."""
    step = float(grid[1] - grid[0])
    e = ev.copy()
    pos = np.full(ev.shape[:2] + (n,), np.nan)
    val = np.zeros(ev.shape[:2] + (n,))
    hw = max(2, int(round(0.5 * fwhm_nm / step)))
    offs = np.arange(-hw, hw + 1)
    orders = np.arange(-2, 3) * (fsr_nm if np.isfinite(fsr_nm) else 0.0) if np.isfinite(fsr_nm) else np.zeros(1)
    for m in range(n):
        k = np.argmax(e, axis=-1)  # (cols, rows)
        top = np.take_along_axis(e, k[..., None], -1)[..., 0]
        idx = np.clip(k[..., None] + offs, 0, grid.size - 1)
        win = np.take_along_axis(ev, idx, axis=-1)
        w = np.where(win >= 0.9 * top[..., None], 1.0, 0.0)
        centre = np.sum(grid[idx] * w, axis=-1) / np.maximum(np.sum(w, axis=-1), 1e-12)
        ok = top > 0.25 * ell_max
        pos[..., m] = np.where(ok, centre, np.nan)
        val[..., m] = np.where(ok, top, 0.0)
        for o in orders:  # suppress this place and its other orders
            near = np.abs(grid[None, None, :] - (centre + o)[..., None]) < 2 * fwhm_nm
            e = np.where(near, -np.inf, e)
    return pos, val


def place_rings(grid, ell, ev, codes, shift_nm, mu_nm, *, fwhm_nm: float, ell_max: float, fsr_nm: float) -> dict:
    """Every ring's place (step 3 of :mod:`.levels`): of its strongest places (:func:`candidates`), the ones that
    together explain its row's spectra best (:func:`choose_by_model`, every row), with its orders within the
    scan one FSR apart; confidence: how much of a deep dip its evidence holds, times how clearly the row's
    spectra prefer its place to its other candidates (:func:`_clarity`)."""
    cols, rows, _ = ev.shape
    cand, val = candidates(grid, ev, fwhm_nm=fwhm_nm, fsr_nm=fsr_nm, ell_max=ell_max)  # (cols, rows, K)
    moves = np.vstack([np.zeros((1, cols)), codes * shift_nm])  # (1 + P, cols) before crosstalk
    mu = np.vstack([np.zeros((1, rows)), np.asarray(mu_nm)])  # (1 + P, rows)
    pick = np.zeros((rows, cols), dtype=int)
    clear = np.ones((rows, cols))
    for i in range(rows):
        pick[i], clear[i] = choose_by_model(
            grid, ell[:, i], moves + mu[:, i : i + 1], cand[:, i], fwhm_nm=fwhm_nm, ell_max=ell_max, fsr_nm=fsr_nm
        )
    pos = np.take_along_axis(cand, pick.T[..., None], -1)[..., 0].T  # (rows, cols)
    best = np.take_along_axis(val, pick.T[..., None], -1)[..., 0].T
    strength = np.clip(best / (0.5 * ell_max), 0.0, 1.0)
    k_orders = np.arange(-2, 3) if np.isfinite(fsr_nm) else np.zeros(1, dtype=int)
    orders = np.full((rows, cols, len(k_orders)), np.nan)
    n = grid.size
    for n_k, k in enumerate(k_orders):
        c = pos + k * (fsr_nm if np.isfinite(fsr_nm) else 0.0)
        idx = np.clip(np.searchsorted(grid, np.nan_to_num(c, nan=grid[0])), 0, n - 1)
        strong = np.take_along_axis(ev, idx.T[..., None], -1)[..., 0].T >= 0.5 * best
        orders[:, :, n_k] = np.where((c >= grid[0]) & (c <= grid[-1]) & (strong | (k == 0)), c, np.nan)
    found = np.isfinite(pos)
    return {
        "pos": pos,
        "orders": orders,
        "confidence": np.where(found, strength * clear, 0.0),
        "evidence": best,
    }


def choose_by_model(grid, ell_row, shifts, cand, *, fwhm_nm: float, ell_max: float, fsr_nm: float, passes: int = 2):
    """Index (cols,) of each column's candidate place, and how clearly each is preferred (:func:`_clarity`).

    The places (``cand`` (cols, K), NaN: none) that, all together, explain one row's spectra ``ell_row`` (1 + P, L)
    best: each ring a Lorentzian dip (every order) at its place plus its shift in each spectrum (``shifts``
    (1 + P, cols)), the squared misfit of -ln T summed over every spectrum.
    Every combination where there are at most ``EXHAUSTIVE_COMBINATIONS``; else from the strongest candidates,
    one column at a time and every pair of columns whose places lie within a nanometre (two rings exchanged),
    ``passes`` times."""
    from itertools import product

    from chil.control.bringup.identify.blobfit import _ring_ell

    cols, k_max = cand.shape
    options = [np.flatnonzero(np.isfinite(cand[j])) for j in range(cols)]
    options = [o if o.size else np.zeros(1, dtype=int) for o in options]
    pick = np.zeros(cols, dtype=int)
    if all(o.size <= 1 for o in options):
        return pick, np.ones(cols)
    step = float(grid[1] - grid[0])

    def depth(c):
        k = int(np.clip(round((c - grid[0]) / step), 0, grid.size - 1))
        return float(np.clip(1.0 - np.exp(-ell_row[0][k]), 0.5, 0.999))

    own = {
        (j, k): _ring_ell(grid, cand[j, k], depth(cand[j, k]), shifts[:, j], fsr_nm, fwhm_nm)
        for j in range(cols)
        for k in options[j]
        if np.isfinite(cand[j, k])
    }
    zero = np.zeros_like(ell_row)
    part = lambda j, k: own.get((j, k), zero)  # noqa: E731
    cost = lambda total: float(np.sum((np.minimum(total, ell_max) - ell_row) ** 2))  # noqa: E731
    if np.prod([o.size for o in options]) <= EXHAUSTIVE_COMBINATIONS:
        best = min(product(*options), key=lambda ks: cost(sum(part(j, k) for j, k in enumerate(ks))))
        pick = np.asarray(best, dtype=int)
        return pick, _clarity(pick, options, part, cost)
    pick = np.array([o[0] for o in options])
    total = sum(part(j, pick[j]) for j in range(cols))
    here = cost(total)
    for _ in range(passes):
        changed = False
        moves = [(j,) for j in range(cols)] + [
            (j, m)
            for j in range(cols)
            for m in range(j + 1, cols)
            if abs(np.nanmin(cand[j]) - np.nanmin(cand[m])) < 1.0
        ]
        for group in moves:
            base = total - sum(part(j, pick[j]) for j in group)
            for ks in product(*(options[j] for j in group)):
                trial = base + sum(part(j, k) for j, k in zip(group, ks, strict=True))
                c = cost(trial)
                if c < 0.95 * here:  # a move must explain clearly more
                    total, here, changed = trial, c, True
                    pick[list(group)] = ks
                    base = total - sum(part(j, pick[j]) for j in group)
        if not changed:
            break
    return pick, _clarity(pick, options, part, cost)


def _clarity(pick, options, part, cost) -> np.ndarray:
    """(cols,) how clearly each column's chosen place beats its other candidates, the others where they are: the
    relative rise of the row's misfit at the best alternative, 0 (as good) to 1 (half again as large or more;
    1 where there is no alternative)."""
    total = sum(part(j, pick[j]) for j in range(len(pick)))
    here = max(cost(total), 1e-12)
    out = np.ones(len(pick))
    for j, opts in enumerate(options):
        alt = [cost(total - part(j, pick[j]) + part(j, k)) for k in opts if k != pick[j]]
        if alt:
            out[j] = float(np.clip((min(alt) / here - 1.0) / 0.5, 0.0, 1.0))
    return out


#: Rows with at most this many combinations of candidate places are decided by trying every one.
EXHAUSTIVE_COMBINATIONS = 1024


def dip_centres(grid, ell_rows, predicted_nm, half_window_nm) -> np.ndarray:
    """Centre (nm) of the strongest dip within +-``half_window_nm`` of each ``predicted_nm`` (rows, m) in the rows'
    -ln T ``ell_rows`` (rows, L), all at once; NaN where no dip of more than 0.3 depth is there."""
    step = float(grid[1] - grid[0])
    hw = max(2, int(np.max(np.asarray(half_window_nm)) / step))
    centre = np.rint((np.asarray(predicted_nm, dtype=float) - grid[0]) / step)
    centre = np.where(np.isfinite(centre), centre, -10 * hw).astype(int)
    idx = centre[..., None] + np.arange(-hw, hw + 1)  # (rows, m, w)
    inside = (idx >= 0) & (idx < grid.size)
    a = 1.0 - np.exp(-np.take_along_axis(ell_rows[:, None, :], np.clip(idx, 0, grid.size - 1), axis=-1))
    a = np.where(inside & (np.abs(idx - centre[..., None]) * step <= np.asarray(half_window_nm)[..., None]), a, 0.0)
    top = np.max(a, axis=-1, keepdims=True)
    w = np.where(a >= 0.5 * top, a, 0.0)
    pos = grid[0] + step * np.sum(idx * w, axis=-1) / np.maximum(np.sum(w, axis=-1), 1e-12)
    return np.where(top[..., 0] >= 0.3, pos, np.nan)


def refine(grid, ell, codes, shift_nm, mu_nm, found, *, fwhm_nm: float, ell_max: float, fsr_nm: float) -> dict:
    """The rings of :func:`place_rings` checked and measured (see the module docstring); the dict of
    :func:`.levels.decode_levels`."""
    from chil.control.bringup.identify.blobfit import reassign_row

    rows, cols = found["pos"].shape
    pos = found["pos"].copy()
    orders = found["orders"].copy()
    conf = found["confidence"].copy()
    depth = np.where(np.isfinite(pos), 1.0 - np.exp(-_at(grid, ell[0], pos)), np.nan)
    moves = codes[:, None, :] * shift_nm + np.asarray(mu_nm)[:, :, None]  # (P, rows, cols): where each ring goes
    shifts_row = lambda i: np.vstack([np.zeros((1, cols)), moves[:, i, :]])  # noqa: E731
    fsr_row = np.full(cols, fsr_nm if np.isfinite(fsr_nm) else np.nan)
    typical = float(np.nanmedian(depth)) if np.any(np.isfinite(depth)) else 0.95
    for i in np.flatnonzero(np.any(np.isfinite(pos) & (conf < 0.6), axis=1)):  # the doubtful: the row's own model
        d = np.where(np.isfinite(depth[i]), depth[i], typical)
        new, moved = reassign_row(
            grid,
            ell[:, i],
            shifts_row(i),
            pos[i],
            d,
            fsr_row,
            np.flatnonzero(conf[i] < 0.6),
            fwhm_nm=fwhm_nm,
            ell_floor=ell_max,
        )
        for j in np.flatnonzero(moved):
            orders[i, j] = np.nan
            orders[i, j, 0] = new[j]
            conf[i, j] = 0.5
        pos[i] = new
    shared = np.zeros((rows, cols), bool)
    for row in range(rows):  # rings that share a cold dip: placed by where each went when heated (the evidence)
        near = np.abs(pos[row][:, None] - pos[row][None, :]) < 2 * fwhm_nm
        np.fill_diagonal(near, False)
        shared[row] = np.any(near, axis=1)
    conf = np.where(shared, 0.5 * conf, conf)
    gain, stayed = _measured(grid, ell, codes, shift_nm, mu_nm, pos, ~shared, fwhm_nm)
    depth = np.where(shared, np.nan, depth)
    return {
        "orders_nm": np.sort(orders, axis=-1),  # ascending, NaN last
        "confidence": conf,
        "depth": depth,
        "ring_gain": gain,
        "gain": float(np.nanmedian(gain)) if np.any(np.isfinite(gain)) else 1.0,
        "stayed_nm": stayed,
        "unassigned_nm": _unexplained(grid, ell, orders, fsr_nm, fwhm_nm, ell_max),
    }


def _at(grid, ell_rows, pos) -> np.ndarray:
    """-ln T of each row at ``pos`` (rows, m) (nearest sample; 0 where NaN)."""
    step = float(grid[1] - grid[0])
    k = np.clip(np.rint((np.nan_to_num(pos, nan=grid[0]) - grid[0]) / step).astype(int), 0, grid.size - 1)
    return np.where(np.isfinite(pos), np.take_along_axis(ell_rows, k, axis=-1), 0.0)


def _measured(grid, ell, codes, shift_nm, mu_nm, pos, isolated, fwhm_nm):
    """Each isolated ring's shift per level over ``shift_nm`` (its own tuning efficiency, relative; median over
    the patterns that heat it) and, per pattern that does not, the shift it felt (crosstalk, nm)."""
    n_p, cols = codes.shape
    ratios = np.full((n_p,) + pos.shape, np.nan)
    stayed = np.full(pos.shape + (n_p,), np.nan)
    for p in range(n_p):
        lvl = codes[p][None, :]
        expect = pos + lvl * shift_nm + np.asarray(mu_nm)[p][:, None]
        half = 0.12 * lvl * shift_nm + 0.5 * fwhm_nm
        seen = dip_centres(grid, ell[1 + p], np.where(isolated, expect, np.nan), np.broadcast_to(half, pos.shape))
        heated = lvl > 0
        ratios[p] = np.where(
            heated, (seen - pos - np.asarray(mu_nm)[p][:, None]) / (np.maximum(lvl, 1) * shift_nm), np.nan
        )
        stayed[..., p] = np.where(~heated, seen - pos, np.nan)
    return _nanmedian0(ratios), stayed


def _nanmedian0(a) -> np.ndarray:
    """Median over the first axis of the finite values; NaN where there are none (no warning)."""
    a = np.asarray(a, dtype=float)
    n = np.sum(np.isfinite(a), axis=0)
    s = np.sort(np.where(np.isfinite(a), a, np.inf), axis=0)
    lo = np.take_along_axis(s, np.clip((n - 1) // 2, 0, None)[None], 0)[0]
    hi = np.take_along_axis(s, np.clip(n // 2, 0, None)[None], 0)[0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def _unexplained(grid, ell, orders, fsr_nm, fwhm_nm, ell_max) -> tuple:
    """Per row, the strong cold dips no identified ring (nor an order of one) accounts for (nm)."""
    from chil.control.model.spectra import find_dips

    out = []
    for i in range(ell.shape[1]):
        dips = find_dips(grid, np.exp(-ell[0, i]), max_level=float(np.exp(-0.5 * ell_max)))
        known = orders[i][np.isfinite(orders[i])]
        if np.isfinite(fsr_nm) and known.size:
            known = (known[:, None] + fsr_nm * np.arange(-2, 3)[None, :]).ravel()
        lost = [round(float(d), 4) for d in dips if known.size == 0 or np.min(np.abs(known - d)) > fwhm_nm]
        out.append(tuple(lost))
    return tuple(out)
