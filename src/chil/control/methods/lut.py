"""Lookup-table baseline (Supplementary 6).

Each ring is swept on its own (all other rings at zero current) over k points and its
weight read with its own laser: k N readings in all. Thermal crosstalk is not
calibrated. A target is programmed by linear interpolation on the left (blue) branch
of each ring's table, applied once (``Lut``, a one-shot programming method). The
sweep range of each ring runs from 0 to 0.3 nm past its zero-current resonance (located
from one spectrum per row and the model's gamma), so
the k points cover the part of the tuning curve the targets use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.chip import Chip, Counters
from chil.control.bringup.initialise import zero_current_resonances
from chil.control.method import Ask, Hyperparameters, Problem
from chil.control.model.one_ring import OneRingModel

__all__ = ["LookupTable", "build_lut", "Lut", "OneShotState"]


@dataclass(frozen=True)
class LookupTable:
    """p_mA2, w: (rows, cols, k) sweep points and measured weights of every ring."""

    p_mA2: np.ndarray
    w: np.ndarray
    counters: Counters

    @property
    def k(self) -> int:
        return self.p_mA2.shape[-1]

    def controls_for(self, target) -> np.ndarray:
        """Interpolated controls (…, rows, cols) for target weights on each ring's left branch."""
        target = np.asarray(target, dtype=float)
        rows, cols, _ = self.p_mA2.shape
        flat_t = target.reshape((-1, rows, cols))
        out = np.empty_like(flat_t)
        for i in range(rows):
            for j in range(cols):
                w, p = self.w[i, j], self.p_mA2[i, j]
                bottom = int(np.argmin(w))
                wl, pl = w[: bottom + 1][::-1], p[: bottom + 1][::-1]  # ascending weight
                wl = np.maximum.accumulate(wl)  # enforce monotonicity against noise
                out[:, i, j] = np.interp(flat_t[:, i, j], wl, pl)
        return out.reshape(target.shape)


def build_lut(
    chip: Chip, model: OneRingModel, *, k: int = 50, margin_nm: float = 0.3, n_average: int = 1
) -> LookupTable:
    """Sweep every ring alone over k points: k N readings (+ one spectrum per row for the range)."""
    if k < 2:
        raise ValueError(f"a lookup table needs k >= 2 points per ring, got {k}")
    start = chip.counters.snapshot()
    lam0, _ = zero_current_resonances(chip)
    p_end = np.clip(
        (chip.channel_wavelengths_nm - lam0 + margin_nm) / model.gamma_nm_per_mA2, 1e-3, chip.limits.p_max_mA2
    )
    grid = np.linspace(0.0, 1.0, k)[None, None, :] * p_end[..., None]
    w = np.empty_like(grid)
    x = np.zeros(chip.cols)
    p = np.zeros(chip.control_shape)
    for j in range(chip.cols):
        x[:] = 0
        x[j] = 1.0
        for i in range(chip.rows):
            for q in range(k):
                p[...] = 0
                p[..., i, j] = grid[i, j, q]
                chip.set_controls(p)
                y = np.asarray(chip.measure(x, n_average=n_average))
                w[i, j, q] = y[..., i].ravel()[0]
    chip.set_controls(np.zeros(chip.control_shape))
    return LookupTable(p_mA2=grid, w=w, counters=chip.counters.since(start))


@dataclass(frozen=True)
class OneShotState:
    """The controls a one-shot method applies once."""

    p_mA2: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Lut(Hyperparameters):
    """Lookup-table programming as a one-shot method: the table's controls (``problem.data``), applied once and read."""

    name: ClassVar[str] = "lut"
    one_shot: ClassVar[bool] = True

    def init(self, problem: Problem, p0_mA2, *, hint=None) -> OneShotState:
        """The interpolated controls of every ring's table."""
        p = problem.data.controls_for(np.broadcast_to(problem.target, np.shape(p0_mA2)))
        return OneShotState(p_mA2=problem.limits.clip(p))

    def ask(self, problem: Problem, s: OneShotState) -> Ask:
        """The table's controls."""
        return Ask(p_mA2=s.p_mA2)

    def tell(self, problem: Problem, s: OneShotState, p_mA2, w) -> OneShotState:
        """Nothing to learn: the method is applied once."""
        return s
