"""The one chip interface that every controller talks to.

A ``Chip`` is anything that can

* take control powers P = I^2 (mA^2) for every ring, refusing values outside its limits
  *before* anything is applied (``set_controls``);
* light a chosen set of input channels at chosen relative powers and return the
  normalised output power of every row (``measure``): y = W x in the ideal case;
* return the through-port transmission spectrum of one row under broadband input,
  as the paper's ASE + optical-spectrum-analyser measurement (``read_spectrum``), or of
  several rows from one sweep where the bench measures them at once (``read_spectra``);
* optionally, tune the channel lasers (``laser_tuning``, ``set_channel_wavelengths``): the
  paper's lasers are tunable, and choosing the channel wavelengths is part of bringing up
  a chip (``chil plan``).

Both the digital twin (:class:`chil.twin.TwinChip`) and the lab bench
(:class:`chil.bench.BenchChip`) implement it. Controllers never see anything
else: no hidden state of the twin, no instrument handles. Every call is counted
in ``chip.counters`` (readings, spectra, control updates, lab time in s).

Batch dimension: a twin may run B independent trials at once (copies of the same
fabricated chip with independent noise); then ``batch_shape == (B,)``, P has shape
(B, rows, cols), x has shape (cols,) or (B, cols) and y has shape (B, rows). A real
bench has ``batch_shape == ()``.
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Chip", "ChipLimits", "Counters", "LaserTuning", "LimitError", "check_controls", "check_wavelengths"]


class LimitError(ValueError):
    """A requested setpoint violates a hardware limit; nothing was written."""


@dataclass
class Counters:
    """Cost accounting of everything done through the chip interface.

    readings : power-meter measurements (one input vector each, all rows at once), each the average of
        ``n_average`` raw readings; raw_readings : the raw readings they averaged; spectra : broadband row
        spectra; control_updates : heater updates (all rings at once); lab_time_s : the time the work takes in
        the lab (s): the wall clock of the instrument calls on a bench, the twin's simulated clock.
    """

    readings: int = 0
    spectra: int = 0
    control_updates: int = 0
    lab_time_s: float = 0.0
    raw_readings: int = 0

    @property
    def measurements(self) -> int:
        """Readings plus spectra: the paper's measurement count."""
        return self.readings + self.spectra

    def snapshot(self) -> Counters:
        """A copy of the counts now."""
        return dataclasses.replace(self)

    def since(self, start: Counters) -> Counters:
        """What was counted since ``start`` (a snapshot)."""
        return Counters(**{f.name: getattr(self, f.name) - getattr(start, f.name) for f in dataclasses.fields(self)})

    def __add__(self, other: Counters) -> Counters:
        return Counters(**{f.name: getattr(self, f.name) + getattr(other, f.name) for f in dataclasses.fields(self)})

    def as_dict(self) -> dict:
        """The counts by name, with ``measurements`` (readings + spectra)."""
        return {
            "readings": self.readings,
            "raw_readings": self.raw_readings,
            "spectra": self.spectra,
            "measurements": self.measurements,
            "control_updates": self.control_updates,
            "lab_time_s": self.lab_time_s,
        }


