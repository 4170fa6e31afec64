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

import numpy as np

from chil.control.method import Ask
from chil.control.model.one_ring import OneRingModel

__all__ = ["FiniteDifference", "GradientState", "newton_step"]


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


class FiniteDifference:
    """Finite differences as a programming method (module docstring)."""

    name = "finite-difference"
    one_shot = False

    def __init__(self, model: OneRingModel, target, limits, *, eta: float = 0.8, delta_mA2: float = 1.0):
        if not 0 < eta <= 1:
            raise ValueError(f"eta must be in (0, 1], got {eta}")
        if not delta_mA2 > 0:
            raise ValueError(f"delta_mA2 must be > 0 mA^2, got {delta_mA2}")
        self.model, self.limits = model, limits
        self.target = np.asarray(target, dtype=float)
        self.eta, self.delta_mA2 = float(eta), float(delta_mA2)
        self.n = self.target.shape[-2] * self.target.shape[-1]

    @property
    def options(self) -> dict:
        return {"eta": self.eta, "delta_mA2": self.delta_mA2}

    def init(self, p0_mA2, *, hint=None) -> GradientState:
        return GradientState(p_mA2=self.limits.clip(np.broadcast_to(np.asarray(p0_mA2, float), self.target.shape)))

    def _ring(self, phase: int) -> tuple[int, int]:
        return divmod(phase - 1, self.target.shape[-1])

    def ask(self, s: GradientState) -> Ask:
        if s.phase == 0:
            return Ask(p_mA2=s.p_mA2)
        i, j = self._ring(s.phase)
        q = s.p_mA2.copy()
        up = q[..., i, j] + self.delta_mA2 <= np.broadcast_to(self.limits.p_max_mA2, q.shape)[..., i, j]
        q[..., i, j] += np.where(up, 1.0, -1.0) * self.delta_mA2
        return Ask(p_mA2=self.limits.clip(q), columns=(j,), probe=True)

    def tell(self, s: GradientState, p_mA2, w) -> GradientState:
        if s.phase == 0:
            return GradientState(p_mA2=s.p_mA2, phase=1, w_base=np.asarray(w, float), g=np.zeros_like(s.p_mA2))
        assert s.g is not None and s.w_base is not None  # set when the iterate was told (phase 0)
        i, j = self._ring(s.phase)
        g = s.g.copy()
        dp = np.asarray(p_mA2)[..., i, j] - s.p_mA2[..., i, j]
        w_ij = np.asarray(w, float)[..., i, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            g[..., i, j] = np.where(np.isfinite(w_ij), w_ij - s.w_base[..., i, j], np.nan) / np.where(
                dp != 0, dp, np.nan
            )
        if s.phase < self.n:
            return GradientState(p_mA2=s.p_mA2, phase=s.phase + 1, w_base=s.w_base, g=g)
        p = newton_step(
            s.p_mA2,
            s.w_base,
            self.target,
            np.nan_to_num(g, nan=-self.model.g_min_per_mA2),
            eta=self.eta,
            g_floor_per_mA2=self.model.g_min_per_mA2,
            limits=self.limits,
        )
        return GradientState(p_mA2=p)
