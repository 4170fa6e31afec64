"""Per-ring health checks used by the ChiL controller: pure functions of what it measured.

Nothing here sees the chip: every check works on the weights the controller read, the
controls it applied and the one-ring model. Arrays have the control shape
(…, rows, cols); per-trial quantities have the leading shape (…).

Fault codes (``FAULT_*``) mark rings the controller stops using; they are sticky.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "HEALTHY",
    "NO_RESPONSE",
    "BAD_READINGS",
    "CONSTANT_READING",
    "DARK_CHANNEL",
    "FAULT_REASONS",
    "usable_readings",
    "no_response",
    "common_mode_factor",
    "coupling_factor",
    "masked_rmse",
]

HEALTHY, NO_RESPONSE, BAD_READINGS, CONSTANT_READING, DARK_CHANNEL = 0, 1, 2, 3, 4

#: Human-readable reason of each fault code (the ``{}`` fields are filled per ring).
FAULT_REASONS = {
    NO_RESPONSE: "no response: weight stayed within {w_range:.3g} while P moved over {p_range:.3g} mA^2 "
    "(open-circuit or stuck heater); P returned to its initial value",
    BAD_READINGS: "bad readings: {n} consecutive NaN/inf readings (detector fault); P held",
    CONSTANT_READING: "frozen reading: stuck at w = {w:.4g} while P moved (saturated detector?); P held",
    DARK_CHANNEL: "dark channel: laser channel {col} dark for {n} consecutive readings (laser dropout); P held",
}


def usable_readings(w, target, *, dark_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """Which readings can be used, and which columns look dark.

    A reading is unusable when it is NaN/inf, or when its whole column (one laser
    channel) reads below ``dark_weight`` although some target of that column is well
    above it (10 x): the channel's light did not arrive. Returns (usable, dark) masks
    of the control shape.
    """
    w = np.asarray(w, dtype=float)
    finite = np.isfinite(w)
    with np.errstate(invalid="ignore"):
        col_max = np.max(np.where(finite, w, -np.inf), axis=-2, keepdims=True)
    target_max = np.max(np.asarray(target), axis=-2, keepdims=True)
    dark = np.broadcast_to((col_max < dark_weight) & (target_max > 10 * dark_weight), w.shape)
    return finite & ~dark, dark & finite


def no_response(p_range_mA2, w_range, *, g_min_per_mA2: float, expected_change: float, floor: float) -> np.ndarray:
    """Rings whose weight stayed within ``floor`` although P moved far enough to expect ``expected_change``.

    The model's smallest gradient ``g_min_per_mA2`` bounds how much a healthy ring's weight
    must change over a P range on the operating part of its tuning curve.
    """
    return (np.asarray(p_range_mA2) * g_min_per_mA2 >= expected_change) & (np.asarray(w_range) < floor)


def _nanmedian(x, axis: int) -> np.ndarray:
    """Median over ``axis`` ignoring NaN (NaN where a slice is all NaN); faster than numpy.nanmedian here."""
    x = np.sort(np.moveaxis(np.asarray(x, dtype=float), axis, -1), axis=-1)  # NaN sorts last
    n = np.sum(np.isfinite(x), axis=-1)
    lo = np.take_along_axis(x, np.maximum((n - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(x, np.maximum(n // 2, 0)[..., None], axis=-1)[..., 0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def common_mode_factor(
    w, w_pred, eligible, *, threshold: float, min_rows: int, spread: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-trial, per-column factor by which every reading of a laser channel changed at once (1: no change).

    ``w_pred`` is the controller's linear prediction of this iteration's weights. A common-mode
    change (coupling loss, laser power step) scales every ring of a channel by one factor m: the
    median ratio w / w_pred over the column's eligible rings is far from 1 (|m - 1| > ``threshold``)
    and the ratios agree (median absolute deviation below a quarter of |m - 1|), over at least
    ``min_rows`` rings. A coupling loss that starts in the middle of reading the matrix shows up in
    the remaining columns at once and in the others at the next iteration.

    Returns (factor, evidence), both (…, cols): evidence is False where a column had too few
    eligible rings to tell. ``spread``: absolute bound on the median absolute deviation of the
    ratios instead (for a re-measurement at identical controls, where a real common factor
    leaves only reading noise between the ratios).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(eligible, np.asarray(w) / np.asarray(w_pred), np.nan)
    count = np.sum(np.isfinite(ratio), axis=-2)
    ratio = np.where(count[..., None, :] > 0, ratio, 1.0)  # columns without eligible rings: no change
    m = _nanmedian(ratio, axis=-2)
    mad = _nanmedian(np.abs(ratio - m[..., None, :]), axis=-2)
    evidence = count >= min_rows
    consistent = (mad < 0.25 * np.abs(m - 1)) if spread is None else (mad < spread)
    hit = evidence & (np.abs(m - 1) > threshold) & consistent & (m > 0.01)
    return np.where(hit, m, 1.0), evidence


def coupling_factor(m, evidence) -> np.ndarray:
    """Extend per-channel factors to a whole-bank change where it looks like one (a coupling loss).

    When the channels that changed agree on one factor and are at least half of the channels with
    evidence, the change is applied to every channel without evidence too (channels with evidence
    of no change are left alone: they were read before the change started). ``m``, ``evidence``:
    (…, cols) from :func:`common_mode_factor`.
    """
    hit = m != 1.0
    n_hit = np.sum(hit, axis=-1)
    med = _nanmedian(np.where(hit, m, np.nan), axis=-1)
    med = np.where(n_hit > 0, med, 1.0)
    agree = np.all(~hit | (np.abs(m - med[..., None]) < 0.25 * np.abs(med[..., None] - 1)), axis=-1)
    whole = (n_hit >= 2) & (2 * n_hit >= np.sum(evidence, axis=-1)) & agree
    return np.where(whole[..., None] & ~(evidence & ~hit), med[..., None], m)


def masked_rmse(w, target, mask) -> np.ndarray:
    """RMSE over the rings in ``mask`` per trial; NaN where a trial has no ring in the mask."""
    err = np.where(mask, np.nan_to_num(np.asarray(w, dtype=float) - np.asarray(target), nan=0.0), 0.0)
    n = np.sum(mask, axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(np.sum(err**2, axis=(-2, -1)) / np.maximum(n, 1)), np.nan)
