"""The programming-method protocol: what to set and read next (ask), what it learned (tell).

Every programming method — the paper's ChiL, chil-fast, the lookup tables, finite
differences, dithering — is a small object with a frozen state:

    state = method.init(p0_mA2, hint=None)      # nothing measured yet
    ask = method.ask(state)                      # an :class:`Ask`: controls to apply, what to read
    state = method.tell(state, p_mA2, w)         # the controls really applied, the weights read

One driver (:func:`chil.control.driver.drive`) owns the loop around it: limits, safe state,
timeouts, the health monitor, the stop rule, the history and the result. A method never
decides when to stop and never touches the chip, so the same object runs on the twin, on
the bench, and one iteration at a time from a notebook.

Arrays have the chip's control shape (…, rows, cols); leading dimensions are independent
trials run in lock-step. The driver freezes trials that have stopped by keeping their part
of the previous state (:func:`select_trials`), so methods need not know about stopping.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = ["Ask", "StartHint", "Method", "select_trials"]


@dataclass(frozen=True)
class Ask:
    """One request of a method to the driver.

    p_mA2 : controls to apply (…, rows, cols) in mA^2, within the chip's limits.
    columns : input channels to light one after the other (identity readout of those columns);
        None: every column. Columns not read come back as NaN.
    n_average : readings averaged per measurement (None: the run's default).
    probe : True for a gradient probe (finite differences, dithering): not an iterate, so no
        stop rule, no health check, not in the history.
    expected : the weights the method predicts at ``p_mA2`` (NaN where it cannot tell), for the
        health monitor's common-mode check; None: no prediction.
    jump : per-trial mask of deliberate jumps (e.g. a branch switch): the no-progress clock of
        those trials restarts and their next reading is not suspected of a common-mode change.
    held : rings the method holds because it cannot steer them now (e.g. another ring's dip sits on
        their channel); like rings held at a heater limit, they are left out of the precision that
        decides when a trial stops. None: none.
    """

    p_mA2: np.ndarray
    columns: tuple[int, ...] | None = None
    n_average: int | None = None
    probe: bool = False
    expected: np.ndarray | None = None
    jump: np.ndarray | None = None
    held: np.ndarray | None = None


@dataclass(frozen=True)
class StartHint:
    """What is known about the start, for a warm start (e.g. after a drift compensation).

    slope_sign : (…, rows, cols) sign of dW/dP of each ring at the start: -1 on the left branch
        (resonance blue of the laser, the default), +1 on the right branch.
    gradient_per_mA2 : (…, rows, cols) a gradient estimate dW/dP (1/mA^2) from an earlier run.
    """

    slope_sign: np.ndarray | None = None
    gradient_per_mA2: np.ndarray | None = None


class Method(Protocol):
    """A programming method (see the module docstring)."""

    name: str
    one_shot: bool

    def init(self, p0_mA2: np.ndarray, *, hint: StartHint | None = None) -> Any: ...

    def ask(self, state: Any) -> Ask: ...

    def tell(self, state: Any, p_mA2: np.ndarray, w: np.ndarray) -> Any: ...


def _trial_mask(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
    m = np.asarray(mask, dtype=bool)
    return m.reshape(m.shape + (1,) * (value.ndim - m.ndim))


def select_trials(mask, new, old):
    """``new`` where the per-trial ``mask`` is True, ``old`` elsewhere, field by field.

    Works on frozen dataclass states (and plain arrays): every array field whose leading
    dimensions are the trial shape is merged; other fields (scalars, tuples) come from ``new``.
    A state of None (nothing yet) is returned as ``new``.
    """
    if old is None or new is None:
        return new
    mask = np.asarray(mask, dtype=bool)
    if isinstance(new, np.ndarray):
        if new.shape[: mask.ndim] != mask.shape or not isinstance(old, np.ndarray) or old.shape != new.shape:
            return new
        return np.where(_trial_mask(mask, new), new, old)
    if not dataclasses.is_dataclass(new) or isinstance(new, type):
        return new
    if np.all(mask):
        return new
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(new):
        a, b = getattr(new, f.name), getattr(old, f.name)
        if isinstance(a, np.ndarray) or dataclasses.is_dataclass(a):
            changes[f.name] = select_trials(mask, a, b)
    return dataclasses.replace(new, **changes)
