"""What can go wrong on a bench, as exception types (no I/O here).

* :class:`InstrumentError` - an instrument reported an error (its error queue, a refused
  command, an unusable reply);
* :class:`LinkError` - the link to an instrument failed: refused, closed, no reply within the
  bench file's ``timeout_s``, a serial port that does not exist; names the instrument, its
  address and the bench-file table to check;
* :class:`HeaterFault` - a heater's measured current differs from its setpoint or its source
  is in compliance (open or shorted heater, loose wire); names the ring;
* :class:`OverRangeError` - a power reading is an over-range marker or above the fixed range;
* :class:`BenchInterrupted` - SIGTERM or SIGHUP arrived inside a ``with BenchChip(...)`` block;
  a :class:`KeyboardInterrupt`, so it unwinds exactly like Ctrl-C.

Setpoints refused by a limit raise :class:`chil.chip.LimitError` (a ``ValueError``) before
anything is written.
"""

from __future__ import annotations

__all__ = ["InstrumentError", "LinkError", "HeaterFault", "OverRangeError", "BenchInterrupted"]


class InstrumentError(RuntimeError):
    """An instrument reported an error (error queue, refused command) or replied something unusable."""


class LinkError(InstrumentError):
    """The link to ``instrument`` (at ``address``) failed; ``field`` is the bench-file table to check."""

    def __init__(self, message: str, *, instrument: str, address: str | None = None, field: str | None = None):
        super().__init__(message)
        self.instrument, self.address, self.field = instrument, address, field


class HeaterFault(InstrumentError):
    """A heater does not carry the current it was set to, or its source channel is in compliance.

    ring : (row, column) of the ring; channel : "instrument:channel"; set_mA, measured_mA : currents.
    """

    def __init__(self, message: str, *, ring: tuple, channel: str, set_mA: float, measured_mA: float, tripped: bool):
        super().__init__(message)
        self.ring, self.channel = tuple(int(v) for v in ring), channel
        self.set_mA, self.measured_mA, self.tripped = float(set_mA), float(measured_mA), bool(tripped)


class OverRangeError(InstrumentError):
    """A reading was over range (detector saturated or range set too low)."""


class BenchInterrupted(KeyboardInterrupt):
    """A termination signal (SIGTERM, SIGHUP) arrived; handled like Ctrl-C."""

    def __init__(self, signal_name: str):
        super().__init__(signal_name)
        self.signal_name = signal_name
