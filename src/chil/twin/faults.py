"""Fault injectors for the digital twin: the things that go wrong on a real bench.

Append instances to ``TwinChip.faults``; the twin applies them in order. A fault may
implement any of these hooks (the :class:`Fault` base class makes every hook the identity):

* ``heater(p_mA2) -> p_mA2``: what the heaters really dissipate, given the commanded P;
* ``light(x, t_s) -> x``: relative channel powers that really reach the chip for one reading;
* ``temperature_K(delta_T_K, t_s) -> delta_T_K``: chip temperature offset (K);
* ``reading(y_mW, x) -> y_mW``: what the power meter reports for each row (mW);
* ``before_reading(t_s)``: may raise :class:`InstrumentTimeout` instead of reading.

Faults with an onset take ``start_s``, the lab time (s, ``chip.counters.lab_time_s``)
from which they act. Faults that strike only some readings take an explicit
``numpy.random.Generator``. Rings are given as (row, col) pairs; channels as column indices.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "Fault",
    "InstrumentTimeout",
    "OpenHeater",
    "StuckHeater",
    "DetectorSaturation",
    "BadReadings",
    "LaserDropout",
    "CouplingLoss",
    "TemperatureJump",
    "Timeout",
    "ring_mask",
]


class InstrumentTimeout(TimeoutError):
    """An instrument did not answer in time; nothing was read."""


def ring_mask(rings, shape) -> np.ndarray:
    """Boolean (rows, cols) mask of ``rings`` (iterable of (row, col)); raises ValueError if one is outside."""
    rows, cols = shape
    mask = np.zeros((rows, cols), bool)
    for ring in rings:
        i, j = (int(v) for v in ring)
        if not (0 <= i < rows and 0 <= j < cols):
            raise ValueError(f"fault ring {(i, j)} is outside the {rows} x {cols} bank")
        mask[i, j] = True
    return mask


def _check_rng(rng):
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator, e.g. numpy.random.default_rng(seed)")
    return rng


class Fault:
    """Identity for every hook; subclasses override the hooks they affect."""

    def heater(self, p_mA2):
        return p_mA2

    def light(self, x, t_s):
        return x

    def temperature_K(self, delta_T_K, t_s):
        return delta_T_K

    def reading(self, y_mW, x):
        return y_mW

    def before_reading(self, t_s) -> None:
        return None

    def describe(self) -> str:
        return type(self).__name__


class _RingFault(Fault):
    def __init__(self, rings, *, shape):
        self.rings = tuple(tuple(int(v) for v in r) for r in rings)
        self.mask = ring_mask(self.rings, shape)


class OpenHeater(_RingFault):
    """Open-circuit heaters: the listed rings dissipate nothing, whatever P is commanded."""

    def heater(self, p_mA2):
        return np.where(self.mask, 0.0, p_mA2)

    def describe(self) -> str:
        return f"open-circuit heater at {', '.join(map(str, self.rings))}"


class StuckHeater(_RingFault):
    """Heaters stuck at ``p_mA2`` (mA^2): the driver output no longer follows the command."""

    def __init__(self, rings, *, shape, p_mA2: float):
        super().__init__(rings, shape=shape)
        if not (np.isfinite(p_mA2) and p_mA2 >= 0):
            raise ValueError(f"stuck heater value must be a finite P >= 0 mA^2, got {p_mA2}")
        self.p_mA2 = float(p_mA2)

    def heater(self, p_mA2):
        return np.where(self.mask, self.p_mA2, p_mA2)

    def describe(self) -> str:
        return f"heater stuck at P = {self.p_mA2:g} mA^2 at {', '.join(map(str, self.rings))}"


class DetectorSaturation(Fault):
    """Power-meter channels of ``rows`` (default all) saturate: readings clip at ``max_mW``."""

    def __init__(self, *, max_mW: float, rows=None):
        if not max_mW > 0:
            raise ValueError(f"saturation level must be > 0 mW, got {max_mW}")
        self.max_mW = float(max_mW)
        self.rows = None if rows is None else tuple(int(r) for r in rows)

    def reading(self, y_mW, x):
        y = np.array(y_mW, dtype=float)
        sel = (...,) if self.rows is None else (..., list(self.rows))
        y[sel] = np.minimum(y[sel], self.max_mW)
        return y

    def describe(self) -> str:
        where = "all rows" if self.rows is None else f"rows {list(self.rows)}"
        return f"detector saturation at {self.max_mW:g} mW ({where})"


class BadReadings(Fault):
    """Power-meter channels of ``rows`` return ``value`` (NaN or inf) with ``probability`` per reading."""

    def __init__(
        self, *, rows, value: float = np.nan, probability: float = 1.0, rng: np.random.Generator | None = None
    ):
        if np.isfinite(value):
            raise ValueError(f"a bad reading is NaN or +-inf, got {value}")
        if not 0 < probability <= 1:
            raise ValueError(f"probability must be in (0, 1], got {probability}")
        if probability < 1 and rng is None:
            raise ValueError("an intermittent fault (probability < 1) needs rng=numpy.random.default_rng(seed)")
        self.rows = tuple(int(r) for r in rows)
        self.value = float(value)
        self.probability = float(probability)
        self.rng = None if rng is None else _check_rng(rng)

    def reading(self, y_mW, x):
        y = np.array(y_mW, dtype=float)
        hit = np.ones(y.shape[:-1] + (len(self.rows),), bool)
        if self.probability < 1 and self.rng is not None:
            hit = self.rng.random(hit.shape) < self.probability
        sub = y[..., list(self.rows)]
        y[..., list(self.rows)] = np.where(hit, self.value, sub)
        return y

    def describe(self) -> str:
        return f"detector reads {self.value} on rows {list(self.rows)} (probability {self.probability:g})"


class LaserDropout(Fault):
    """Laser ``channels`` go dark for a reading with ``probability`` (each reading independently)."""

    def __init__(self, *, channels, probability: float, rng: np.random.Generator, start_s: float = 0.0):
        if not 0 < probability <= 1:
            raise ValueError(f"probability must be in (0, 1], got {probability}")
        self.channels = tuple(int(c) for c in channels)
        self.probability = float(probability)
        self.rng = _check_rng(rng)
        self.start_s = float(start_s)

    def light(self, x, t_s):
        if t_s < self.start_s:
            return x
        x = np.array(x, dtype=float)
        dark = self.rng.random(len(self.channels)) < self.probability
        x[..., [c for c, d in zip(self.channels, dark, strict=True) if d]] = 0.0
        return x

    def describe(self) -> str:
        return f"laser channel(s) {list(self.channels)} drop out with probability {self.probability:g} per reading"


class CouplingLoss(Fault):
    """From ``start_s`` on, every channel reaches the chip ``loss_dB`` weaker (fibre drifted off the grating)."""

    def __init__(self, *, loss_dB: float, start_s: float = 0.0):
        if not (np.isfinite(loss_dB) and loss_dB > 0):
            raise ValueError(f"coupling loss must be a positive number of dB, got {loss_dB}")
        self.loss_dB = float(loss_dB)
        self.start_s = float(start_s)

    @property
    def factor(self) -> float:
        """Power transmission factor 10^(-loss_dB / 10)."""
        return 10 ** (-self.loss_dB / 10)

    def light(self, x, t_s):
        return np.asarray(x, dtype=float) * self.factor if t_s >= self.start_s else x

    def describe(self) -> str:
        return f"coupling loss of {self.loss_dB:g} dB from t = {self.start_s:g} s"


class TemperatureJump(Fault):
    """From ``start_s`` on, the chip is ``jump_K`` warmer (negative: colder) than the ambient profile says."""

    def __init__(self, *, jump_K: float, start_s: float = 0.0):
        if not np.isfinite(jump_K):
            raise ValueError(f"temperature jump must be finite, got {jump_K}")
        self.jump_K = float(jump_K)
        self.start_s = float(start_s)

    def temperature_K(self, delta_T_K, t_s):
        return np.asarray(delta_T_K, dtype=float) + (self.jump_K if t_s >= self.start_s else 0.0)

    def describe(self) -> str:
        return f"temperature jump of {self.jump_K:+g} K at t = {self.start_s:g} s"


class Timeout(Fault):
    """From ``start_s`` on, the instruments stop answering: every reading raises :class:`InstrumentTimeout`."""

    def __init__(self, *, start_s: float = 0.0, timeout_s: float = 5.0):
        self.start_s = float(start_s)
        self.timeout_s = float(timeout_s)

    def before_reading(self, t_s) -> None:
        if t_s >= self.start_s:
            raise InstrumentTimeout(
                f"instrument did not answer within {self.timeout_s:g} s (lab time {t_s:.2f} s); nothing was read"
            )

    def describe(self) -> str:
        return f"instrument timeout from t = {self.start_s:g} s"
