"""The one stop rule of every programming run, and the only place where a run's stop reason and outcome are
decided.

A run measures an *iterate* (the weights at the controls a method chose) once per iteration.
After each iterate, every trial still RUNNING is checked, in this order (the first that applies
ends the trial; :func:`decide`):

1. ONE_SHOT: a one-shot method (a lookup table) has been applied and measured;
2. TARGET_REACHED: the measured precision of the counted rings reached ``target_bits + margin_bits``;
   the driver then confirms the stop with a verification reading, and a trial whose verification falls
   below ``target_bits`` goes on while it has iterations left (:func:`unconfirmed`);
3. NO_PROGRESS: ``patience`` iterates without a ``min_improvement`` relative RMSE improvement (not while
   a suspected common-mode change is being re-measured); once the precision has passed the requested
   precision plus the margin, ``patience_at_target`` iterates (the run stops when it stops gaining and
   settles on its best iterate);
4. MAX_ITERATIONS: ``max_iterations`` control updates were made;
5. TIME_LIMIT: the next iterate and the verification reading would not fit in ``max_lab_time_s``
   of lab time (:func:`fits`, the one budget rule);
6. NO_READINGS: no ring gave a usable reading (nothing left to program).

A callback that returns True ends every running trial STOPPED (:func:`stopped`). When the run ends,
:func:`final` decides every trial's :class:`Outcome` (FAULT on hardware evidence, INFEASIBLE where rings
cannot reach their targets, else REACHED or NOT_REACHED by the requested precision); an instrument error
ends every trial INSTRUMENT_ERROR with outcome FAULT.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from chil.control.result import OUTCOME_SEVERITY, REASON_SEVERITY, Outcome, StopReason, worst
from chil.metrics import bits_from_rmse

__all__ = [
    "StopRule",
    "IterateFacts",
    "EndFacts",
    "decide",
    "stopped",
    "unconfirmed",
    "resume",
    "final",
    "fits",
    "summary",
]


@dataclass(frozen=True)
class StopRule:
    """When a trial ends (see the module docstring).

    target_bits : the precision to stop at (bit): a trial stops once its measured precision reaches
        ``target_bits + margin_bits``, confirmed by a verification reading of at least ``target_bits``;
        None: no target, the run goes on while it gains.
    margin_bits : how far above ``target_bits`` a trial must measure before it stops (bit; the noise of one
        iterate's reading must not make the verification reading fall below the target).
    patience : iterates without a ``min_improvement`` relative RMSE improvement before NO_PROGRESS.
    patience_at_target : the same once the measured precision has passed the requested precision plus
        ``margin_bits`` (None: ``patience``): the run stops when it stops gaining.
    min_improvement : relative RMSE improvement that counts as progress (0.02 = 2 %).
    max_iterations : control updates per trial at most.
    max_lab_time_s : lab-time budget of the run (s); None: no limit.
    """

    target_bits: float | None = None
    margin_bits: float = 0.5
    patience: int = 8
    patience_at_target: int | None = None
    min_improvement: float = 0.02
    max_iterations: int = 50
    max_lab_time_s: float | None = None

    def __post_init__(self):
        if self.target_bits is not None and not (np.isfinite(self.target_bits) and 0 < self.target_bits <= 50):
            raise ValueError(f"target_bits must be a precision in (0, 50] bit (or None), got {self.target_bits}")
        if not (np.isfinite(self.margin_bits) and 0 <= self.margin_bits <= 10):
            raise ValueError(f"margin_bits must be in [0, 10] bit, got {self.margin_bits}")
        if int(self.patience) < 1:
            raise ValueError(f"patience must be >= 1 iteration, got {self.patience}")
        if self.patience_at_target is not None and int(self.patience_at_target) < 1:
            raise ValueError(f"patience_at_target must be >= 1 iteration (or None), got {self.patience_at_target}")
        if not 0 <= self.min_improvement < 1:
            raise ValueError(f"min_improvement must be in [0, 1) (a relative RMSE change), got {self.min_improvement}")
        if int(self.max_iterations) < 0:
            raise ValueError(f"max_iterations must be >= 0, got {self.max_iterations}")
        if self.max_lab_time_s is not None and not self.max_lab_time_s > 0:
            raise ValueError(f"max_lab_time_s must be > 0 s (or None for no limit), got {self.max_lab_time_s}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The rule's field names (accepted as options by every method)."""
        return tuple(f.name for f in fields(cls))

    def with_options(self, options: dict) -> tuple[StopRule, dict]:
        """This rule with the stop-rule fields found in ``options`` replaced; returns (rule, other options)."""
        mine = {k: options[k] for k in self.names() if k in options}
        rest = {k: v for k, v in options.items() if k not in mine}
        return (replace(self, **mine) if mine else self), rest

    def improved(self, rmse, best_rmse) -> np.ndarray:
        """Per trial: ``rmse`` improves on ``best_rmse`` by at least ``min_improvement`` (relative)."""
        with np.errstate(invalid="ignore"):
            return np.asarray(rmse) < np.asarray(best_rmse) * (1.0 - self.min_improvement)

    def threshold_bits(self) -> float | None:
        """The measured precision at which a trial stops (bit): ``target_bits + margin_bits``, or None."""
        return None if self.target_bits is None else self.target_bits + self.margin_bits


def fits(rule: StopRule, *, elapsed_s: float, cost_s: float) -> bool:
    """Whether ``cost_s`` more lab time fits in the rule's budget after ``elapsed_s`` (always, without one)."""
    return rule.max_lab_time_s is None or elapsed_s + cost_s <= rule.max_lab_time_s


@dataclass(frozen=True)
class IterateFacts:
    """What the iterate just measured shows, per trial (…): everything :func:`decide` decides from.

    rmse : RMSE of the counted rings (NaN: no ring gave a usable reading); best_rmse, since_best : the
    best RMSE before this iterate and the iterates since it; k : control updates made before this
    iterate; suspect : a common-mode change is suspected (the trial re-measures before it may stall);
    one_shot : the method is applied once; elapsed_s : lab time of the run so far (s);
    next_cost_s : lab time the next iterate and the verification reading are expected to take (s);
    requested_bits : the precision the caller asked for (bit).
    """

    rmse: np.ndarray
    best_rmse: np.ndarray
    since_best: np.ndarray
    k: int
    suspect: np.ndarray
    one_shot: bool
    elapsed_s: float
    next_cost_s: float
    requested_bits: float = 9.0


def decide(rule: StopRule, reason: np.ndarray, facts: IterateFacts) -> np.ndarray:
    """The per-trial stop reasons after an iterate: RUNNING trials that end get the first reason that applies."""
    r = np.asarray(facts.rmse, dtype=float)
    best = np.fmin(np.asarray(facts.best_rmse, dtype=float), r)
    with np.errstate(invalid="ignore", divide="ignore"):
        reached = np.zeros(r.shape, bool) if rule.target_bits is None else bits_from_rmse(r) >= rule.threshold_bits()
        settled = bits_from_rmse(best) >= facts.requested_bits + rule.margin_bits
    patience = np.where(settled & (rule.patience_at_target is not None), rule.patience_at_target or 0, rule.patience)
    stalled = ~rule.improved(r, facts.best_rmse) & (facts.since_best + 1 >= patience) & ~facts.suspect
    reasons = (
        (np.full(r.shape, facts.one_shot), StopReason.ONE_SHOT),
        (reached, StopReason.TARGET_REACHED),
        (stalled, StopReason.NO_PROGRESS),
        (np.full(r.shape, facts.k >= rule.max_iterations), StopReason.MAX_ITERATIONS),
        (np.full(r.shape, not fits(rule, elapsed_s=facts.elapsed_s, cost_s=facts.next_cost_s)), StopReason.TIME_LIMIT),
        (~np.isfinite(r), StopReason.NO_READINGS),
    )
    out = np.array(reason, dtype=object)
    running = out == StopReason.RUNNING
    for cond, why in reversed(reasons):  # the first reason that applies wins
        out[running & np.asarray(cond, bool)] = why
    return out


def stopped(reason: np.ndarray) -> np.ndarray:
    """Every RUNNING trial ends STOPPED (the callback asked for it)."""
    out = np.array(reason, dtype=object)
    out[out == StopReason.RUNNING] = StopReason.STOPPED
    return out


def unconfirmed(rule: StopRule, reason: np.ndarray, *, verified_bits, next_k: int, room: bool) -> np.ndarray:
    """Trials that stopped at the target but whose verification reading (``verified_bits``, per trial) fell
    below ``target_bits``, and that may go on: the next iterate (control updates ``next_k``) is within
    ``max_iterations`` and there is room in the lab-time budget."""
    if rule.target_bits is None or not room or next_k > rule.max_iterations:
        return np.zeros(np.shape(reason), bool)
    with np.errstate(invalid="ignore"):
        below = np.asarray(verified_bits) < rule.target_bits
    return (np.asarray(reason) == StopReason.TARGET_REACHED) & below


def resume(reason: np.ndarray, which) -> np.ndarray:
    """The trials in ``which`` RUNNING again (their stop was not confirmed)."""
    out = np.array(reason, dtype=object)
    out[np.asarray(which, bool)] = StopReason.RUNNING
    return out


@dataclass(frozen=True)
class EndFacts:
    """What the finished run shows per trial (…), for :func:`final`.

    bits : measured precision of the final weights over every ring; requested_bits : what was asked;
    n_hardware : rings with hardware evidence (the health monitor's flags, plan-ruled-out rings excluded);
    n_out_of_reach : rings the feasibility diagnosis found out of reach, plus flagged rings the channel
    plan had ruled out; chip_wide : at least half of the rings missed their targets in a failing trial
    (one cause of the chip, such as its temperature, not many broken heaters); ruled_out_missed : a ring
    the plan ruled out missed its target; no_light : the last iterate had no usable reading at all;
    instrument_error : an instrument failed (every trial).
    """

    bits: np.ndarray
    requested_bits: float
    n_hardware: np.ndarray
    n_out_of_reach: np.ndarray
    chip_wide: np.ndarray
    ruled_out_missed: np.ndarray
    no_light: np.ndarray
    instrument_error: bool = False


def final(reason: np.ndarray, facts: EndFacts) -> tuple[np.ndarray, np.ndarray]:
    """Every trial's (stop reason, outcome) once the run has ended.

    FAULT on hardware evidence: flagged rings (when a trial has both flagged rings and rings out of reach,
    the more numerous decides: a ring that does not respond because its resonance left the laser looks
    like a dead heater, and many rings out of reach at once point to one cause of the chip, not to many
    broken heaters), no light at all, or an instrument error; INFEASIBLE where rings are out of reach; else
    REACHED or NOT_REACHED by the requested precision.
    """
    why = np.array(reason, dtype=object)
    why[why == StopReason.RUNNING] = StopReason.STOPPED
    hw, reach, chip_wide = np.asarray(facts.n_hardware), np.asarray(facts.n_out_of_reach), np.asarray(facts.chip_wide)
    with np.errstate(invalid="ignore"):
        ok = np.asarray(facts.bits) >= facts.requested_bits
    out = np.full(np.shape(ok), Outcome.NOT_REACHED, dtype=object)
    out[ok] = Outcome.REACHED
    out[(reach > 0) | chip_wide | np.asarray(facts.ruled_out_missed)] = Outcome.INFEASIBLE
    out[((hw > 0) & (hw >= reach) & ~chip_wide) | np.asarray(facts.no_light)] = Outcome.FAULT
    if facts.instrument_error:
        why[...] = StopReason.INSTRUMENT_ERROR
        out[...] = Outcome.FAULT
    return why, out


def summary(reasons, outcomes) -> tuple[StopReason, Outcome]:
    """The run's stop reason and outcome from its trials' (the most telling reason, the worst outcome)."""
    return worst(reasons, REASON_SEVERITY), worst(outcomes, OUTCOME_SEVERITY)