@dataclass(frozen=True)
class ChipLimits:
    """Electrical limits of the heaters.

    p_max_mA2 : per-ring upper limit of P = I^2 in mA^2 (array (rows, cols)); lower limit is 0.
    heater_resistance_ohm : per-ring heater resistance in ohm (array (rows, cols)).
    total_power_mW : budget for the sum of R I^2 over the bank, in mW.
    """

    p_max_mA2: np.ndarray
    heater_resistance_ohm: np.ndarray
    total_power_mW: float

    def total_power(self, p_mA2: np.ndarray) -> np.ndarray:
        """Total heater power (mW) for control powers (..., rows, cols)."""
        return np.sum(self.heater_resistance_ohm * np.asarray(p_mA2) * 1e-3, axis=(-2, -1))

    def clip(self, p_mA2: np.ndarray, *, fixed=None) -> np.ndarray:
        """Project onto the limits: clip to [0, p_max] per ring, then scale down where the power budget is exceeded.

        ``fixed``: (…, rows, cols) rings whose P must not move (held by the health monitor, returned to their
        start): the others are scaled down to make room for them; only if the fixed rings alone exceed the
        budget are they scaled too. None: every ring is scaled alike.
        """
        p = np.clip(np.nan_to_num(np.asarray(p_mA2, dtype=float), nan=0.0), 0.0, self.p_max_mA2)
        total = self.total_power(p)
        over = total > self.total_power_mW
        if not np.any(over):
            return p
        budget = self.total_power_mW * (1 - 1e-12)
        if fixed is None or not np.any(fixed):
            scale = np.where(over, budget / np.maximum(total, 1e-300), 1.0)
            return p * np.asarray(scale)[..., None, None]
        fixed = np.broadcast_to(np.asarray(fixed, bool), p.shape)
        held = self.total_power(np.where(fixed, p, 0.0))
        room = np.maximum(budget - held, 0.0)
        s_free = np.where(over, np.minimum(room / np.maximum(total - held, 1e-300), 1.0), 1.0)
        s_fixed = np.where(over & (held > budget), budget / np.maximum(held, 1e-300), 1.0)
        return p * np.where(fixed, s_fixed[..., None, None], s_free[..., None, None])


@dataclass(frozen=True)
class LaserTuning:
    """What the channel lasers can be tuned to.

    min_nm, max_nm : (cols,) tuning range of each channel's laser (nm).
    step_nm : smallest wavelength step the lasers accept (nm); requested wavelengths are
        rounded to it.
    """

    min_nm: np.ndarray
    max_nm: np.ndarray
    step_nm: float


def check_wavelengths(wavelengths_nm, *, cols: int, tuning: LaserTuning | None) -> np.ndarray:
    """Validate channel wavelengths against the lasers' tuning; return them rounded to the step (nm).

    Raises LimitError (nothing tuned) when the lasers are not tunable or a wavelength is outside
    its laser's range, and ValueError for a wrong shape, non-finite or non-increasing values.
    """
    wl = np.asarray(wavelengths_nm, dtype=float)
    if wl.shape != (cols,):
        raise ValueError(
            f"channel wavelengths have shape {wl.shape}; this chip has {cols} channels (one per column), in nm"
        )
    if not np.all(np.isfinite(wl)):
        raise ValueError("channel wavelengths must be finite numbers in nm")
    if np.any(np.diff(wl) <= 0):
        raise ValueError(f"channel wavelengths must increase from column to column, got {np.round(wl, 4).tolist()} nm")
    if tuning is None:
        raise LimitError("the channel lasers of this chip are fixed (no laser_tuning); nothing was tuned")
    lo, hi = np.broadcast_to(tuning.min_nm, wl.shape), np.broadcast_to(tuning.max_nm, wl.shape)
    out = (wl < lo - 1e-9) | (wl > hi + 1e-9)
    if np.any(out):
        j = int(np.argmax(out))
        raise LimitError(
            f"channel {j}: {wl[j]:.4f} nm is outside its laser's tuning range [{lo[j]:.4f}, {hi[j]:.4f}] nm; "
            "nothing was tuned"
        )
    step = float(tuning.step_nm)
    return np.round(wl / step) * step if step > 0 else wl


