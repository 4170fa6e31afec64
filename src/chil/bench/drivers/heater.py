"""The heater limit, enforced by every driver channel that feeds a ring heater.

Every current-source channel in ``chil.bench.drivers`` that can drive a heater owns a
:class:`HeaterLimit` and writes its current through the pymeasure property ``current_mA``,
whose strict validator is :func:`heater_current`. So the limit holds for *every* caller
(``BenchChip``, a script using the driver directly, a test) and is checked before anything
is written:

* a setpoint |I| <= the ceiling (the ring's limit from the bench file, or the source's range
  until one is set) is allowed;
* a step toward zero from the present current (the last one read back or written) is always
  allowed, even from a read-back above every limit, so a heater found at 150 mA on a 10 mA
  ring, or above the source's range, can always be ramped down;
* anything else raises :class:`chil.chip.LimitError` naming the channel, its ring and the limit.

:class:`HeaterSource` is the mixin of the source drivers: channel lookup by id and the
per-bank operations (read setpoints, measure currents, compliance state) that a driver may
answer in one round-trip for many channels.
"""

from __future__ import annotations

import math

import numpy as np
from pymeasure.instruments import Instrument

from chil.bench.errors import InstrumentError
from chil.chip import LimitError

__all__ = ["HeaterLimit", "heater_current", "heater_current_control", "HeaterOutput", "HeaterSource", "raise_errors"]


class HeaterLimit:
    """What one heater channel may be set to, in mA.

    range_mA : the source channel's own range (its data sheet).
    limit_mA : the ring's I_max (bench file); None until chil sets it.
    present_mA : the last current read back or written; steps toward zero from it are allowed.
    """

    def __init__(self, *, range_mA: float, where: str):
        self.range_mA = float(range_mA)
        self.where = where
        self.limit_mA: float | None = None
        self.ring: tuple | None = None
        self.present_mA = 0.0

    @property
    def ceiling_mA(self) -> float:
        """The largest |I| allowed away from zero (mA)."""
        return self.range_mA if self.limit_mA is None else min(self.range_mA, self.limit_mA)

    def check(self, value_mA) -> float:
        """``value_mA`` if allowed (and remembered as the present current); LimitError otherwise."""
        try:
            v = float(value_mA)
        except (TypeError, ValueError):
            raise LimitError(
                f"{self.where}: current must be a number in mA, got {value_mA!r}; nothing was written"
            ) from None
        if not math.isfinite(v):
            raise LimitError(f"{self.where}: current {v} mA is not finite; nothing was written")
        toward_zero = v * self.present_mA >= 0 and abs(v) <= abs(self.present_mA) * (1 + 1e-12)
        if abs(v) > self.ceiling_mA * (1 + 1e-9) and not toward_zero:
            ring = f" (ring {self.ring})" if self.ring is not None else ""
            what = "its ring's limit" if self.limit_mA is not None and self.limit_mA < self.range_mA else "its range"
            raise LimitError(
                f"{self.where}{ring}: {v:.6g} mA exceeds {what} {self.ceiling_mA:.6g} mA "
                f"(present current {self.present_mA:.6g} mA; only steps toward zero are allowed above "
                "the limit); nothing was written"
            )
        self.present_mA = v
        return v

    def observe(self, value_mA: float) -> float:
        """Remember a read-back current (mA) and return it."""
        self.present_mA = float(value_mA)
        return value_mA


def heater_current(value, limit: HeaterLimit):
    """pymeasure validator: ``limit.check(value)`` (value in mA)."""
    if not isinstance(limit, HeaterLimit):
        raise LimitError("this channel has no HeaterLimit; construct it through its driver; nothing was written")
    return limit.check(value)


def heater_current_control(
    get_command: str | None, set_command: str, docs: str, *, wire_per_mA: float = 1e-3, **kwargs
):
    """An ``Instrument.control`` for a heater current in mA, validated by the channel's :class:`HeaterLimit`.

    wire_per_mA : the instrument's unit per mA (1e-3 for a source that takes A, 1.0 for one that takes mA).
    """
    return Instrument.control(
        get_command,
        set_command,
        docs,
        validator=heater_current,
        values=None,
        set_process=lambda v: v * wire_per_mA,
        get_process=lambda v: v / wire_per_mA,
        dynamic=True,
        **kwargs,
    )


class HeaterOutput:
    """Mixin of a driver channel that drives one heater: call ``_init_heater`` after pymeasure's __init__."""

    limit: HeaterLimit
    output_enabled: bool
    source_mode: str
    compliance_V: float
    current_mA: float

    def _init_heater(self, *, range_mA: float, where: str, wire_per_mA: float = 1e-3) -> None:
        self.limit = HeaterLimit(range_mA=range_mA, where=where)
        self.current_mA_values = self.limit  # dynamic property parameter: this channel's own limit
        self.current_mA_get_process = lambda v: self.limit.observe(v / wire_per_mA)

    def arm(self, *, compliance_V: float) -> None:
        """Current mode, compliance ``compliance_V``, output on; a channel already on keeps its current.

        Raises InstrumentError (nothing changed) if the channel is on in voltage mode.
        """
        if self.output_enabled:
            if self.source_mode != "current":
                raise InstrumentError(
                    f"{self.limit.where} is on in voltage mode; switch it off by hand before connecting"
                )
            self.compliance_V = compliance_V
            return
        self.current_mA = 0.0
        self.source_mode = "current"
        self.compliance_V = compliance_V
        self.output_enabled = True


class HeaterSource:
    """Mixin of a heater source driver: ``heater(id)`` and bank-wide reads.

    Subclasses fill ``self.heaters`` (id -> channel with :class:`HeaterOutput`) and may override the
    bulk reads to answer many channels in one round-trip.
    """

    heaters: dict
    name: str

    def heater(self, id):
        key = str(id)
        if key not in self.heaters:
            raise ValueError(f"{self.name}: no heater channel {id!r}; channels are {', '.join(self.heaters)}")
        return self.heaters[key]

    def channel(self, id):
        """Alias of :meth:`heater` (the channel that drives heater ``id``)."""
        return self.heater(id)

    def read_setpoints_mA(self, ids) -> np.ndarray:
        """Setpoint currents read back from the instrument (mA)."""
        return np.array([self.heater(i).current_mA for i in ids], dtype=float)

    def measure_currents_mA(self, ids) -> np.ndarray:
        """Measured output currents (mA)."""
        return np.array([self.heater(i).measured_current_mA for i in ids], dtype=float)

    def compliance_tripped(self, ids) -> np.ndarray:
        """True where a channel is limited by its compliance voltage."""
        return np.array([bool(self.heater(i).compliance_tripped) for i in ids])

    def arm_heaters(self, ids, *, compliance_V: float) -> None:
        for i in ids:
            self.heater(i).arm(compliance_V=compliance_V)

    def outputs_off(self, ids) -> None:
        for i in ids:
            self.heater(i).output_enabled = False


def raise_errors(instrument) -> None:
    """pymeasure ``check_errors()`` (drains the queue), raising InstrumentError if it held any error."""
    errors = instrument.check_errors()
    if errors:
        raise InstrumentError(
            f"{instrument.name} reported: "
            + "; ".join(", ".join(str(x) for x in e) if isinstance(e, (list, tuple)) else str(e) for e in errors)
        )
