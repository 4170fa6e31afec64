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

A channel found sourcing *voltage* can only be brought down: its ``source_voltage_V`` is
validated by :class:`VoltageDown` (a step toward 0 V from the voltage read back; never up, never
the other sign). Nothing else a heater driver exposes can raise a current: the source drivers
refuse every command that is not on their list (:mod:`chil.bench.drivers.source`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymeasure.instruments import Instrument

from chil.chip import LimitError

__all__ = [
    "HeaterLimit",
    "VoltageDown",
    "FoundState",
    "heater_current",
    "voltage_down",
    "heater_current_control",
    "voltage_down_control",
]


def _number(value, where: str, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise LimitError(f"{where}: {unit} must be a number, got {value!r}; nothing was written") from None
    if not math.isfinite(v):
        raise LimitError(f"{where}: {v} {unit} is not finite; nothing was written")
    return v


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

    def allowed(self, v_mA: float) -> bool:
        """True if a setpoint ``v_mA`` (finite) is within the ceiling or a step toward zero."""
        toward_zero = v_mA * self.present_mA >= 0 and abs(v_mA) <= abs(self.present_mA) * (1 + 1e-12)
        return abs(v_mA) <= self.ceiling_mA * (1 + 1e-9) or toward_zero

    def check(self, value_mA) -> float:
        """``value_mA`` if allowed (and remembered as the present current); LimitError otherwise."""
        v = _number(value_mA, self.where, "mA")
        if not self.allowed(v):
            ring = f" (ring {self.ring})" if self.ring is not None else ""
            what = "its ring's limit" if self.limit_mA is not None and self.limit_mA < self.range_mA else "its range"
            raise LimitError(
                f"{self.where}{ring}: {v:.6g} mA exceeds {what} {self.ceiling_mA:.6g} mA "
                f"(present current {self.present_mA:.6g} mA; only steps toward zero are allowed above "
                "the limit); nothing was written"
            )
        self.present_mA = v
        return v

    def check_sent(self, value_mA) -> float:
        """A setpoint as it goes on the wire: the value just validated (within its formatting, 1e-6 relative)
        passes as it is; anything else is checked like a new setpoint."""
        v = _number(value_mA, self.where, "mA")
        if abs(v - self.present_mA) <= 1e-6 * abs(self.present_mA):
            return v
        return self.check(v)

    def observe(self, value_mA: float) -> float:
        """Remember a read-back current (mA) and return it."""
        self.present_mA = float(value_mA)
        return value_mA


class VoltageDown:
    """The source voltage of a channel found in voltage mode (V): it may only be stepped toward 0 V."""

    def __init__(self, *, where: str):
        self.where = where
        self.present_V = 0.0

    def check(self, value_V) -> float:
        """``value_V`` if it is a step toward 0 V from the present voltage; LimitError otherwise."""
        v = _number(value_V, self.where, "V")
        if not (v * self.present_V >= 0 and abs(v) <= abs(self.present_V) * (1 + 1e-12)):
            raise LimitError(
                f"{self.where}: a source voltage of {v:.6g} V is not a step toward 0 V from the present "
                f"{self.present_V:.6g} V; chil sources heaters in current mode and only brings a voltage down; "
                "nothing was written"
            )
        self.present_V = v
        return v

    def check_sent(self, value_V) -> float:
        """A voltage as it goes on the wire: the value just validated (1e-6 relative) or a new check."""
        v = _number(value_V, self.where, "V")
        if abs(v - self.present_V) <= 1e-6 * abs(self.present_V):
            return v
        return self.check(v)

    def observe(self, value_V: float) -> float:
        """Remember a read-back voltage (V) and return it."""
        self.present_V = float(value_V)
        return value_V


@dataclass(frozen=True)
class FoundState:
    """What a heater channel was doing before chil touched it: output on, mode ('current' or 'voltage'),
    measured current (mA, 0 with the output off), its voltage (V) and its current setpoint (mA)."""

    on: bool
    mode: str
    measured_mA: float
    voltage_V: float
    setpoint_mA: float

    def as_dict(self) -> dict:
        """The state as plain values (run record)."""
        return {
            "on": self.on,
            "mode": self.mode,
            "measured_mA": self.measured_mA,
            "voltage_V": self.voltage_V,
            "setpoint_mA": self.setpoint_mA,
        }


def heater_current(value, limit: HeaterLimit):
    """pymeasure validator: ``limit.check(value)`` (value in mA)."""
    if not isinstance(limit, HeaterLimit):
        raise LimitError("this channel has no HeaterLimit; construct it through its driver; nothing was written")
    return limit.check(value)


def voltage_down(value, guard: VoltageDown):
    """pymeasure validator: ``guard.check(value)`` (value in V)."""
    if not isinstance(guard, VoltageDown):
        raise LimitError("this channel has no VoltageDown guard; construct it through its driver; nothing was written")
    return guard.check(value)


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


def voltage_down_control(get_command: str, set_command: str, docs: str, **kwargs):
    """An ``Instrument.control`` for a source voltage in V that only steps toward 0 V (:class:`VoltageDown`)."""
    return Instrument.control(
        get_command, set_command, docs, validator=voltage_down, values=None, dynamic=True, **kwargs
    )
