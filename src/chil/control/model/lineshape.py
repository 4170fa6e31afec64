"""The ring's resonance shape as the controller knows it, and the spectral windows it scans.

Everything the control layer assumes about a ring's line shape lives here: a Lorentzian
through-port dip

    w(delta) = 1 - A / (1 + (2 delta / FWHM)^2),     delta = laser - resonance (nm),

of depth A and full width at half depth FWHM, tuned by P = I^2 at gamma nm/mA^2. The
one-ring model (Supplementary 4) fixes all three: gamma from the resonance sweep, A from
the deepest point of the tuning curve, and FWHM from the steepest slope G_max, because the
slope of a Lorentzian peaks at |dw/d delta| = 2 * 0.6495 * A / FWHM (at u = 2 delta / FWHM
= 1 / sqrt 3), so FWHM = 1.299 A gamma / G_max.

Pure functions of those numbers; nothing here talks to a chip. The scan windows of the
initialisation, the model's resonance sweep and the drift compensation are here too, so
that one module states which part of the spectrum the controller looks at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "LORENTZ_MAX_SLOPE",
    "LineShape",
    "SCAN_BLUE_NM",
    "SCAN_RED_NM",
    "SCAN_STEP_NM",
    "scan_grid",
    "reachable_range",
]

#: max over u of 2u / (1 + u^2)^2 (at u = 1 / sqrt 3): the slope maximum of a unit Lorentzian dip.
LORENTZ_MAX_SLOPE = 0.6495190528383290

#: Spectral window of the initialisation scans relative to the channel band (nm). Zero-current
#: resonances are designed blue of their lasers (the paper chip's reddest ring sits up to
#: ~1.5 nm blue of its laser); the window must stay shorter than one FSR of the rings.
SCAN_BLUE_NM, SCAN_RED_NM, SCAN_STEP_NM = 1.5, 0.8, 0.002


def scan_grid(
    wavelengths_nm, *, blue_nm: float = SCAN_BLUE_NM, red_nm: float = SCAN_RED_NM, step_nm: float = SCAN_STEP_NM
) -> np.ndarray:
    """Uniform wavelength grid (nm) from ``blue_nm`` below the first channel to ``red_nm`` above the last."""
    wl = np.asarray(wavelengths_nm, dtype=float)
    return np.arange(wl[0] - blue_nm, wl[-1] + red_nm, step_nm)


def reachable_range(model) -> tuple[float, float] | None:
    """Lowest and highest weight the characterised ring reached in its tuning curve, if the model has one."""
    w = np.asarray(model.data.get("tuning_w", ()), dtype=float)
    w = w[np.isfinite(w)]
    return (float(w.min()), float(w.max())) if w.size >= 2 else None


@dataclass(frozen=True)
class LineShape:
    """Lorentzian dip of depth ``depth`` (0..1] and width ``fwhm_nm``, tuned at ``gamma_nm_per_mA2``."""

    depth: float
    fwhm_nm: float
    gamma_nm_per_mA2: float

    @classmethod
    def from_model(cls, model, *, full_depth: bool = False) -> LineShape:
        """The shape implied by a one-ring model: depth from its tuning curve (1 if it has none or
        ``full_depth``), FWHM = 2 * 0.6495 * depth * gamma / G_max."""
        w = np.asarray(model.data.get("tuning_w", ()), dtype=float)
        w = w[np.isfinite(w)]
        depth = 1.0 if (full_depth or w.size == 0) else float(np.clip(1.0 - np.min(w), 0.5, 1.0))
        fwhm = 2.0 * LORENTZ_MAX_SLOPE * depth * model.gamma_nm_per_mA2 / model.g_max_per_mA2
        return cls(depth=depth, fwhm_nm=fwhm, gamma_nm_per_mA2=float(model.gamma_nm_per_mA2))

    @property
    def fwhm_mA2(self) -> float:
        """The line width expressed in control power P (mA^2)."""
        return self.fwhm_nm / self.gamma_nm_per_mA2

    def weight(self, detuning_nm) -> np.ndarray:
        """Through-port weight at ``detuning_nm`` = laser - resonance (either sign)."""
        u = 2.0 * np.asarray(detuning_nm, dtype=float) / self.fwhm_nm
        return 1.0 - self.depth / (1.0 + u**2)

    def detuning_nm(self, w) -> np.ndarray:
        """|laser - resonance| (nm, >= 0) that gives weight ``w``; the inverse of :meth:`weight`.

        Weights are clipped to [1 - depth + 1e-6, 0.995]: below the dip bottom the detuning is 0,
        and near 1 the inverse diverges (the far tail carries no information about detuning).
        """
        w = np.clip(np.asarray(w, dtype=float), 1.0 - self.depth + 1e-6, 0.995)
        return 0.5 * self.fwhm_nm * np.sqrt(np.maximum(self.depth / (1.0 - w) - 1.0, 0.0))

    def slope_per_mA2(self, w, *, sign=-1.0, g_min_per_mA2: float = 0.0, g_max_per_mA2: float = np.inf) -> np.ndarray:
        """dW/dP (1/mA^2) at weight ``w`` on a branch: ``sign`` -1 left (resonance blue of the laser), +1 right.

        From the shape: |dw/dP| = gamma * (4 delta / FWHM^2) * depth / (1 + u^2)^2 at the detuning of
        ``w``; the magnitude is clamped to [g_min, g_max] (e.g. the model's gradient range).
        """
        delta = self.detuning_nm(w)
        u = 2.0 * delta / self.fwhm_nm
        mag = self.gamma_nm_per_mA2 * self.depth * (2.0 / self.fwhm_nm) * 2.0 * u / (1.0 + u**2) ** 2
        return np.sign(sign) * np.clip(mag, g_min_per_mA2, g_max_per_mA2)
