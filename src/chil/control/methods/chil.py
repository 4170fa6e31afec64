"""Chip-in-the-loop optimisation: the paper's update rule (section 2, eqs. 1-2; Supplementary 4 and 7).

``Chil`` is a programming method (:mod:`chil.control.method`): ``init`` gives the
first controls, and after the driver has applied them and read the weights, ``tell``
returns the next state. Element-wise for every ring at once:

    g_k   = (W_k - W_{k-1}) / (P_k - P_{k-1})           secant gradient (eq. 1)
    |g_k| <- clip(|g_k|, G_min, G_max)                   model's gradient range
    P_k+1 = P_k - eta (W_k - W_target) / g_k             Newton-like step (eq. 2), eta = 0.5
    P_k+1 <- clip(P_k+1, 0, P_max)

Step limit (an addition to the published rule): |P_k+1 - P_k| is capped at one resonance
linewidth in P (``max_step_mA2="linewidth"``, FWHM_P = 1.3 / G_max from the same one-ring
model). The G_min clamp alone allows steps of up to eta / G_min ~ 30 mA^2, several
linewidths, when a noisy or branch-crossing secant is clamped; this happens when a chip
starts on the wrong side of resonance (e.g. +2 degC from the 22 degC initialisation) and
makes ~1 % of such runs diverge; Fig. 2 moves by less than 0.05 bit with the cap.
``max_step_mA2=None`` (with the health monitor off) is the bare published rule.

Right-branch switch (Supplementary 7): if a ring sits at P = 0 with its weight still
below target and the step would push P further negative, P jumps to ``p_switch_mA2``
so that the ring continues on the right branch of its tuning curve.

When to stop, fault handling (the health monitor), limits and the result belong to the
driver (:func:`chil.control.driver.drive`); this module is the rule alone. A NaN weight
(an unusable reading, or a column that was not read) carries no information: that ring's
P and gradient are kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.control.method import Ask, Hyperparameters, Problem, StartHint, check_fraction
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel

__all__ = ["Chil", "ChilState"]


@dataclass(frozen=True)
class ChilState:
    """After k iterates: ``p_mA2`` is what to apply next; the last iterate is (p_prev, w_prev)."""

    p_mA2: np.ndarray
    p_prev: np.ndarray | None
    w_prev: np.ndarray | None
    grad: np.ndarray  # dW/dP estimate per ring (1/mA^2)
    right_branch: np.ndarray  # rings moved to the right branch by a switch
    just_switched: np.ndarray  # rings switched by the last update
    warm_sign: np.ndarray | None = None  # warm start: slope sign of each ring, used at the first reading


@dataclass(frozen=True, kw_only=True)
class Chil(Hyperparameters):
    """The paper's ChiL update rule (module docstring), as a programming method.

    eta : learning rate (paper: 0.5).
    max_step_mA2 : cap on |P_k+1 - P_k| per iteration (mA^2); "linewidth" (default) = the model's
        resonance FWHM in P; None = no cap.
    """

    name: ClassVar[str] = "chil"
    one_shot: ClassVar[bool] = False

    eta: float = 0.5
    max_step_mA2: float | str | None = "linewidth"

    def __post_init__(self):
        check_fraction("eta", self.eta)
        m = self.max_step_mA2
        if m != "linewidth" and m is not None and not (isinstance(m, (int, float)) and np.isfinite(m) and m > 0):
            raise ValueError(f"max_step_mA2 must be a positive number of mA^2, 'linewidth' or None, got {m!r}")

    def step_cap_mA2(self, model: OneRingModel) -> float | None:
        """The step cap (mA^2) for ``model``: one resonance line width in P for "linewidth"."""
        return model.linewidth_mA2 if self.max_step_mA2 == "linewidth" else self.max_step_mA2  # type: ignore[return-value]

    def init(self, problem: Problem, p0_mA2, *, hint: StartHint | None = None) -> ChilState:
        """Start at ``p0_mA2``. Without a hint the first gradient is -G_max (the steep left branch);
        a hint's gradient is used as given, its slope signs give the model's slope at the first reading."""
        p0 = problem.start(p0_mA2)
        grad = np.full(p0.shape, -problem.model.g_max_per_mA2)
        sign = None
        if hint is not None and hint.gradient_per_mA2 is not None:
            grad = np.broadcast_to(np.asarray(hint.gradient_per_mA2, dtype=float), p0.shape).copy()
        elif hint is not None and hint.slope_sign is not None:
            sign = np.broadcast_to(np.asarray(hint.slope_sign, dtype=float), p0.shape)
        right = np.zeros(p0.shape, bool) if sign is None else sign > 0
        return ChilState(
            p_mA2=p0,
            p_prev=None,
            w_prev=None,
            grad=grad,
            right_branch=right,
            just_switched=np.zeros(p0.shape, bool),
            warm_sign=sign,
        )

    def ask(self, problem: Problem, s: ChilState) -> Ask:
        """The controls of the next iterate, and the weights the secant predicts there."""
        expected = None if s.w_prev is None else s.w_prev + s.grad * (s.p_mA2 - s.p_prev)
        return Ask(p_mA2=s.p_mA2, expected=expected, jump=np.any(s.just_switched, axis=(-2, -1)))

    def tell(self, problem: Problem, s: ChilState, p_mA2, w) -> ChilState:
        """Secant gradient, Newton-like step, right-branch switch."""
        p, w = np.asarray(p_mA2, dtype=float), np.asarray(w, dtype=float)
        model, target = problem.model, problem.target
        usable = np.isfinite(w)
        err = np.where(usable, w - target, 0.0)
        if s.warm_sign is not None and s.p_prev is None:
            shape = LineShape.from_model(model, full_depth=True)
            grad = np.where(
                usable,
                shape.slope_per_mA2(
                    w, sign=s.warm_sign, g_min_per_mA2=model.g_min_per_mA2, g_max_per_mA2=model.g_max_per_mA2
                ),
                s.grad,
            )
        else:
            grad = self._gradient(problem, s, p, w, usable)
        p_next, right, switched = self._update(problem, s, p, err, grad)
        w_keep = np.where(usable, w, target if s.w_prev is None else s.w_prev)
        return ChilState(p_mA2=p_next, p_prev=p, w_prev=w_keep, grad=grad, right_branch=right, just_switched=switched)

    def _gradient(self, problem: Problem, s: ChilState, p, w, usable) -> np.ndarray:
        """Secant gradient (eq. 1) with its magnitude clamped to [G_min, G_max]; kept where it cannot be formed."""
        m = problem.model
        if s.p_prev is None:
            return s.grad
        dp = p - s.p_prev
        valid = (np.abs(dp) > 1e-9) & usable
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.where(valid, (w - s.w_prev) / np.where(valid, dp, 1.0), s.grad)
        sign = np.where(g == 0, np.sign(s.grad), np.sign(g))
        # a ring held at P = 0 on the left branch with its weight above target must heat up:
        # there the slope is negative (otherwise a wrong secant sign would hold it at 0 for ever)
        held_at_zero = (p <= 1e-9) & usable & (w > problem.target) & ~s.right_branch
        sign = np.where(held_at_zero, -1.0, sign)
        g = sign * np.clip(np.abs(g), m.g_min_per_mA2, m.g_max_per_mA2)
        # the secant across a branch switch spans the resonance: on the right branch dW/dP > 0
        return np.where(s.just_switched, m.g_max_per_mA2, g)

    def _update(self, problem: Problem, s: ChilState, p, err, grad):
        """Newton-like step (eq. 2), step cap, right-branch switch, limits."""
        step = -self.eta * err / grad
        cap = self.step_cap_mA2(problem.model)
        if cap is not None:
            step = np.clip(step, -cap, cap)
        p_next = p + step
        switch = (p <= 1e-9) & (err < 0) & (p_next < 0) & ~s.right_branch
        p_next = np.where(switch, problem.model.p_switch_mA2, p_next)
        return problem.limits.clip(p_next), s.right_branch | switch, switch
