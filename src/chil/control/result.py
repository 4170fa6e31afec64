"""The one result type every programming method returns."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from chil.chip import Counters
from chil.metrics import bit_precision, bits_from_rmse

__all__ = ["Status", "ProgramResult", "History"]


class Status(enum.Enum):
    """Why a programming run ended (``RUNNING`` while it runs). Not converging is a status, never an exception.

    Whether the run reached the precision the caller asked for is ``ProgramResult.reached``:
    a run may end by its iteration limit with 10 bits, or stall far from its targets.
    """

    RUNNING = "running"
    TARGET_REACHED = "target precision reached"
    NO_PROGRESS = "no further improvement (no 2 % RMSE gain for `patience` iterations)"
    MAX_ITERATIONS = "iteration limit reached before the target precision"
    INFEASIBLE = "some rings cannot reach their targets within the heater limits"
    STOPPED = "stopped by the callback"
    TIME_LIMIT = "lab-time limit reached before the target precision"
    ONE_SHOT = "one-shot method: applied once and measured"
    FAULT = "hardware fault detected"


@dataclass(frozen=True)
class History:
    """Per-iteration record: iteration 0 is the first measurement at the initial controls.

    p_mA2 : (K + 1, …, rows, cols) controls applied at each measured iteration.
    weights : (K + 1, …, rows, cols) measured weights.
    rmse : (K + 1, …) RMSE of the measured weights against the target, over the rings in ``healthy``.
    healthy : (K + 1, …, rows, cols) rings counted in ``rmse`` at each iteration (usable reading, not
        flagged, not held at a limit); None means every ring.
    usable : (K + 1, …, rows, cols) readings that were usable; an unusable one (NaN/inf, dark laser
        channel) is recorded in ``weights`` as the ring's last usable reading. None means all.
    """

    p_mA2: np.ndarray
    weights: np.ndarray
    rmse: np.ndarray
    healthy: np.ndarray | None = None
    usable: np.ndarray | None = None

    @property
    def bits(self) -> np.ndarray:
        return bits_from_rmse(self.rmse)

    def __len__(self) -> int:
        return len(self.rmse)


@dataclass(frozen=True)
class ProgramResult:
    """Outcome of programming a target onto a chip.

    Arrays have the chip's control shape (…, rows, cols); leading dimensions are trials.
    ``iterations`` counts control updates after the initial measurement (per trial);
    ``counters`` holds the measurements and lab time spent by this run (calibration
    counted separately in ``calibration``).
    ``flagged_rings`` maps a ring's index (…, row, col) to the reason it was flagged;
    ``healthy`` is the mask of rings that were neither flagged nor held at a limit at the end
    (None: every ring); ``common_mode`` lists (iteration, trial index, factor, channels) of every
    common-mode change of the readings that was recognised and renormalised.
    ``requested_bits`` is the precision the caller asked for (default 9 measured bits);
    ``infeasible`` lists the rings the feasibility diagnosis found out of reach (as dicts:
    index, reason, target, weight, p_mA2, detail).
    ``plan`` is the channel plan the run was prepared with, as a report (feasible, channel wavelengths,
    the rings it ruled out with the weights each can reach), or None when no plan was made.
    """

    method: str
    status: Status
    message: str
    target: np.ndarray
    p_mA2: np.ndarray
    weights: np.ndarray
    history: History
    iterations: np.ndarray
    counters: Counters
    calibration: Counters = field(default_factory=Counters)
    trial_status: tuple = ()
    flagged_rings: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    healthy: np.ndarray | None = None
    common_mode: tuple = ()
    requested_bits: float = 9.0
    infeasible: tuple = ()
    plan: dict | None = None

    def reached_per_trial(self) -> np.ndarray:
        """Per trial: measured precision >= ``requested_bits``, and the trial ended neither FAULT nor INFEASIBLE."""
        ok = np.asarray(self.bits_per_trial()) >= self.requested_bits
        statuses = np.asarray(self.trial_status or (self.status,), dtype=object).reshape(np.shape(ok))
        return ok & (statuses != Status.FAULT) & (statuses != Status.INFEASIBLE)

    @property
    def reached(self) -> bool:
        """Every trial reached the requested precision (``reached_per_trial``), whatever rule ended it."""
        return bool(np.all(self.reached_per_trial()))

    @property
    def success(self) -> bool:
        """Same as ``reached``."""
        return self.reached

    @property
    def bits(self) -> float:
        """Measured precision pooled over every weight of every trial (paper eq. 3)."""
        return float(bit_precision(self.weights, self.target, axis=None))

    @property
    def bits_healthy(self) -> float:
        """Measured precision pooled over the healthy rings only (NaN if there is none)."""
        ok = (
            np.isfinite(self.weights)
            if self.healthy is None
            else (np.asarray(self.healthy) & np.isfinite(self.weights))
        )
        if not np.any(ok):
            return float("nan")
        return float(bits_from_rmse(np.sqrt(np.mean((self.weights[ok] - np.asarray(self.target)[ok]) ** 2))))

    def bits_per_trial(self) -> np.ndarray:
        return bit_precision(self.weights, self.target)

    def iterations_to(self, bits: float) -> np.ndarray:
        """First iteration at which the measured precision reached ``bits`` (per trial; -1 if never)."""
        reached = self.history.bits >= bits
        first = np.argmax(reached, axis=0)
        return np.where(np.any(reached, axis=0), first, -1)

    def summary(self) -> dict:
        it9 = self.iterations_to(9.0)
        reached = it9[it9 >= 0] if np.ndim(it9) else ([it9] if it9 >= 0 else [])
        return {
            "method": self.method,
            "status": self.status.name,
            "message": self.message,
            "reached": self.reached,
            "requested_bits": self.requested_bits,
            "bits": self.bits,
            "iterations": float(np.median(self.iterations)),
            "iterations_to_9bit": float(np.median(reached)) if len(reached) else None,
            "measurements": self.counters.measurements + self.calibration.measurements,
            "lab_time_s": self.counters.lab_time_s + self.calibration.lab_time_s,
            "flagged_rings": {str(k): v for k, v in self.flagged_rings.items()},
            "bits_healthy": self.bits_healthy,
            "common_mode": [
                {"iteration": k, "trial": list(t), "factor": f, "channels": list(c)} for k, t, f, c in self.common_mode
            ],
            "infeasible_rings": list(self.infeasible),
            "plan": self.plan,
        }
