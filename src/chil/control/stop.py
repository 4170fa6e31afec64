"""The one stop rule of every programming run, and the one status precedence.

A run measures an *iterate* (the weights at the controls a method chose) once per
iteration. After each iterate, every trial that is still running is checked, in this
order (the first that applies ends the trial):

1. TARGET_REACHED: the measured precision of the counted rings reached ``target_bits``;
2. NO_PROGRESS: ``patience`` iterates without a ``min_improvement`` relative RMSE improvement;
3. MAX_ITERATIONS: ``max_iterations`` control updates were made;
4. TIME_LIMIT: the next iteration and the verification reading would exceed
   ``max_lab_time_s`` of lab time;
5. FAULT: no ring gave a usable reading (nothing left to program).

When the run ends, a trial's status is replaced by FAULT if the health monitor flagged
hardware, or by INFEASIBLE if the feasibility diagnosis found rings that no control within
the limits can bring to their targets. The whole run's status is the most severe of its
trials' (:func:`summary_status`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from chil.control.result import Status
from chil.metrics import bits_from_rmse

__all__ = ["StopRule", "stop_status", "summary_status", "set_status", "SEVERITY"]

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
        return tuple(f.name for f in fields(cls))

    def with_options(self, options: dict) -> tuple[StopRule, dict]:
        """This rule with the stop-rule fields found in ``options`` replaced; returns (rule, other options)."""
        mine = {k: options[k] for k in self.names() if k in options}
        rest = {k: v for k, v in options.items() if k not in mine}
        return (replace(self, **mine) if mine else self), rest


def set_status(statuses: np.ndarray, where, status: Status | None) -> np.ndarray:
    """A copy of the per-trial object array ``statuses`` with ``status`` where ``where`` is True."""
    out = np.array(statuses, dtype=object)
    out[np.broadcast_to(np.asarray(where, dtype=bool), out.shape)] = status
    return out


def stop_status(
    rule: StopRule, *, rmse, best_rmse, since_best, k: int, lab_time_s: float | None, time_per_iteration_s: float
) -> np.ndarray:
    """Per-trial status after the iterate with RMSE ``rmse`` (…); None where the trial goes on.

    ``best_rmse`` / ``since_best``: best RMSE so far and iterates since it; ``k``: control updates
    made before this iterate; ``lab_time_s``: lab time of the run so far (s).
    """
    r = np.asarray(rmse, dtype=float)
    status = np.full(r.shape, None, dtype=object)
    with np.errstate(invalid="ignore"):
        if rule.target_bits is not None:
            status = set_status(status, bits_from_rmse(r) >= rule.target_bits, Status.TARGET_REACHED)
        improved = r < best_rmse * (1.0 - rule.min_improvement)
    free = status == None  # noqa: E711
    status = set_status(status, free & ~improved & (since_best + 1 >= rule.patience), Status.NO_PROGRESS)
    status = set_status(status, (status == None) & (k >= rule.max_iterations), Status.MAX_ITERATIONS)  # noqa: E711
    if rule.max_lab_time_s is not None and lab_time_s is not None:
        over = lab_time_s + 2 * time_per_iteration_s > rule.max_lab_time_s  # next iteration + verification
        status = set_status(status, (status == None) & over, Status.TIME_LIMIT)  # noqa: E711
    return set_status(status, (status == None) & ~np.isfinite(r), Status.FAULT)  # noqa: E711


def summary_status(statuses) -> Status:
    """The most severe of the trials' statuses (``SEVERITY``)."""
    present = set(statuses)
    return next(s for s in SEVERITY if s in present) if present else Status.STOPPED
