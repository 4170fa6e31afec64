"""The one result type every programming method returns."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from chil.chip import Counters
from chil.metrics import bit_precision, bits_from_rmse

__all__ = ["StopReason", "Outcome", "ProgramResult", "History", "worst"]


class StopReason(enum.Enum):
    """Why a programming run's loop stopped (``RUNNING`` while it runs). Not converging is a reason, never an
    exception; whether the run gave the caller what was asked is its :class:`Outcome`."""

    RUNNING = "running"
    TARGET_REACHED = "stopped at the target precision"
    NO_PROGRESS = "stopped when the precision stopped improving"
    MAX_ITERATIONS = "stopped at the iteration limit"
    TIME_LIMIT = "stopped at the lab-time limit"
    STOPPED = "stopped by the callback"
    ONE_SHOT = "one-shot method: applied once and measured"
    NO_READINGS = "stopped: no ring gave a usable reading"
    INSTRUMENT_ERROR = "stopped by an instrument error"


class Outcome(enum.Enum):
    """What a finished run gave: the requested precision, or why not (the CLI's exit code follows it)."""

    REACHED = "reached the requested precision"
    NOT_REACHED = "did not reach the requested precision"
    INFEASIBLE = "some rings cannot reach their targets within the heater limits"
    FAULT = "hardware fault detected"


#: Outcomes, most severe first: a batch of trials has the outcome of its worst trial.
OUTCOME_SEVERITY = (Outcome.FAULT, Outcome.INFEASIBLE, Outcome.NOT_REACHED, Outcome.REACHED)
#: Stop reasons, most telling first: a batch of trials is summarised by the first of its trials' reasons.
REASON_SEVERITY = (
    StopReason.INSTRUMENT_ERROR,
    StopReason.NO_READINGS,
    StopReason.TIME_LIMIT,
    StopReason.MAX_ITERATIONS,
    StopReason.STOPPED,
    StopReason.NO_PROGRESS,
    StopReason.ONE_SHOT,
    StopReason.TARGET_REACHED,
    StopReason.RUNNING,
)


def worst(values, order: tuple):
    """The first member of ``order`` among ``values`` (the summary of a batch of trials)."""
    present = set(values)
    return next(v for v in order if v in present)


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
        """Measured precision of every iterate (bit, paper eq. 3)."""
        return bits_from_rmse(self.rmse)

    def __len__(self) -> int:
        return len(self.rmse)


@dataclass(frozen=True)
class ProgramResult:
    """Outcome of programming a target onto a chip.

    Arrays have the chip's control shape (…, rows, cols); leading dimensions are trials.
    ``outcome`` says what the run gave (reached / not reached / infeasible / fault) and ``stop_reason`` why its
    loop stopped; ``trial_outcome`` and ``trial_stop_reason`` hold them per trial.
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
    outcome: Outcome
    stop_reason: StopReason
    message: str
    target: np.ndarray
    p_mA2: np.ndarray
    weights: np.ndarray
    history: History
    iterations: np.ndarray
    counters: Counters
    calibration: Counters = field(default_factory=Counters)
    trial_outcome: tuple = ()
    trial_stop_reason: tuple = ()
    flagged_rings: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    healthy: np.ndarray | None = None
    common_mode: tuple = ()
    requested_bits: float = 9.0
    infeasible: tuple = ()
    plan: dict | None = None

    def reached_per_trial(self) -> np.ndarray:
        """Per trial: the outcome is REACHED (measured precision >= ``requested_bits``, no fault, all in reach)."""
        outcomes = self.trial_outcome or (self.outcome,)
        return np.asarray([o is Outcome.REACHED for o in outcomes]).reshape(np.shape(self.bits_per_trial()))

    @property
    def reached(self) -> bool:
        """Every trial reached the requested precision, whatever rule ended it."""
        return self.outcome is Outcome.REACHED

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
        """Measured precision of every trial (bit), over all its rings."""
        return bit_precision(self.weights, self.target)

    def iterations_to(self, bits: float) -> np.ndarray:
        """First iteration at which the measured precision reached ``bits`` (per trial; -1 if never)."""
        reached = self.history.bits >= bits
        first = np.argmax(reached, axis=0)
        return np.where(np.any(reached, axis=0), first, -1)

    def summary(self) -> dict:
        """The result as plain data: outcome, stop reason, precision, iterations, costs (programming and
        calibration apart), flags, plan."""
        it9 = self.iterations_to(9.0)
        reached = it9[it9 >= 0] if np.ndim(it9) else ([it9] if it9 >= 0 else [])
        return {
            "method": self.method,
            "outcome": self.outcome.name,
            "stop_reason": self.stop_reason.name,
            "message": self.message,
            "reached": self.reached,
            "requested_bits": self.requested_bits,
            "bits": self.bits,
            "iterations": float(np.median(self.iterations)),
            "iterations_to_9bit": float(np.median(reached)) if len(reached) else None,
            "programming": self.counters.as_dict(),
            "calibration": self.calibration.as_dict(),
            "lab_time_s": self.counters.lab_time_s + self.calibration.lab_time_s,
            "flagged_rings": {str(k): v for k, v in self.flagged_rings.items()},
            "bits_healthy": self.bits_healthy,
            "common_mode": [
                {"iteration": k, "trial": list(t), "factor": f, "channels": list(c)} for k, t, f, c in self.common_mode
            ],
            "infeasible_rings": list(self.infeasible),
            "plan": self.plan,
        }