def check_controls(p_mA2, *, shape, limits: ChipLimits) -> np.ndarray:
    """Validate a control array against shape and limits; return it as float. Raises before any write."""
    p = np.asarray(p_mA2, dtype=float)
    if p.shape != tuple(shape):
        raise ValueError(f"control array has shape {p.shape}; this chip expects {tuple(shape)} (…, rows, cols) in mA^2")
    if not np.all(np.isfinite(p)):
        bad = np.argwhere(~np.isfinite(p))[:4].tolist()
        raise LimitError(f"control array contains NaN or inf at {bad}; nothing was written")
    if np.any(p < 0):
        bad = np.argwhere(p < 0)[:4].tolist()
        raise LimitError(f"P = I^2 must be >= 0 mA^2; negative at {bad}; nothing was written")
    over = p > limits.p_max_mA2 * (1 + 1e-9)
    if np.any(over):
        idx = tuple(int(i) for i in np.argwhere(over)[0])
        raise LimitError(
            f"P = {p[idx]:.4g} mA^2 at ring {idx} exceeds its limit "
            f"{np.broadcast_to(limits.p_max_mA2, p.shape)[idx]:.4g} "
            "mA^2 (I_max^2); nothing was written"
        )
    total = limits.total_power(p)
    if np.any(total > limits.total_power_mW * (1 + 1e-9)):
        raise LimitError(
            f"total heater power {np.max(total):.4g} mW exceeds the budget {limits.total_power_mW:.4g} mW; "
            "nothing was written"
        )
    return p


class Chip(abc.ABC):
    """Abstract chip: the only view of a weight bank a controller gets."""

    rows: int
    cols: int
    batch_shape: tuple = ()
    channel_wavelengths_nm: np.ndarray
    limits: ChipLimits
    counters: Counters

    @property
    def control_shape(self) -> tuple:
        return tuple(self.batch_shape) + (self.rows, self.cols)

    @abc.abstractmethod
    def set_controls(self, p_mA2: np.ndarray) -> None:
        """Apply control powers P = I^2 (mA^2), shape ``control_shape``. Raises LimitError before writing."""

    @abc.abstractmethod
    def controls(self) -> np.ndarray:
        """The control powers currently applied (mA^2)."""

    @abc.abstractmethod
    def measure(self, x: np.ndarray, *, n_average: int | None = None) -> np.ndarray:
        """Light channel j at relative power x[j] in [0, 1]; return normalised row outputs (…, rows)."""

    @abc.abstractmethod
    def read_spectrum(self, row: int, wavelengths_nm: np.ndarray) -> np.ndarray:
        """Through-port power transmission of ``row`` at ``wavelengths_nm`` under broadband input."""

    def read_spectra(self, wavelengths_nm: np.ndarray, *, rows=None) -> np.ndarray:
        """Through-port spectra of several rows (default: every row) at ``wavelengths_nm``: (n_rows, …, L).

        The default reads one row after the other (an OSA on one port at a time); a chip whose bench
        measures every row in one sweep (a swept laser and a multiport meter) overrides it and is
        charged one sweep.
        """
        rows = range(self.rows) if rows is None else rows
        return np.stack([np.asarray(self.read_spectrum(int(i), wavelengths_nm)) for i in rows])

    #: Tuning of the channel lasers; None: the lasers are fixed at ``channel_wavelengths_nm``.
    laser_tuning: LaserTuning | None = None

    def set_channel_wavelengths(self, wavelengths_nm) -> None:
        """Tune channel j's laser to ``wavelengths_nm[j]`` (nm); updates ``channel_wavelengths_nm``.

        Raises LimitError before anything is tuned when the lasers are fixed or a wavelength is
        outside ``laser_tuning`` (see :func:`check_wavelengths`).
        """
        check_wavelengths(wavelengths_nm, cols=self.cols, tuning=self.laser_tuning)
        raise LimitError(f"{type(self).__name__} cannot tune its lasers; nothing was tuned")

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` of lab time pass with the controls held (the user's computation between two
        monitoring readings, a settle); charged to ``counters.lab_time_s``. A twin advances its clock."""
        import time

        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0 s, got {seconds}")
        time.sleep(seconds)
        self.counters.lab_time_s += seconds

    def safe_state(self) -> None:
        """Put the heaters in their safe state (default: all zero)."""
        self.set_controls(np.zeros(self.control_shape))

    def close(self) -> None:  # noqa: B027 -- a no-op default, not abstract: most chips have nothing to release
        """Release instruments. The twin has nothing to release."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            if exc[0] is not None:
                self.safe_state()
        finally:
            self.close()
        return False
