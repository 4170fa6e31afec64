"""Lookup tables plus a measured thermal-crosstalk matrix, inverted at programming time.

Calibration (the calibration-heavy approach of Table 1):

1. the per-ring lookup tables of :func:`chil.control.methods.lut.build_lut` (k N readings);
2. the crosstalk matrix X, one heater at a time: all rings are biased at the middle of
   their tables' left branch, the weights read, then ring k alone is raised by
   ``probe_mA2`` and the weights read again. The change of ring i's weight divided by
   its table slope and by the probe is X[i, k]: N (cols + 1) readings, i.e. every one of
   the N^2 matrix entries is measured.

Programming: each ring's table gives the own-heater power P_eff that yields its target
with the other heaters off; the controls solve X P = P_eff (crosstalk compensation),
then are applied once and measured (``LutCrosstalk``, status ONE_SHOT).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.chip import Chip, Counters
from chil.control.method import Ask, Hyperparameters, Problem
from chil.control.methods.lut import LookupTable, OneShotState, build_lut
from chil.control.model.one_ring import OneRingModel
from chil.control.weights import read_weights

__all__ = ["CrosstalkLut", "build_crosstalk_lut", "LutCrosstalk"]


@dataclass(frozen=True)
class CrosstalkLut:
    """lut: per-ring tables; crosstalk: measured (N, N) matrix (unit diagonal); counters: calibration cost."""

    lut: LookupTable
    crosstalk: np.ndarray
    counters: Counters


def _slope_at(lut: LookupTable, p_mA2):
    """dW/dP of every ring's table at ``p_mA2`` (rows, cols), from the neighbouring table points."""
    rows, cols, _ = lut.p_mA2.shape
    g = np.empty((rows, cols))
    for i in range(rows):
        for j in range(cols):
            g[i, j] = np.interp(p_mA2[i, j], lut.p_mA2[i, j], np.gradient(lut.w[i, j], lut.p_mA2[i, j]))
    return g


def build_crosstalk_lut(
    chip: Chip,
    model: OneRingModel,
    *,
    k: int = 50,
    probe_mA2: float = 4.0,
    bias_weight: float = 0.5,
    n_average: int = 4,
) -> CrosstalkLut:
    """Tables (k N readings) plus the measured crosstalk matrix (N (cols + 1) readings)."""
    if chip.batch_shape:
        raise ValueError("calibrate on an unbatched chip (batch_shape == ()); trials share the calibration")
    start = chip.counters.snapshot()
    lut = build_lut(chip, model, k=k)
    bias = chip.limits.clip(lut.controls_for(np.full((chip.rows, chip.cols), bias_weight)))  # within the budget
    slope = _slope_at(lut, bias)
    slope = np.sign(slope) * np.maximum(np.abs(slope), model.g_min_per_mA2)
    chip.set_controls(bias)
    w0 = read_weights(chip, n_average=n_average)
    n = chip.rows * chip.cols
    x = np.empty((n, n))
    for kk in range(n):
        q = bias.copy().ravel()
        q[kk] += probe_mA2
        chip.set_controls(chip.limits.clip(q.reshape(bias.shape)))
        dw = read_weights(chip, n_average=n_average) - w0
        x[:, kk] = (dw / slope).ravel() / probe_mA2
    x[np.diag_indices(n)] = 1.0  # own heater: the table already holds its effect
    chip.set_controls(np.zeros(chip.control_shape))
    return CrosstalkLut(lut=lut, crosstalk=x, counters=chip.counters.since(start))


@dataclass(frozen=True, kw_only=True)
class LutCrosstalk(Hyperparameters):
    """Solve X P = P_eff(target) with ``problem.data`` (a :class:`CrosstalkLut`), apply once, measure."""

    name: ClassVar[str] = "lut-crosstalk"
    one_shot: ClassVar[bool] = True

    def init(self, problem: Problem, p0_mA2, *, hint=None) -> OneShotState:
        """The tables' controls with the measured crosstalk inverted."""
        cal: CrosstalkLut = problem.data
        p_eff = cal.lut.controls_for(np.broadcast_to(problem.target, np.shape(p0_mA2)))
        flat = p_eff.reshape(-1, p_eff.shape[-2] * p_eff.shape[-1])
        p = np.linalg.solve(cal.crosstalk, flat.T).T.reshape(p_eff.shape)
        return OneShotState(p_mA2=problem.limits.clip(p))

    def ask(self, problem: Problem, s: OneShotState) -> Ask:
        """The compensated controls."""
        return Ask(p_mA2=s.p_mA2)

    def tell(self, problem: Problem, s: OneShotState, p_mA2, w) -> OneShotState:
        """Nothing to learn: the method is applied once."""
        return s
