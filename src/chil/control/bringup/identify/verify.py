"""Checking doubtful rings one heater at a time (after :func:`chil.control.bringup.identify.identify.identify`).

The coded patterns identify every ring with a handful of sweeps, but a ring whose dip merged with two
others, or landed on other dips in the coded patterns, can end up misplaced -- and one misplaced ring
can make a plan look impossible. ``verify_rings`` heats only the doubtful rings, at most one per row
per sweep (rows are separate buses, so one sweep checks one ring in every row), and reads where each
one's dip left from: the departure lobe of the change against the cold spectrum whose arrival lobe sits
the ring's shift further red. It costs one sweep per doubtful ring of the most doubtful row.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from chil.chip import Chip
from chil.control.bringup.identify.decode import log_absorption
from chil.control.bringup.identify.identify import RingMap, identification_grid

__all__ = ["verify_rings"]


def _first_trial(spectra) -> np.ndarray:
    s = np.asarray(spectra, dtype=float)
    return s if s.ndim == 2 else s.reshape(s.shape[0], -1, s.shape[-1])[:, 0]


def _departure(grid, diff_row, shift_nm: float, near_nm: float, window_nm: float) -> float:
    """Where one heated ring's dip left (nm): the largest drop of -ln T whose matching rise lies
    ``shift_nm`` further red, within ``window_nm`` of ``near_nm`` (NaN if nothing moved there)."""
    step = float(grid[1] - grid[0])
    k = int(round(shift_nm / step))
    drop = np.maximum(-diff_row, 0.0)
    rise = np.zeros_like(diff_row)
    rise[: len(diff_row) - k] = np.maximum(diff_row[k:], 0.0)
    score = np.convolve(np.minimum(drop, rise), np.ones(5) / 5, mode="same")
    sel = np.abs(grid - near_nm) <= window_nm
    if not np.any(sel) or np.max(score[sel]) <= 0.5:
        return float("nan")
    idx = np.flatnonzero(sel)
    m = idx[int(np.argmax(score[idx]))]
    w = np.where(score[max(m - 20, 0) : m + 21] > 0.5 * score[m], score[max(m - 20, 0) : m + 21], 0.0)
    return float(np.sum(grid[max(m - 20, 0) : m + 21] * w) / np.sum(w))


def verify_rings(
    chip: Chip, rmap: RingMap, rings, *, window_nm: float = 1.5, grid=None, anywhere=(), cold=None
) -> RingMap:
    """``rmap`` with the cold resonance of every ring in ``rings`` ((row, col) pairs) measured again by
    heating it alone (at most one ring per row per sweep); a ring found gets confidence 0.9, one not
    found keeps its place. Each ring's dip is looked for within ``window_nm`` of where the
    identification put it, those in ``anywhere`` (rings the plan ruled out, whose place may be wrong
    by more than that) over the whole scan. ``cold``: (grid, spectra) of every row at zero current already
    taken (the identification's; not read again). Leaves every heater at 0."""
    anywhere = {(int(i), int(j)) for i, j in anywhere}
    rings = sorted({(int(i), int(j)) for i, j in rings} | anywhere)
    if not rings:
        return rmap
    if cold is not None:
        grid, cold_rows = np.asarray(cold[0], dtype=float), np.asarray(cold[1], dtype=float)
    else:
        grid = identification_grid(rmap.channel_wavelengths_nm) if grid is None else np.asarray(grid)
        chip.set_controls(np.zeros(chip.control_shape))
        cold_rows = _first_trial(chip.read_spectra(grid))
    s = rmap.ring_shift_nm_per_mA2()
    fsr = rmap.ring_fsr_nm()
    cold = log_absorption(cold_rows[None])[0][0]
    lam0 = np.array(rmap.lambda0_nm, dtype=float)
    orders = np.array(rmap.orders_nm, dtype=float)
    conf = np.array(rmap.confidence, dtype=float)
    found = np.isfinite(lam0)
    queue = {i: [j for r, j in rings if r == i] for i in {r for r, _ in rings}}
    while any(queue.values()):
        batch = {i: js.pop(0) for i, js in queue.items() if js}
        p = np.zeros((chip.rows, chip.cols))
        for i, j in batch.items():
            p[i, j] = rmap.probe_mA2
        chip.set_controls(chip.limits.clip(np.broadcast_to(p, chip.control_shape)))
        spectra = log_absorption(_first_trial(chip.read_spectra(grid))[None])[0][0]
        for i, j in batch.items():
            wide = not found[i, j] or (i, j) in anywhere
            near = float(np.mean(grid)) if wide else lam0[i, j]
            width = float(np.ptp(grid)) if wide else window_nm
            pos = _departure(grid, spectra[i] - cold[i], s[i, j] * rmap.probe_mA2, near, width)
            if np.isfinite(pos):
                ch = rmap.channel_wavelengths_nm[j]
                k = np.arange(-2, 3) * (fsr[i, j] if np.isfinite(fsr[i, j]) else 0.0)
                options = pos + k[np.isfinite(k)]
                lam0[i, j] = float(options[np.argmin(np.abs(options - ch))])
                orders[i, j] = np.nan
                orders[i, j, 0] = lam0[i, j]
                conf[i, j] = 0.9
    chip.set_controls(np.zeros(chip.control_shape))
    return dataclasses.replace(rmap, lambda0_nm=lam0, orders_nm=orders, confidence=conf)
