"""The one stop rule of every programming run, and the only place where a run's status is decided.

A run measures an *iterate* (the weights at the controls a method chose) once per iteration.
After each iterate, every trial still RUNNING is checked, in this order (the first that applies
ends the trial; :func:`decide`):

1. ONE_SHOT: a one-shot method (a lookup table) has been applied and measured;
2. TARGET_REACHED: the measured precision of the counted rings reached ``target_bits``;
3. NO_PROGRESS: ``patience`` iterates without a ``min_improvement`` relative RMSE improvement
   (not while a suspected common-mode change is being re-measured);
4. MAX_ITERATIONS: ``max_iterations`` control updates were made;
5. TIME_LIMIT: the next iterate and the verification reading would not fit in ``max_lab_time_s``
   of lab time (:func:`fits`, the one budget rule);
6. FAULT: no ring gave a usable reading (nothing left to program).

A callback that returns True ends every running trial STOPPED (:func:`stopped`). When the run ends
(:func:`final`), a trial's status becomes FAULT where the health monitor found hardware evidence and
INFEASIBLE where rings cannot reach their targets; an instrument timeout ends every trial FAULT.
The whole run's status is the most severe of its trials' (:func:`summary_status`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from chil.control.result import Status
from chil.metrics import bits_from_rmse

__all__ = ["StopRule", "IterateFacts", "EndFacts", "decide", "stopped", "final", "fits", "summary_status", "SEVERITY"]

#: Status precedence, most severe first: the summary of a batch of trials is its most severe status.
SEVERITY = (
    Status.FAULT,
    Status.INFEASIBLE,
    Status.TIME_LIMIT,
    Status.MAX_ITERATIONS,
    Status.STOPPED,
    Status.NO_PROGRESS,
    Status.ONE_SHOT,
    Status.TARGET_REACHED,
    Status.RUNNING,
)


@dataclass(frozen=True)
class StopRule:
    """When a trial ends (see the module docstring).

    target_bits : stop once the measured precision reaches this (bit); None: run to the noise floor.
    patience : iterates without a ``min_improvement`` relative RMSE improvement before NO_PROGRESS.
    min_improvement : relative RMSE improvement that counts as progress (0.02 = 2 %).
    max_iterations : control updates per trial at most.
    max_lab_time_s : lab-time budget of the run (s); None: no limit.
    """

    target_bits: float | None = None
    patience: int = 8
    min_improvement: float = 0.02
    max_iterations: int = 50
    max_lab_time_s: float | None = None

    def __post_init__(self):
        if self.target_bits is not None and not np.isfinite(self.target_bits):
            raise ValueError(f"target_bits must be a finite number of bits (or None), got {self.target_bits}")
        if int(self.patience) < 1:
            raise ValueError(f"patience must be >= 1 iteration, got {self.patience}")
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
    next_cost_s : lab time the next iterate and the verification reading are expected to take (s).
    """

    rmse: np.ndarray
    best_rmse: np.ndarray
    since_best: np.ndarray
    k: int
    suspect: np.ndarray
    one_shot: bool
    elapsed_s: float
    next_cost_s: float


def decide(rule: StopRule, status: np.ndarray, facts: IterateFacts) -> np.ndarray:
    """The per-trial statuses after an iterate: RUNNING trials that end get the first reason that applies."""
    r = np.asarray(facts.rmse, dtype=float)
    with np.errstate(invalid="ignore"):
        reached = np.zeros(r.shape, bool) if rule.target_bits is None else bits_from_rmse(r) >= rule.target_bits
    stalled = ~rule.improved(r, facts.best_rmse) & (facts.since_best + 1 >= rule.patience) & ~facts.suspect
    reasons = (
        (np.full(r.shape, facts.one_shot), Status.ONE_SHOT),
        (reached, Status.TARGET_REACHED),
        (stalled, Status.NO_PROGRESS),
        (np.full(r.shape, facts.k >= rule.max_iterations), Status.MAX_ITERATIONS),
        (np.full(r.shape, not fits(rule, elapsed_s=facts.elapsed_s, cost_s=facts.next_cost_s)), Status.TIME_LIMIT),
        (~np.isfinite(r), Status.FAULT),
    )
    out = np.array(status, dtype=object)
    running = out == Status.RUNNING
    for cond, reason in reversed(reasons):  # the first reason that applies wins
        out[running & np.asarray(cond, bool)] = reason
    return out


def stopped(status: np.ndarray) -> np.ndarray:
    """Every RUNNING trial ends STOPPED (the callback asked for it)."""
    out = np.array(status, dtype=object)
    out[out == Status.RUNNING] = Status.STOPPED
    return out


@dataclass(frozen=True)
class EndFacts:
    """What the finished run shows per trial (…), for :func:`final`.

    n_hardware : rings with hardware evidence (the health monitor's flags, plan-ruled-out rings excluded);
    n_out_of_reach : rings the feasibility diagnosis found out of reach, plus flagged rings the channel
    plan had ruled out; chip_wide : at least half of the rings missed their targets in a failing trial
    (one cause of the chip, such as its temperature, not many broken heaters); ruled_out_missed : a ring
    the plan ruled out missed its target; timeout : an instrument timed out (every trial).
    """

    n_hardware: np.ndarray
    n_out_of_reach: np.ndarray
    chip_wide: np.ndarray
    ruled_out_missed: np.ndarray
    timeout: bool = False


def final(status: np.ndarray, facts: EndFacts) -> np.ndarray:
    """The per-trial statuses of the finished run: FAULT on hardware evidence, INFEASIBLE out of reach.

    When a trial has both, the more numerous decides: a ring that does not respond because its
    resonance left the laser looks like a dead heater, and many rings out of reach at once point to
    one cause of the chip, not to many broken heaters (``chip_wide``: INFEASIBLE).
    """
    out = np.array(status, dtype=object)
    hw, reach, chip_wide = np.asarray(facts.n_hardware), np.asarray(facts.n_out_of_reach), np.asarray(facts.chip_wide)
    out[out == Status.RUNNING] = Status.STOPPED
    out[(reach > 0) | chip_wide] = Status.INFEASIBLE
    out[(hw > 0) & (hw >= reach) & ~chip_wide] = Status.FAULT
    out[np.asarray(facts.ruled_out_missed) & (out != Status.FAULT)] = Status.INFEASIBLE
    if facts.timeout:
        out[...] = Status.FAULT
    return out


def summary_status(statuses) -> Status:
    """The most severe of the trials' statuses (``SEVERITY``)."""
    present = set(statuses)
    return next(s for s in SEVERITY if s in present) if present else Status.STOPPED
