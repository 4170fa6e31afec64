"""What heating does to the cold spectra: whether a heater moves any dip at all, and the die's shift per mA^2.

A ring whose weight does not change while its heater is driven is either broken (an open or stuck heater:
no heat, so no dip of its row moves, its own or, through crosstalk, any other) or aligned to the wrong dip
(its heater works but moves a dip away from the laser it was meant for). :func:`heaters_move_dips` tells them
apart with one multi-row sweep per ring of the most affected row: each ring heated alone, the spectrum of its
row compared with one at zero current over the whole scan. :func:`die_shift_per_mA2` measures how far one sweep
with every heater on moves the spectra: a die-wide tuning efficiency that needs no ring's own model.
"""

from __future__ import annotations

import numpy as np

from chil.chip import Chip
from chil.control.bringup.dip_corrector import row_spectra

__all__ = ["heaters_move_dips", "die_shift_per_mA2"]


def heaters_move_dips(chip: Chip, rings, *, grid, probe_fraction: float = 0.5) -> dict:
    """(row, col) -> True where heating that ring alone to ``probe_fraction`` of its limit changed its row's
    spectrum (any dip moved), False where nothing changed beyond the noise (the heater gives no heat).

    grid (nm): the scan. One sweep at zero current (a reference taken now: the chip's temperature may have moved
    since its cold spectra were read), then one sweep per ring of the row with the most rings to check (one ring
    of every row each); leaves every heater at 0.
    """
    rings = sorted({(int(i), int(j)) for i, j in rings})
    if not rings:
        return {}
    chip.set_controls(np.zeros(chip.control_shape))
    cold = row_spectra(chip, grid)
    grid = np.asarray(grid, dtype=float)
    queue = {i: [j for r, j in rings if r == i] for i in {r for r, _ in rings}}
    out = {}
    step = float(grid[1] - grid[0])
    while any(queue.values()):
        batch = {i: js.pop(0) for i, js in queue.items() if js}
        p = np.zeros((chip.rows, chip.cols))
        for i, j in batch.items():
            p[i, j] = probe_fraction * float(np.asarray(chip.limits.p_max_mA2)[i, j])
        chip.set_controls(chip.limits.clip(np.broadcast_to(p, chip.control_shape)))
        heated = row_spectra(chip, grid)
        for i, j in batch.items():
            out[(i, j)] = _own_dip_moved(grid, cold[i], heated[i], step)
    chip.set_controls(np.zeros(chip.control_shape))
    return out


def _own_dip_moved(grid, cold, heated, step: float) -> bool:
    """Whether a dip of the row moved beyond the common shift every dip of the row feels from the heat of the other
    rows' probes (crosstalk): the heated spectrum against the cold one shifted by that common shift (the peak of
    their cross-correlation within 0.5 nm), the largest change above a quarter of the row's deepest dip and ten
    times the reading noise (from sample-to-sample differences)."""
    a = -np.log(np.clip(cold, 1e-3, None))
    b = -np.log(np.clip(heated, 1e-3, None))
    a, b = a - np.median(a), b - np.median(b)
    k_max = max(1, int(round(0.5 / step)))
    lags = list(range(-k_max, k_max + 1))
    n = len(a)
    xc = [float(np.dot(b[max(k, 0) : n + min(k, 0)], a[max(-k, 0) : n - max(k, 0)])) for k in lags]
    shift = float(lags[int(np.argmax(xc))]) * step
    residual = np.convolve(heated - np.interp(grid - shift, grid, cold), np.ones(5) / 5, mode="same")[5:-5]
    noise = 1.4826 * float(np.median(np.abs(np.diff(heated - cold)))) / np.sqrt(2 * 5)
    depth = float(1.0 - np.min(cold))
    return bool(np.max(np.abs(residual)) > max(0.25 * depth, 10.0 * noise))


def die_shift_per_mA2(chip: Chip, *, grid, cold, p_fraction: float = 0.25) -> float:
    """The die's shift per mA^2 (nm/mA^2) from one sweep with every heater at ``p_fraction`` of its limit: the
    median over rows of the lag that best aligns each row's heated spectrum with its cold one (-ln T, a parabola
    through the peak of the cross-correlation), over P. Every ring then also feels its neighbours' heat, so this
    is the ring's own tuning efficiency times (1 + the crosstalk it receives): an upper bound, good to size probes
    when no ring's own model can be trusted. NaN where no row shows a shift. Leaves every heater at 0."""
    grid, cold = np.asarray(grid, dtype=float), np.asarray(cold, dtype=float)
    p_max = np.asarray(chip.limits.p_max_mA2, dtype=float)
    p = chip.limits.clip(np.broadcast_to(p_fraction * p_max, chip.control_shape))
    p_used = np.asarray(p, dtype=float).reshape(-1, chip.rows, chip.cols)[0]
    chip.set_controls(p)
    heated = row_spectra(chip, grid)
    chip.set_controls(np.zeros(chip.control_shape))
    step = float(grid[1] - grid[0])
    shifts = []
    for i in range(chip.rows):
        a = -np.log(np.clip(cold[i], 1e-3, None))
        b = -np.log(np.clip(heated[i], 1e-3, None))
        a, b = a - np.median(a), b - np.median(b)
        xc = np.correlate(b, a, mode="full")[len(a) - 1 :]  # lags >= 0: heating red-shifts
        k = int(np.argmax(xc[: len(a) // 2]))
        if k == 0 or xc[k] <= 0:
            continue
        y0, y1, y2 = xc[k - 1], xc[k], xc[k + 1]
        denom = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / denom if denom < 0 else 0.0
        shifts.append((k + frac) * step / max(float(np.mean(p_used[i])), 1e-9))
    return float(np.median(shifts)) if shifts else float("nan")
