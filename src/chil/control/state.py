"""The driver's state between two iterates of a programming run: what a callback sees.

:class:`RunState` is made of small parts: every trial's :class:`Best` iterate so far, the run's lab
:class:`Clock`, the :class:`Trace` of every iterate, and the method's and the health monitor's own
states. Per-trial stop reasons are :class:`chil.control.result.StopReason` values, ``RUNNING`` while the
trial runs; only :mod:`chil.control.stop` decides them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from chil.control.result import History, StopReason

__all__ = ["RunState", "Best", "Clock", "Trace", "start_state"]


@dataclass(frozen=True)
class Best:
    """Every trial's best iterate so far: its RMSE (…), iterates since it (…), controls (mA^2) and weights."""

    rmse: np.ndarray
    since: np.ndarray
    p_mA2: np.ndarray
    w: np.ndarray


@dataclass(frozen=True)
class Clock:
    """Lab time of the run: at the last iterate, the last cycle (probes included), the averaging it used."""

    prev_s: float = 0.0
    cycle_s: float = 0.0
    n_average: int | None = None  # readings averaged at the last iterate (the verification reading uses it too)


@dataclass(frozen=True)
class Trace:
    """Every iterate so far, oldest first: controls, cleaned weights, RMSE, rings counted, readings usable."""

    p: tuple = ()
    w: tuple = ()
    rmse: tuple = ()
    counted: tuple = ()
    usable: tuple = ()

    def add(self, p, w, rmse, counted, usable) -> Trace:
        """This trace with one more iterate."""
        return Trace(
            self.p + (p.copy(),),
            self.w + (w.copy(),),
            self.rmse + (rmse,),
            self.counted + (counted,),
            self.usable + (usable,),
        )

    def history(self) -> History:
        """The trace as a :class:`History` of stacked arrays."""
        return History(
            np.stack(self.p),
            np.stack(self.w),
            np.stack(self.rmse),
            healthy=np.stack(self.counted),
            usable=np.stack(self.usable),
        )

    def __len__(self) -> int:
        return len(self.rmse)


@dataclass(frozen=True)
class RunState:
    """The driver's state after ``k`` iterates.

    p_mA2 : the controls each trial holds now (its final controls once it stopped).
    reason : per trial, RUNNING or the StopReason that ended it.
    iterations : per trial, the control updates made before its last iterate.
    """

    k: int
    p_mA2: np.ndarray
    reason: np.ndarray
    iterations: np.ndarray
    best: Best
    clock: Clock
    trace: Trace
    method_state: Any = None
    monitor_state: Any = None

    @property
    def active(self) -> np.ndarray:
        """Per trial: still running."""
        return self.reason == StopReason.RUNNING

    def with_reason(self, reason: np.ndarray) -> RunState:
        """This state with the per-trial stop reasons ``reason`` (as decided by :mod:`chil.control.stop`)."""
        return dataclasses.replace(self, reason=reason)


def start_state(p0_mA2: np.ndarray, trials: tuple, *, method_state, monitor_state) -> RunState:
    """The state before the first iterate: every trial RUNNING at ``p0_mA2``."""
    return RunState(
        k=0,
        p_mA2=p0_mA2,
        reason=np.full(trials, StopReason.RUNNING, dtype=object),
        iterations=np.zeros(trials, int),
        best=Best(
            rmse=np.full(trials, np.inf), since=np.zeros(trials, int), p_mA2=p0_mA2, w=np.full(p0_mA2.shape, np.nan)
        ),
        clock=Clock(),
        trace=Trace(),
        method_state=method_state,
        monitor_state=monitor_state,
    )
