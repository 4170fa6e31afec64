"""Finite-difference gradient programming (the approach of Bai et al. 2023, cited in the paper).

Every iteration the weights are read at the current controls (the iterate: identity inputs,
one reading per column); then every control variable is perturbed on its own by
``delta_mA2`` and the weight of that ring re-read with its channel's input (a probe: one
control update and one reading per ring): N + cols readings per iteration. The measured own
derivative dW_ij/dP_ij drives ChiL's Newton-like step, P <- P - eta (W - W_target) / g, with
|g| kept above the model's G_min so that a noisy gradient near the dip bottom cannot throw a
ring across the bank.

Parameters are tuned on the paper chip as described in docs/performance.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.control.method import Ask, Hyperparameters, Problem, check_fraction

__all__ = ["FiniteDifference", "GradientState", "newton_step", "gradient_step"]


@dataclass(frozen=True)
class GradientState:
    """p_mA2: the iterate's controls; phase 0 = the iterate is read next, q >= 1 = probe q next."""

    p_mA2: np.ndarray
    phase: int = 0
    w_base: np.ndarray | None = None  # weights read at the iterate
    g: np.ndarray | None = None  # gradient being measured (1/mA^2)


def newton_step(p_mA2, w, target, g, *, eta: float, g_floor_per_mA2: float, limits) -> np.ndarray:
    """ChiL's step P - eta (W - target) / g with |g| >= ``g_floor_per_mA2``; NaN weights: no step."""
    g = np.sign(np.where(g == 0, -1.0, g)) * np.maximum(np.abs(g), g_floor_per_mA2)
    step = np.where(np.isfinite(w) & np.isfinite(g), -eta * (w - target) / g, 0.0)
    return limits.clip(p_mA2 + step)


@dataclass(frozen=True, kw_only=True)
class FiniteDifference(Hyperparameters):
    """Finite differences as a programming method (module docstring).

    eta : fraction of the Newton-like step taken; delta_mA2 : the perturbation of each heater (mA^2).
    """

    name: ClassVar[str] = "finite-difference"
    one_shot: ClassVar[bool] = False

    eta: float = 0.8
    delta_mA2: float = 1.0

    def __post_init__(self):
        check_fraction("eta", self.eta)
        if not self.delta_mA2 > 0:
            raise ValueError(f"delta_mA2 must be > 0 mA^2, got {self.delta_mA2}")

    def init(self, problem: Problem, p0_mA2, *, hint=None) -> GradientState:
        """Start at ``p0_mA2``: the iterate is read first."""
        return GradientState(p_mA2=problem.start(p0_mA2))

    @staticmethod
    def _ring(problem: Problem, phase: int) -> tuple[int, int]:
        return divmod(phase - 1, problem.target.shape[-1])

    def ask(self, problem: Problem, s: GradientState) -> Ask:
        """The iterate, or the probe of the next ring (its column read alone)."""
        if s.phase == 0:
            return Ask(p_mA2=s.p_mA2)
        i, j = self._ring(problem, s.phase)
        q = s.p_mA2.copy()
        up = q[..., i, j] + self.delta_mA2 <= np.broadcast_to(problem.limits.p_max_mA2, q.shape)[..., i, j]
        q[..., i, j] += np.where(up, 1.0, -1.0) * self.delta_mA2
        return Ask(p_mA2=problem.limits.clip(q), columns=(j,), probe=True)

    def tell(self, problem: Problem, s: GradientState, p_mA2, w) -> GradientState:
        """The iterate's weights, one ring's derivative per probe, the step after the last probe."""
        if s.phase == 0:
            return GradientState(p_mA2=s.p_mA2, phase=1, w_base=np.asarray(w, float), g=np.zeros_like(s.p_mA2))
        assert s.g is not None and s.w_base is not None  # set when the iterate was told (phase 0)
        i, j = self._ring(problem, s.phase)
        g = s.g.copy()
        dp = np.asarray(p_mA2)[..., i, j] - s.p_mA2[..., i, j]
        w_ij = np.asarray(w, float)[..., i, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            g[..., i, j] = np.where(np.isfinite(w_ij), w_ij - s.w_base[..., i, j], np.nan) / np.where(
                dp != 0, dp, np.nan
            )
        if s.phase < problem.target.shape[-2] * problem.target.shape[-1]:
            return GradientState(p_mA2=s.p_mA2, phase=s.phase + 1, w_base=s.w_base, g=g)
        return GradientState(p_mA2=gradient_step(problem, s.p_mA2, s.w_base, g, eta=self.eta))


def gradient_step(problem: Problem, p_mA2, w, g, *, eta: float) -> np.ndarray:
    """The Newton-like step of a measured gradient ``g`` (NaN: not measured, taken as -G_min)."""
    g_min = problem.model.g_min_per_mA2
    return newton_step(
        p_mA2, w, problem.target, np.nan_to_num(g, nan=-g_min), eta=eta, g_floor_per_mA2=g_min, limits=problem.limits
    )
