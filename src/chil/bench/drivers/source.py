"""Heater sources: the channel mixin, the source mixin, and the list of commands a source may be sent.

:class:`HeaterOutput` is the mixin of a source channel that drives one heater (its
:class:`~chil.bench.drivers.heater.HeaterLimit`, what it was doing before chil touched it, how a
channel found sourcing voltage is brought down, arming). :class:`HeaterSource` is the mixin of a
source driver: channel lookup by id, the per-bank operations (read setpoints, measure currents,
compliance state) that a driver may answer in one round trip for many channels, and
**the guard**: every message a source driver sends passes :meth:`HeaterSource.guard`, which lets
through only the commands on the driver's ``RULES`` - a current setpoint is checked again by its
channel's limit, a voltage only toward 0 V, everything else (another source mode, ranges,
pymeasure's ``apply_voltage`` or ``source_voltage``, a raw ``write``) raises
:class:`chil.chip.LimitError` before anything is sent. So no public setter or method of a heater
driver can put a ring above its limit (tests/bench/test_no_path_past_a_limit.py tries them all).
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from chil.bench.drivers.heater import FoundState, HeaterLimit, VoltageDown
from chil.bench.errors import InstrumentError
from chil.bench.link.session import LinkMixin
from chil.chip import LimitError

__all__ = ["HeaterOutput", "HeaterSource", "raise_errors", "rules"]

_NUM = r"(?P<v>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|[+-]?nan|[+-]?inf)"


def rules(*pairs) -> tuple:
    """Compile ``(regex, kind)`` pairs; ``{v}`` in a regex is a number, ``(?P<ch>...)`` the channel.

    kind: None (allowed as it is), "current_A" / "current_mA" (a setpoint, checked by the channel's
    limit), "volts_down" (a voltage toward 0 V only), "zero_V" (only 0 V), "mode_current" (current
    mode selected), "output" (off always; on only in current mode with a setpoint within the limit),
    "measure" (a query that some sources answer by switching the output on: allowed once the driver
    has disabled that).
    """
    return tuple((re.compile(rx.replace("{v}", _NUM), re.IGNORECASE), kind) for rx, kind in pairs)


class HeaterOutput:
    """Mixin of a driver channel that drives one heater: call ``_init_heater`` after pymeasure's __init__."""

    limit: HeaterLimit
    volts: VoltageDown
    output_enabled: bool
    source_mode: str
    compliance_V: float
    current_mA: float
    measured_current_mA: float
    current_mode_known = False

    def may_switch_on(self) -> bool:
        """True if switching the output on cannot drive more than the limit (current mode, setpoint within it)."""
        return self.current_mode_known and abs(self.limit.present_mA) <= self.limit.ceiling_mA * (1 + 1e-9)

    def _init_heater(self, *, range_mA: float, where: str, wire_per_mA: float = 1e-3) -> None:
        self.limit = HeaterLimit(range_mA=range_mA, where=where)
        self.volts = VoltageDown(where=where)
        self.current_mA_values = self.limit  # dynamic property parameter: this channel's own limit
        self.current_mA_get_process = lambda v: self.limit.observe(v / wire_per_mA)
        if hasattr(type(self), "source_voltage_V"):
            self.source_voltage_V_values = self.volts
            self.source_voltage_V_get_process = lambda v: self.volts.observe(float(v))

    def found_state(self) -> FoundState:
        """Output, mode, measured current (read only with the output on), voltage and setpoint, as found."""
        on = bool(self.output_enabled)
        mode = self.source_mode
        setpoint = float(self.current_mA)
        measured = float(self.measured_current_mA) if on else 0.0
        volts = float(getattr(self, "source_voltage_V", 0.0)) if mode == "voltage" else 0.0
        self.limit.observe(measured if on else setpoint)
        self.current_mode_known = mode == "current"
        return FoundState(on, mode, measured, volts, setpoint)

    def make_current_mode(self, state: FoundState, *, step_mA: float, dwell_s: float, sleep) -> str | None:
        """A channel found on in voltage mode: its voltage stepped to 0 V so that the measured current falls by
        at most ``step_mA`` per step, then output off, current mode, 0 mA. Returns what was done (None: nothing)."""
        if not (state.on and state.mode == "voltage"):
            return None
        n = max(1, math.ceil(abs(state.measured_mA) / step_mA - 1e-9))
        v0 = self.volts.present_V
        for k in range(1, n + 1):
            self.source_voltage_V = v0 * (1 - k / n)
            if k < n and dwell_s > 0:
                sleep(dwell_s)
        self.output_enabled = False
        self.source_mode = "current"
        self.current_mA = 0.0
        return (
            f"{self.limit.where}: on in voltage mode at {v0:.4g} V ({state.measured_mA:.4g} mA); "
            f"brought to 0 V in {n} steps"
        )

    def arm(self, *, compliance_V: float) -> None:
        """Current mode, compliance ``compliance_V``, output on; a channel already on keeps its current."""
        if self.output_enabled:
            if self.source_mode != "current":
                raise InstrumentError(f"{self.limit.where} is still on in voltage mode; nothing was changed")
            self.compliance_V = compliance_V
            return
        self.current_mA = 0.0
        self.source_mode = "current"
        self.compliance_V = compliance_V
        self.output_enabled = True


