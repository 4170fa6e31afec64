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

import numpy as np
from scipy.linalg import hadamard

from chil.control.method import Ask
from chil.control.methods.finite_difference import GradientState, newton_step
from chil.control.model.one_ring import OneRingModel

__all__ = ["Dither", "walsh_codes"]


def walsh_codes(n: int) -> np.ndarray:
    """(L, n) matrix of n zero-mean, mutually orthogonal +-1 codes of length L = 2^ceil(log2(n + 1))."""
    if n < 1:
        raise ValueError(f"need at least one code, got n = {n}")
    length = 1 << int(np.ceil(np.log2(n + 1)))
    return hadamard(length)[:, 1 : n + 1].astype(float)


class Dither:
    """Dithering as a programming method (module docstring)."""

    name = "dither"
    one_shot = False

    def __init__(self, model: OneRingModel, target, limits, *, eta: float = 0.3, amplitude_mA2: float = 0.3):
        if not 0 < eta <= 1:
            raise ValueError(f"eta must be in (0, 1], got {eta}")
        if not amplitude_mA2 > 0:
            raise ValueError(f"amplitude_mA2 must be > 0 mA^2, got {amplitude_mA2}")
        self.model, self.limits = model, limits
        self.target = np.asarray(target, dtype=float)
        self.eta, self.amplitude_mA2 = float(eta), float(amplitude_mA2)
        self.codes = walsh_codes(self.target.shape[-1])  # (L, cols)

    @property
    def options(self) -> dict:
        return {"eta": self.eta, "amplitude_mA2": self.amplitude_mA2}

    def init(self, p0_mA2, *, hint=None) -> GradientState:
        return GradientState(p_mA2=self.limits.clip(np.broadcast_to(np.asarray(p0_mA2, float), self.target.shape)))

    def ask(self, s: GradientState) -> Ask:
        if s.phase == 0:
            return Ask(p_mA2=s.p_mA2)
        q = s.p_mA2 + self.amplitude_mA2 * self.codes[s.phase - 1]  # code of column j on every row's ring j
        return Ask(p_mA2=self.limits.clip(q), probe=True)

    def tell(self, s: GradientState, p_mA2, w) -> GradientState:
        if s.phase == 0:
            return GradientState(p_mA2=s.p_mA2, phase=1, w_base=np.asarray(w, float), g=np.zeros_like(s.p_mA2))
        length = len(self.codes)
        w = np.where(np.isfinite(w), w, np.nan)  # an unusable probe reading leaves that ring without a gradient
        g = s.g + self.codes[s.phase - 1] * w / (self.amplitude_mA2 * length)
        if s.phase < length:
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
