"""Dithering-based gradient estimation (Zhang et al. 2022): orthogonal codes and lock-in correlation.

Every iteration the weights are read at the current controls (the iterate), then all rings
are dithered at once: column j's rings carry the Walsh code c_j (a +-1 sequence of length
L, a power of two above ``cols``; row 0 of the Walsh matrix, all ones, is not used, so every
code has zero mean). For each of the L chips t the controls P + a c(t) are applied and the
weights read (probes). Lock-in correlation separates the rings that share an output:

    dW_ij/dP_ij = sum_t c_j(t) W_ij(t) / (a L)            (other columns' codes are orthogonal)

(L + 1) cols readings and L + 1 control updates per iteration, for every N: the cost grows
with the number of channels, not of rings. The measured gradient drives ChiL's Newton-like
step (:func:`.finite_difference.newton_step`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.linalg import hadamard

from chil.control.method import Ask, Hyperparameters, Problem, check_fraction
from chil.control.methods.finite_difference import GradientState, gradient_step

__all__ = ["Dither", "walsh_codes"]


def walsh_codes(n: int) -> np.ndarray:
    """(L, n) matrix of n zero-mean, mutually orthogonal +-1 codes of length L = 2^ceil(log2(n + 1))."""
    if n < 1:
        raise ValueError(f"need at least one code, got n = {n}")
    length = 1 << int(np.ceil(np.log2(n + 1)))
    return hadamard(length)[:, 1 : n + 1].astype(float)


@dataclass(frozen=True, kw_only=True)
class Dither(Hyperparameters):
    """Dithering as a programming method (module docstring).

    eta : fraction of the Newton-like step taken; amplitude_mA2 : the dither amplitude of each heater (mA^2).
    """

    name: ClassVar[str] = "dither"
    one_shot: ClassVar[bool] = False

    eta: float = 0.3
    amplitude_mA2: float = 0.3

    def __post_init__(self):
        check_fraction("eta", self.eta)
        if not self.amplitude_mA2 > 0:
            raise ValueError(f"amplitude_mA2 must be > 0 mA^2, got {self.amplitude_mA2}")

    def init(self, problem: Problem, p0_mA2, *, hint=None) -> GradientState:
        """Start at ``p0_mA2``: the iterate is read first."""
        return GradientState(p_mA2=problem.start(p0_mA2))

    def ask(self, problem: Problem, s: GradientState) -> Ask:
        """The iterate, or the next dither pattern (a probe)."""
        if s.phase == 0:
            return Ask(p_mA2=s.p_mA2)
        codes = walsh_codes(problem.target.shape[-1])  # (L, cols): code of column j on every row's ring j
        q = s.p_mA2 + self.amplitude_mA2 * codes[s.phase - 1]
        return Ask(p_mA2=problem.limits.clip(q), probe=True)

    def tell(self, problem: Problem, s: GradientState, p_mA2, w) -> GradientState:
        """The iterate's weights, the lock-in sums of the probes, the step after the last code."""
        if s.phase == 0:
            return GradientState(p_mA2=s.p_mA2, phase=1, w_base=np.asarray(w, float), g=np.zeros_like(s.p_mA2))
        codes = walsh_codes(problem.target.shape[-1])
        length = len(codes)
        w = np.where(np.isfinite(w), w, np.nan)  # an unusable probe reading leaves that ring without a gradient
        g = s.g + codes[s.phase - 1] * w / (self.amplitude_mA2 * length)
        if s.phase < length:
            return GradientState(p_mA2=s.p_mA2, phase=s.phase + 1, w_base=s.w_base, g=g)
        return GradientState(p_mA2=gradient_step(problem, s.p_mA2, s.w_base, g, eta=self.eta))
