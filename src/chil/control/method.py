"""The programming-method protocol: what to set and read next (ask), what it learned (tell).

Every programming method — the paper's ChiL, chil-fast, the lookup tables, finite
differences, dithering — is a small frozen object that holds its hyperparameters only (as
scipy.optimize's and optimistix's solvers do); the run's :class:`Problem` (target, one-ring model,
heater limits, calibration data) is given to every call, and what it learns is a frozen state:

    method = ChilFast(eta=1.0)                           # hyperparameters only
    state = method.init(problem, p0_mA2, hint=None)      # nothing measured yet
    ask = method.ask(problem, state)                     # an :class:`Ask`: controls to apply, what to read
    state = method.tell(problem, state, p_mA2, w)        # the controls really applied, the weights read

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
from typing import Any, ClassVar, Protocol

import numpy as np

__all__ = [
    "Ask",
    "StartHint",
    "start_branches",
    "Problem",
    "Method",
    "Hyperparameters",
    "select_trials",
    "check_fraction",
    "check_count",
]


@dataclass(frozen=True)
class Problem:
    """What one programming run asks of a method.

    target : target weights (…, rows, cols), checked against the chip's shape and range.
    model : the one-ring model (:class:`chil.control.model.one_ring.OneRingModel`).
    limits : the chip's heater limits (:class:`chil.chip.ChipLimits`).
    data : calibration data of a calibrated method (e.g. a lookup table), None for the others.
    channels_nm : (cols,) channel wavelengths (nm) where known, for methods that model a row's spectrum.
    """

    target: np.ndarray
    model: Any
    limits: Any
    data: Any = None
    channels_nm: np.ndarray | None = None

    def start(self, p0_mA2) -> np.ndarray:
        """``p0_mA2`` broadcast to the target's shape and clipped to the limits (mA^2)."""
        return self.limits.clip(np.broadcast_to(np.asarray(p0_mA2, dtype=float), self.target.shape))


def check_fraction(name: str, value: float) -> float:
    """``value`` as a float in (0, 1] (a step fraction such as ``eta``), or a ValueError naming ``name``."""
    if not 0 < value <= 1:
        raise ValueError(f"{name} must be in (0, 1], got {value}")
    return float(value)


def check_count(name: str, value: int, *, least: int = 1, unit: str = "reading") -> int:
    """``value`` as an int >= ``least``, or a ValueError naming ``name`` and its unit."""
    if int(value) < least:
        raise ValueError(f"{name} must be >= {least} {unit}, got {value}")
    return int(value)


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
    coupling : a crosstalk operator known before the run (chil-fast's
        :class:`chil.control.methods.chil_fast.coupling.Coupling`, e.g. measured at the initialisation):
        the first step uses it and the fit starts from it.
    """

    slope_sign: np.ndarray | None = None
    gradient_per_mA2: np.ndarray | None = None
    coupling: Any = None


def start_branches(hint: StartHint | None, shape) -> tuple[np.ndarray, bool]:
    """Each ring's branch at the start, (…, rows, cols): +1 with its resonance blue of its laser (the left
    branch, dW/dP < 0, the default), -1 red of it; and whether a hint's slope signs gave them."""
    sign = None if hint is None else hint.slope_sign
    if sign is None:
        return np.ones(shape), False
    return np.where(np.broadcast_to(sign, shape) > 0, -1.0, 1.0), True


class Method(Protocol):
    """A programming method (see the module docstring): hyperparameters in the object, the problem in every call."""

    name: ClassVar[str]
    one_shot: ClassVar[bool]

    def init(self, problem: Problem, p0_mA2: np.ndarray, *, hint: StartHint | None = None) -> Any: ...

    def ask(self, problem: Problem, state: Any) -> Ask: ...

    def tell(self, problem: Problem, state: Any, p_mA2: np.ndarray, w: np.ndarray) -> Any: ...

    @property
    def options(self) -> dict: ...


class Hyperparameters:
    """Mixin of the methods, which are frozen dataclasses of their hyperparameters: ``options`` lists them."""

    @property
    def options(self) -> dict:
        """The method's hyperparameters by name (what a run record keeps)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]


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