class HeaterSource(LinkMixin):
    """Mixin of a heater source driver: ``heater(id)``, bank-wide reads and the command guard.

    Subclasses fill ``self.heaters`` (id -> channel with :class:`HeaterOutput`), list their commands in
    ``RULES`` (see :func:`rules`) and may override the bulk reads to answer many channels in one round trip.
    """

    heaters: dict
    name: str
    RULES: tuple = ()

    def heater(self, id):
        """The channel that drives heater ``id`` (ValueError naming the channels for an unknown id)."""
        key = str(id)
        if key not in self.heaters:
            raise ValueError(f"{self.name}: no heater channel {id!r}; channels are {', '.join(self.heaters)}")
        return self.heaters[key]

    def channel(self, id):
        """Alias of :meth:`heater` (the channel that drives heater ``id``)."""
        return self.heater(id)

    # ------------------------------------------------------------------ the guard
    def wire_channel(self, text: str):
        """The channel a command's ``ch`` group names (the id on the wire)."""
        return self.heater(text)

    def measure_allowed(self, channel) -> bool:
        """Whether a "measure" query may be sent to ``channel`` (True unless the source says otherwise)."""
        return True

    def guard(self, command: str) -> None:
        """Let ``command`` through only if it is on ``RULES`` and its value passes its check (LimitError)."""
        text = command.strip()
        for pattern, kind in self.RULES:
            m = pattern.fullmatch(text)
            if m is None:
                continue
            if kind is None:
                return
            ch: Any = self.wire_channel(m.group("ch")) if "ch" in pattern.groupindex else None
            if kind == "mode_current":
                ch.current_mode_known = True
                return
            if kind == "measure":
                if not self.measure_allowed(ch):
                    raise LimitError(
                        f"{self.name}: {text!r} would switch an output on at its setpoint; chil disables the automatic "
                        "output-on before it measures (connect first); nothing was written"
                    )
                return
            value = float(m.group("v"))
            if kind == "current_A":
                ch.limit.check_sent(value * 1e3)
            elif kind == "current_mA":
                ch.limit.check_sent(value)
            elif kind == "volts_down":
                ch.volts.check_sent(value)
            elif kind == "zero_V" and value != 0.0:
                break
            elif kind == "output" and value != 0.0 and not ch.may_switch_on():
                raise LimitError(
                    f"{ch.limit.where}: output on refused: the channel is not known to be in current mode with a "
                    f"setpoint within its limit (present setpoint {ch.limit.present_mA:.6g} mA); nothing was written"
                )
            return
        raise LimitError(
            f"{self.name}: {text!r} is not a command chil sends to a heater source (a heater is driven in current "
            "mode through its channel's current_mA, within its ring's limit); nothing was written"
        )

    # ------------------------------------------------------------------ bank-wide operations
    def read_setpoints_mA(self, ids) -> np.ndarray:
        """Setpoint currents read back from the instrument (mA)."""
        return np.array([self.heater(i).current_mA for i in ids], dtype=float)

    def measure_currents_mA(self, ids) -> np.ndarray:
        """Measured output currents (mA)."""
        return np.array([self.heater(i).measured_current_mA for i in ids], dtype=float)

    def compliance_tripped(self, ids) -> np.ndarray:
        """True where a channel is limited by its compliance voltage."""
        return np.array([bool(self.heater(i).compliance_tripped) for i in ids])

    def prepare(self) -> None:
        """Settings that make the source safe to read (sent at connect, before anything is read)."""

    def found_states(self, ids) -> list[FoundState]:
        """What every listed channel was doing when chil connected (measured, not set)."""
        return [self.heater(i).found_state() for i in ids]

    def arm_heaters(self, ids, *, compliance_V: float) -> None:
        """Current mode, compliance and output on for every listed channel."""
        for i in ids:
            self.heater(i).arm(compliance_V=compliance_V)

    def outputs_off(self, ids) -> None:
        """Every listed channel's output off (after the ramp to zero)."""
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
