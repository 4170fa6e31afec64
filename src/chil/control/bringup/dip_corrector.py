"""Damped spectral corrections that follow every ring's own dip: the one corrector of the tracked and the planned
initialisation.

Each round applies the controls, reads every row's spectrum, and looks for each ring's dip near where it is
predicted to be: its last position plus its own heater's step and the measured share ``crosstalk`` of every
other heater's (:func:`with_crosstalk`), times a common gain that is re-learned from the dips found (the
heating of the whole die shifts every ring more than its own heater alone). The controls then move every ring
a ``damping`` fraction of the way onto its laser. Rings that are not ``known`` stay at ``held_mA2`` (P = 0 unless
given).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Chip
from chil.control.model.spectra import find_dips, nearest_dips

__all__ = ["DipCorrector", "with_crosstalk", "track_dips", "row_spectra"]


def row_spectra(chip: Chip, grid) -> np.ndarray:
    """Every row's spectrum (rows, L) -- one multi-row sweep where the bench reads all rows at once; the
    first trial of a batched chip."""
    s = np.asarray(chip.read_spectra(grid))
    return s if s.ndim == 2 else s.reshape(s.shape[0], -1, s.shape[-1])[:, 0]


def track_dips(grid, spectra, predicted_nm, window_nm):
    """Each ring's dip: the dip of its row nearest to its predicted resonance (NaN if none within the window,
    one number or one per ring, nm)."""
    window = np.broadcast_to(np.asarray(window_nm, dtype=float), np.shape(predicted_nm))
    return np.stack(
        [nearest_dips(find_dips(grid, s), predicted_nm[i], window_nm=window[i]) for i, s in enumerate(spectra)]
    )


def with_crosstalk(b_mA2, fraction) -> np.ndarray:
    """P solving (1 - k_i) P_i + k_i sum_l P_l = b_i: each ring's own heating plus the share k_i
    (``fraction``, per ring or one number) of every other heater's that the identification measured."""
    b = np.asarray(b_mA2, dtype=float)
    k = np.nan_to_num(np.broadcast_to(np.asarray(fraction, dtype=float), b.shape), nan=0.0)
    total = np.sum(b / (1.0 - k)) / (1.0 + np.sum(k / (1.0 - k)))
    return (b - k * total) / (1.0 - k)


@dataclass(frozen=True)
class DipCorrector:
    """Damped corrections of every ring onto its laser, each ring's dip followed (see the module docstring).

    grid : the scan's wavelengths (nm); slope_nm_per_mA2 : each ring's shift per mA^2 (one number or per ring);
    crosstalk : each ring's share of every other heater's heat (0: none); window_nm : how far from its
    prediction a ring's dip is looked for (one number or per ring); damping : fraction of the remaining
    detuning corrected per round; gain_range : bounds of the learned common gain; known : rings to correct
    (the others stay at ``held_mA2``, default P = 0); tolerance_nm : stop once every known ring is this close to
    its laser (None: every round).
    """

    grid: np.ndarray
    slope_nm_per_mA2: float | np.ndarray
    window_nm: float | np.ndarray
    damping: float
    gain_range: tuple[float, float]
    crosstalk: float | np.ndarray = 0.0
    known: np.ndarray | bool = True
    tolerance_nm: float | None = None
    held_mA2: np.ndarray | float = 0.0

    def run(self, chip: Chip, p_mA2, lam0_nm, *, rounds: int) -> np.ndarray:
        """Up to ``rounds`` corrections from controls ``p_mA2`` (rows, cols) with the rings at ``lam0_nm``; the
        final controls (rows, cols), within the chip's limits."""
        lasers = np.asarray(chip.channel_wavelengths_nm, dtype=float)
        slope, k = self.slope_nm_per_mA2, self.crosstalk
        known = np.broadcast_to(self.known, np.shape(lam0_nm))
        p_max = np.asarray(chip.limits.p_max_mA2, dtype=float)
        p = np.asarray(p_mA2, dtype=float)
        p_prev, res_prev, gain = np.zeros_like(p), np.asarray(lam0_nm, dtype=float), 1.0
        for _ in range(int(rounds)):
            chip.set_controls(np.broadcast_to(p, chip.control_shape))
            dp = p - p_prev
            predicted = res_prev + gain * slope * (dp + k * (dp.sum() - dp))
            dips = track_dips(
                self.grid, row_spectra(chip, self.grid), np.nan_to_num(predicted, nan=-1.0), self.window_nm
            )
            moved = np.isfinite(dips) & known & (np.abs(dp) > 0.5)
            if np.count_nonzero(moved) >= 3:
                ratio = (dips[moved] - res_prev[moved]) / (predicted[moved] - res_prev[moved])
                gain = float(np.clip(gain * np.median(ratio), *self.gain_range))
            res = np.where(np.isfinite(dips), dips, predicted)
            offset = np.where(known, lasers - res, 0.0)
            p_prev, res_prev = p, res
            if self.tolerance_nm is not None and np.max(np.abs(offset)) < self.tolerance_nm:
                break
            step = self.damping * with_crosstalk(offset / (gain * slope), k)
            p = np.where(known, np.clip(p + step, 0.0, p_max), self.held_mA2)
            p = chip.limits.clip(p, fixed=~known)  # the heater budget too; held rings stay where they are
        return p
