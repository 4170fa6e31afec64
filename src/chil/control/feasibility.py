"""Why a target could not be reached: per-ring feasibility diagnosis (Supplementary 7).

The control variable P = I^2 lives in [0, P_max] (and the bank's total power budget).
A ring's target leaves the feasible region when

* the heater limit is reached: the chip is so cold (or the ring so blue) that even
  P_max does not red-shift the resonance far enough (``Reason.HEATER_LIMIT``, or
  ``Reason.POWER_BUDGET`` when the bank's total heater power is what binds);
* the resonance has passed the laser: the chip is so warm that the resonance sits red
  of the laser at zero current, so heating only moves it further away and weights
  below the zero-current weight cannot be reached (``Reason.PAST_LASER``);
* the target is above the highest weight the ring reaches on either branch
  (``Reason.ABOVE_MAX_WEIGHT``);
* the resonance is lost: every reading stayed at the off-resonance level although P moved
  over more than a line width, so no step the controller can take brings the resonance
  back to the laser (``Reason.OFF_RESONANCE``; e.g. a large cold step of the chip).

The diagnosis uses only what the controller measured (the run's history of controls
and measured weights) plus the one-ring model and the chip's limits: no hidden twin
state. The driver runs it at the end of every programming run and turns it into the
trials' status (INFEASIBLE), so a run whose target is infeasible never ends looking like a
success.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from chil.chip import ChipLimits
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.control.result import ProgramResult

__all__ = ["Reason", "RingDiagnosis", "FeasibilityReport", "diagnose", "line_width_nm"]


class Reason(enum.Enum):
    """Why a ring cannot reach its target within the heater limits (the value is the readable cause)."""

    HEATER_LIMIT = "heater current limit reached: the resonance cannot be red-shifted far enough"
    POWER_BUDGET = "total heater power budget reached: the resonance cannot be red-shifted far enough"
    PAST_LASER = "weight unreachable at zero current: the resonance has passed the laser (chip too warm)"
    ABOVE_MAX_WEIGHT = "target above the highest weight measured on either branch of the tuning curve"
    OFF_RESONANCE = (
        "resonance lost: the weight stayed at its off-resonance level while P moved over a line width, "
        "so the resonance sits several line widths from the laser (beyond the heater range, or the chip's "
        "temperature moved); re-initialise the chip"
    )
    NOT_CONVERGED = (
        "held at a limit, but the run measured weights closer to the target away from it: the "
        "target is reachable and the controller did not converge (not a feasibility limit)"
    )


@dataclass(frozen=True)
class RingDiagnosis:
    """One ring that cannot reach its target. ``index`` is (trial…, row, col)."""

    index: tuple
    reason: Reason
    target: float
    weight: float  # closest measured weight
    p_mA2: float  # control at the end of the run
    detail: str

    def as_dict(self) -> dict:
        return {
            "index": list(self.index),
            "reason": self.reason.name,
            "target": self.target,
            "weight": self.weight,
            "p_mA2": self.p_mA2,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class FeasibilityReport:
    """feasible: (trials…) bool, True where no ring is limit-bound; rings: the infeasible rings."""

    feasible: np.ndarray
    rings: tuple

    @property
    def feasible_fraction(self) -> float:
        return float(np.mean(self.feasible))

    def counts(self) -> dict:
        """Number of infeasible rings per reason name."""
        out = {r.name: 0 for r in Reason}
        for d in self.rings:
            out[d.reason.name] += 1
        return out


def line_width_nm(model: OneRingModel) -> float:
    """Resonance FWHM (nm) implied by the model for a full-depth dip (:class:`LineShape`)."""
    return LineShape.from_model(model, full_depth=True).fwhm_nm


def diagnose(
    result: ProgramResult, model: OneRingModel, limits: ChipLimits, *, weight_tolerance: float = 0.01
) -> FeasibilityReport:
    """Find the rings whose error exceeds ``weight_tolerance`` while held at a limit, and say why.

    A ring is judged where the run ended, or, if it ended away from every limit, at the
    history sample where its measured error was smallest: a controller that keeps trying
    the other branch of a ring whose target is out of reach ends away from the limit, but
    came closest at it.
    """
    if weight_tolerance <= 0:
        raise ValueError(f"weight_tolerance must be > 0, got {weight_tolerance}")
    p = result.history.p_mA2  # (K+1, …, rows, cols)
    w = result.history.weights
    target = np.broadcast_to(result.target, p.shape[1:])
    p_max = np.broadcast_to(limits.p_max_mA2, p.shape)
    budget = np.asarray(limits.total_power(p) >= limits.total_power_mW * (1 - 1e-6))  # (K+1, …)
    budget = np.broadcast_to(budget[..., None, None], p.shape)
    at_limit = (p >= p_max * (1 - 1e-6)) | (p <= 1e-9) | budget
    k_best = np.argmin(np.where(np.isfinite(w), np.abs(w - target), np.inf), axis=0)
    k_judge = np.where(at_limit[-1], len(p) - 1, k_best)[None]
    p_end, w_end = np.take_along_axis(p, k_judge, 0)[0], np.take_along_axis(w, k_judge, 0)[0]
    in_error = np.abs(w_end - target) > weight_tolerance
    at_max = p_end >= p_max[0] * (1 - 1e-6)
    at_zero = p_end <= 1e-9
    budget = np.take_along_axis(budget, k_judge, 0)[0]
    shape = LineShape.from_model(model, full_depth=True)
    rings = []
    for idx in map(tuple, np.argwhere(in_error & (at_max | at_zero | budget))):
        hist = (slice(None),) + idx
        rings.append(
            _one_ring(
                idx,
                p[hist],
                w[hist],
                float(target[idx]),
                int(k_judge[(0,) + idx]),
                at_max[idx],
                at_zero[idx],
                budget[idx],
                shape,
                weight_tolerance,
            )
        )
    judged = {d.index for d in rings}
    for idx in map(tuple, np.argwhere(in_error & _off_resonance(p, w, shape))):
        if idx not in judged:
            hist = (slice(None),) + idx
            rings.append(
                RingDiagnosis(
                    idx,
                    Reason.OFF_RESONANCE,
                    float(target[idx]),
                    float(w[hist][-1]),
                    float(p[hist][-1]),
                    f"weight >= {OFF_RESONANCE_WEIGHT} at the last readings while "
                    f"P moved over more than the line width ({shape.fwhm_mA2:.1f} mA^2)",
                )
            )
    feasible = np.ones(p_end.shape[:-2], bool)
    for d in rings:
        if d.reason is not Reason.NOT_CONVERGED:
            feasible[d.index[:-2]] = False
    return FeasibilityReport(feasible=feasible, rings=tuple(rings))


#: A reading at or above this weight is off resonance: u = 2 delta / FWHM > 7, i.e. more than 3.5 line widths away.
OFF_RESONANCE_WEIGHT = 0.98


def _off_resonance(p, w, shape: LineShape) -> np.ndarray:
    """Rings whose readings stayed off resonance since some iterate on while P moved over more than one line width
    (the trailing run of off-resonance readings: a resonance lost in the middle of a run counts too)."""
    with np.errstate(invalid="ignore"):
        far = np.where(np.isfinite(w), w >= OFF_RESONANCE_WEIGHT, True)
    trailing = np.flip(np.cumprod(np.flip(far, axis=0), axis=0), axis=0).astype(bool)  # far from k on to the end
    lo = np.min(np.where(trailing, p, np.inf), axis=0)
    hi = np.max(np.where(trailing, p, -np.inf), axis=0)
    return trailing[-1] & (hi - lo > shape.fwhm_mA2)


def _one_ring(idx, p_hist, w_hist, target, k_judge, at_max, at_zero, budget, shape: LineShape, tol) -> RingDiagnosis:
    ring = tuple(int(i) for i in idx)
    w_end, p_end = float(w_hist[k_judge]), float(p_hist[k_judge])
    # evidence: a weight on the target's side of the judged weight, measured away from the limit
    away = np.abs(p_hist - p_end) > 1e-6
    better = (w_hist < w_end - tol) if w_end > target else (w_hist > w_end + tol)
    if np.any(away & better):
        k = int(np.argmin(np.abs(np.where(away & better, w_hist, np.inf) - target)))
        return RingDiagnosis(
            ring,
            Reason.NOT_CONVERGED,
            target,
            float(w_hist[k]),
            p_end,
            f"held at P = {p_end:.2f} mA^2 with weight {w_end:.4f}, but measured {w_hist[k]:.4f} "
            f"at P = {p_hist[k]:.2f} mA^2 (target {target:.4f})",
        )
    if w_end < target:
        best = float(np.max(w_hist))
        return RingDiagnosis(
            ring,
            Reason.ABOVE_MAX_WEIGHT,
            target,
            best,
            p_end,
            f"target {target:.4f} > highest measured weight {best:.4f} (both branches tried)",
        )
    if at_zero:
        near0 = p_hist <= 1e-9
        w0 = float(np.min(w_hist[near0]))
        shift = float(shape.detuning_nm(w0))
        return RingDiagnosis(
            ring,
            Reason.PAST_LASER,
            target,
            w0,
            p_end,
            f"weight at P = 0 is {w0:.4f} > target {target:.4f} and heating raises it: resonance "
            f"about {shift:.3f} nm red of the laser (model line width {shape.fwhm_nm:.3f} nm)",
        )
    reason = Reason.HEATER_LIMIT if at_max else Reason.POWER_BUDGET
    limit = f"P = {p_end:.2f} mA^2" + (" (current limit)" if at_max else " (bank power budget)")
    return RingDiagnosis(
        ring, reason, target, w_end, p_end, f"weight {w_end:.4f} > target {target:.4f} at {limit}: more heating needed"
    )
