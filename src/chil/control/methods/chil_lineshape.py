"""chil-lineshape: ChiL with line-shape steps, rings independent (the default before chil-fast).

``ChilLineshape`` keeps ChiL's principle (one shared one-ring model, all rings updated at once
from the measured weights, crosstalk compensated by the loop) but changes the step:

* **line-shape steps**: the one-ring model's resonance shape (a Lorentzian dip of depth A and
  width FWHM, :class:`chil.control.model.lineshape.LineShape`) maps every measured weight to a
  detuning from resonance, delta(w) = (FWHM / 2) sqrt(A / (1 - w) - 1), which is linear in
  P. The step moves each ring's detuning from delta(w_measured) to delta(w_target) instead
  of dividing the error by a clamped secant;
* **secant in detuning space**: the per-ring slope d delta / dP (the ring's real tuning
  efficiency plus the crosstalk it feels) is learned from the last two iterates, as eq. 1
  does for dW/dP, and clamped to [gamma / 2, 2 gamma]; a secant of the wrong sign means the
  ring sits on the other side of its resonance (e.g. after a temperature change), and its
  branch is flipped, so the next step brings it back to the branch it aims at;
* **right-branch switch** (Supplementary 7, as the paper's rule): a ring held at P = 0 whose
  weight is still below target cannot reach it on the left branch; it then aims at the right
  branch (resonance red of the laser, weight rising with P) and jumps there in one
  line-shape step, from its signed detuning to minus the target's detuning;
* **averaging that grows near convergence**: readings are averaged ``floor_average`` times once
  the measured precision passes ``average_from_bits`` (noise falls as 1/sqrt(n)).

A NaN weight (unusable reading) carries no information: that ring's P and slope are kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.control.method import (
    Ask,
    Hyperparameters,
    Problem,
    StartHint,
    check_count,
    check_fraction,
    start_branches,
)
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.metrics import bits_from_rmse

__all__ = ["ChilLineshape", "ChilLineshapeState"]


@dataclass(frozen=True)
class ChilLineshapeState:
    """After k iterates: ``p_mA2`` is what to apply next."""

    p_mA2: np.ndarray
    p_prev: np.ndarray | None
    d_prev: np.ndarray | None  # signed detuning (laser - resonance, nm) at the last iterate
    slope: np.ndarray  # d delta / dP per ring (nm/mA^2), positive
    branch: np.ndarray  # +1: resonance blue of the laser (left branch), -1: red of it (right branch)
    aim: np.ndarray  # branch each ring converges on: +1 left (default), -1 right (after a switch)
    n_average: int | None = None  # readings averaged at the next iterate (None: the run's default)
    expected: np.ndarray | None = None  # weights predicted at p_mA2
    jump: np.ndarray | None = None  # per trial: a right-branch switch in the last update
    branch_known: bool = False  # a warm start gave each ring's branch: no first-step margin


@dataclass(frozen=True, kw_only=True)
class ChilLineshape(Hyperparameters):
    """ChiL with line-shape steps in detuning space (a programming method, see module docstring).

    eta : fraction of the detuning step taken (1 = full model step).
    floor_average, average_from_bits : readings averaged once the precision passes this (bit).
    first_margin_nm : extra blue detuning of the first step for rings found near their dip bottom.
    flip_min_nm : detuning change (nm, several times its reading noise) needed before a wrong-sign
        secant flips a ring's branch; the ring's own step, gamma |dP|, must also exceed it.
    """

    name: ClassVar[str] = "chil-lineshape"
    one_shot: ClassVar[bool] = False

    eta: float = 0.9
    floor_average: int = 16
    average_from_bits: float = 8.0
    first_margin_nm: float = 0.05
    flip_min_nm: float = 0.005

    def __post_init__(self):
        check_fraction("eta", self.eta)
        check_count("floor_average", self.floor_average)

    def init(self, problem: Problem, p0_mA2, *, hint: StartHint | None = None) -> ChilLineshapeState:
        """Start at ``p0_mA2`` on the left branch, or on the branches a warm start's slope signs give."""
        p0 = problem.start(p0_mA2)
        branch, known = start_branches(hint, p0.shape)
        return ChilLineshapeState(
            p_mA2=p0,
            p_prev=None,
            d_prev=None,
            slope=np.full(p0.shape, problem.model.gamma_nm_per_mA2),
            branch=branch,
            aim=branch.copy(),
            branch_known=known,
        )

    def ask(self, problem: Problem, s: ChilLineshapeState) -> Ask:
        """The controls of the next iterate, its averaging and the weights the line shape predicts there."""
        return Ask(p_mA2=s.p_mA2, n_average=s.n_average, expected=s.expected, jump=s.jump)

    def tell(self, problem: Problem, s: ChilLineshapeState, p_mA2, w) -> ChilLineshapeState:
        """Detuning from the reading, secant in detuning space, the step to the target's detuning."""
        shape = LineShape.from_model(problem.model)
        target = problem.target
        p, w = np.asarray(p_mA2, dtype=float), np.asarray(w, dtype=float)
        usable = np.isfinite(w)
        d = s.branch * shape.detuning_nm(np.where(usable, w, 0.5))  # signed detuning: laser - resonance (nm)
        if s.d_prev is not None:
            d = np.where(usable, d, s.d_prev)
        branch, d, slope = self._secant(problem.model, s, p, d, usable)
        d_target = s.aim * shape.detuning_nm(target)
        if s.p_prev is None and not s.branch_known:
            # near the dip bottom the branch is ambiguous: aim the first step further blue so a ring
            # that was in fact just red of its laser also lands on the left branch
            d_target = d_target + np.where(np.abs(d) < self.first_margin_nm, self.first_margin_nm, 0.0)
        aim, d_target = self._right_branch_switch(shape, target, p, d, d_target, s.aim)
        p_next = problem.limits.clip(np.where(usable, p + self.eta * (d - d_target) / slope, p))
        # the step aims at a branch: a ring planned to cross its resonance is expected there next
        d_plan = d - slope * (p_next - p)
        branch = np.where(d_plan > 0, 1.0, -1.0)
        with np.errstate(invalid="ignore"):
            err = np.where(usable, w - target, np.nan)
            bits = bits_from_rmse(np.sqrt(np.nanmean(err**2, axis=(-2, -1))))
        n_avg = self.floor_average if np.any(bits >= self.average_from_bits) else s.n_average
        return ChilLineshapeState(
            p_mA2=p_next,
            p_prev=p,
            d_prev=d,
            slope=slope,
            branch=branch,
            aim=aim,
            n_average=n_avg,
            expected=shape.weight(d_plan),
            jump=np.any(aim != s.aim, axis=(-2, -1)),
            branch_known=s.branch_known,
        )

    def _secant(self, model: OneRingModel, s: ChilLineshapeState, p, d, usable):
        """Per-ring slope d delta / dP (nm/mA^2) from the last two iterates, and branch flips.

        ``p`` controls (mA^2) and ``d`` signed detuning (nm) under the assumed branch. The slope is
        clamped to [gamma / 2, 2 gamma]. A detuning that grows with P (secant below -gamma / 4) means
        the ring is on the other branch: its branch and ``d`` are flipped. A flip is only trusted
        where both the ring's own step, gamma |dP|, and the change of detuning exceed
        ``flip_min_nm``: a smaller step is swamped by the neighbours' heat and the reading noise.
        Returns (branch, d, slope).
        """
        g = model.gamma_nm_per_mA2
        if s.p_prev is None:
            return s.branch, d, s.slope
        dp = p - s.p_prev
        ok = (np.abs(dp) > 0.05) & usable
        with np.errstate(divide="ignore", invalid="ignore"):
            s_new = np.where(ok, (s.d_prev - d) / np.where(ok, dp, 1.0), s.slope)
        flip = (
            ok & (g * np.abs(dp) > self.flip_min_nm) & (s_new < -0.25 * g) & (np.abs(s.d_prev - d) > self.flip_min_nm)
        )
        slope = np.clip(np.nan_to_num(np.where(flip, s.slope, s_new), nan=g), 0.5 * g, 2.0 * g)
        return np.where(flip, -s.branch, s.branch), np.where(flip, -d, d), slope

    @staticmethod
    def _right_branch_switch(shape: LineShape, target, p, d, d_target, aim):
        """Rings held at P = 0 that need still more blue detuning aim at the right branch instead.

        ``p`` controls (mA^2), ``d`` measured signed detuning and ``d_target`` the wanted one (nm,
        laser - resonance). A left-aiming ring at P = 0 (within 1e-9 mA^2) with d < d_target would
        need P < 0: its target is not reachable on the left branch. It switches to the right
        branch, whose wanted detuning is minus the target's. Returns the new aim (+1 / -1) and
        the wanted signed detuning.
        """
        switch = (aim > 0) & (p <= 1e-9) & (d < d_target)
        aim = np.where(switch, -1.0, aim)
        d_target = np.where(switch, -shape.detuning_nm(target), d_target)
        return aim, d_target
