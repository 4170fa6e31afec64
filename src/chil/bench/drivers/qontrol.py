"""Qontrol Q8iv / Q8b multichannel current drivers (daisy-chained modules, one serial port).

The ASCII protocol as Qontrol documents it (github.com/takeqontrol/api: ``docs/guide/getting_started.rst``,
"Main commands and error codes", and its driver ``qontrol.py``: ``Qontroller.__init__``,
``issue_command``, ``QXOutput.get_value`` / ``get_all_values``):

* a command is ``<CMD><ch><op><value>\\n`` with ``op`` ``=`` (set) or ``?`` (get), e.g. ``I3=5.0``
  (channel 3 to 5 mA, current mode) or ``I3?``; channels count from 0 across the daisy chain;
* a set is answered ``OK`` (unless the module is in quiet mode), a get by one number;
* errors arrive as lines ``E<code>:<channel>`` (``[A-Za-z]{1,3}(\\d+):(\\d+)``): ``E01`` over-voltage
  (the compliance ``VMAX``) on that channel, ``E02`` over-current, ``E10`` unrecognised command,
  ``E11`` unrecognised parameter, ``E12`` unrecognised channel;
* "set the voltage on output channel 3 to 4.5 V and read back the current … measured_current =
  q.i[3]": ``I<ch>?`` is the channel's *measured* current (mA) and ``V<ch>?`` its voltage (V);
  ``IALL?`` returns every channel's measured current, one line each (``get_all_values('I')``): the
  whole bank in one round trip;
* the chain: ``NUP=0`` resets the daisy-chain enumeration and ``NUPALL?`` lists every module, one line
  ``<type>-<serial> : <index>`` each (``Qontroller.__init__``); chil checks that list against the bench
  file (module type = the driver, modules = ``channels`` / 8) at connect;
* ``VMAX<ch>=`` sets a channel's compliance voltage; ``ID?`` identifies the module (and is the
  resynchronisation query). Full scale (``DEVICE_PROPERTIES``): Q8iv 24 mA / 12 V, Q8b 83.33 mA / 12 V.

A Qontrol channel has no output relay and no mode query: ``output_enabled = False`` sets it to 0 V
(``V<ch>=0``, the only voltage the guard lets through); a channel found carrying current (in
either mode) is taken over in current mode at the current it carries (``I<ch>=`` the measured value,
rounded toward zero), so taking over makes no step. Over-voltage (E01) in answer to a channel's
last set is its ``compliance_tripped``.
"""

from __future__ import annotations

import math
import re

import numpy as np
from pymeasure.instruments import Channel, Instrument
from pymeasure.instruments.validators import strict_range

from chil.bench.drivers.heater import FoundState, heater_current_control
from chil.bench.drivers.source import HeaterOutput, HeaterSource, rules
from chil.bench.errors import InstrumentError

__all__ = ["QontrolQ8", "QontrolChannel", "QONTROL_MODELS"]

#: module type -> (full-scale current mA, full-scale voltage V), qontrol.py DEVICE_PROPERTIES.
QONTROL_MODELS = {"Q8iv": (24.0, 12.0), "Q8b": (83.333333, 12.0)}

_ERROR = re.compile(r"^[A-Za-z]{1,3}(\d+):(\d+)")
#: error codes that are reports, not failures (90 = powered up).
_BENIGN = {90}


class QontrolChannel(HeaterOutput, Channel):
    """One Qontrol output channel (id 0, 1, ...), always in current mode for a heater."""

    current_mA = heater_current_control(
        "I{ch}?",
        "I{ch}=%.4f",
        """Control the channel current in mA (current mode); a read returns the *measured* current.
        Validated by the channel's HeaterLimit (ring limit, full scale, or any step toward zero).""",
        wire_per_mA=1.0,
        check_set_errors=True,
    )

    measured_current_mA = Channel.measurement("I{ch}?", """Measure the channel current, mA.""")

    voltage_V = Channel.measurement("V{ch}?", """Measure the channel voltage, V.""")

    compliance_V = Channel.control(
        "VMAX{ch}?",
        "VMAX{ch}=%.3f",
        """Control the channel's voltage limit (compliance) in current mode, V.""",
        validator=strict_range,
        values=(0.0, 12.0),
        check_set_errors=True,
        dynamic=True,
    )

    source_mode = "current"

    def write(self, command: str, **kwargs) -> None:
        if "=" in command:  # the answer to this set says whether the channel is limited now
            self.parent._over_voltage.discard(int(self.id))
        super().write(command, **kwargs)

    @property
    def compliance_tripped(self) -> bool:
        """True if the module answered the channel's last set with over-voltage (E01)."""
        return int(self.id) in self.parent._over_voltage

    @property
    def output_enabled(self) -> bool:
        """Qontrol has no output relay: a channel is 'on' while it is driven."""
        return True

    @output_enabled.setter
    def output_enabled(self, on: bool) -> None:
        if not on:
            self.write("V{ch}=0")
            self.check_set_errors()

    def found_state(self) -> FoundState:
        """Measured current (``I<ch>?``) and voltage (``V<ch>?``); the mode cannot be asked."""
        i, v = float(self.measured_current_mA), float(self.voltage_V)
        self.limit.observe(i)
        self.volts.observe(v)
        return FoundState(True, "unknown", i, v, i)

    def make_current_mode(self, state: FoundState, *, step_mA: float, dwell_s: float, sleep) -> str | None:
        """Current mode at the measured current (rounded toward zero to the 0.1 uA the command carries); a
        current beyond full scale (which ``I<ch>=`` cannot carry) is first brought down by voltage steps of at
        most ``step_mA`` each, then the channel is set to 0 mA."""
        if abs(state.measured_mA) > self.limit.range_mA:
            n = max(1, math.ceil(abs(state.measured_mA) / step_mA - 1e-9))
            v0 = self.volts.present_V
            for k in range(1, n + 1):
                self.write(f"V{{ch}}={v0 * (1 - k / n):.4f}")
                self.check_set_errors()
                if k < n and dwell_s > 0:
                    sleep(dwell_s)
            self.limit.observe(0.0)
            self.current_mA = 0.0
            return f"{self.limit.where}: {state.measured_mA:.4g} mA above full scale; brought to 0 V in {n} steps"
        i = math.copysign(math.floor(abs(state.measured_mA) * 1e4) / 1e4, state.measured_mA)
        self.current_mA = i
        return (
            None if i == 0 else f"{self.limit.where}: carrying {state.measured_mA:.4g} mA; taken over in current mode"
        )

    def arm(self, *, compliance_V: float) -> None:
        """Compliance only: the channel is already in current mode (``make_current_mode``)."""
        self.current_mode_known = True
        self.compliance_V = compliance_V


class QontrolQ8(HeaterSource, Instrument):
    """Qontrol Q8iv / Q8b daisy chain of ``channels`` outputs (8 per module), over one serial port."""

    RULES = rules(
        (r"I(?P<ch>\d+)={v}", "current_mA"),
        (r"V(?P<ch>\d+)={v}", "volts_down"),
        (r"VMAX\d+={v}", None),
        (r"NUP=0", None),
        (r"(I|V|VMAX)\d+\?|(ID|NUPALL|IALL|VALL|NCHAN|VFULL|IFULL)\?", None),
    )

    #: serial settings of a Qontrol backplane (qontrol.py: baudrate 115200).
    serial_settings = {"baud_rate": 115200}

    def __init__(self, adapter, name: str = "Qontrol", *, model: str = "Q8iv", channels: int = 8, **kwargs):
        if model not in QONTROL_MODELS:
            raise ValueError(f"unknown Qontrol module {model!r}; choose one of {', '.join(QONTROL_MODELS)}")
        if not (isinstance(channels, int) and 1 <= channels <= 8 * 64):
            raise ValueError(f"channels must be an integer in [1, 512] (8 per module), got {channels!r}")
        kwargs.setdefault("includeSCPI", False)
        super().__init__(adapter, name, **kwargs)
        self.model, self.n_channels = model, channels
        i_full, v_full = QONTROL_MODELS[model]
        self._errors: list[tuple[int, int]] = []
        self._over_voltage: set[int] = set()
        self.heaters = {}
        for c in range(channels):
            ch = self.add_child(QontrolChannel, c)
            ch._init_heater(range_mA=i_full, where=f"{name} channel {c}", wire_per_mA=1.0)
            ch.compliance_V_values = (0.0, v_full)
            self.heaters[str(c)] = ch

    @property
    def modules(self) -> int:
        """Modules the bench file's ``channels`` need (8 channels each)."""
        return -(-self.n_channels // 8)

    def sync_message(self) -> tuple[str, object]:
        """``ID?``: its reply (``<type>-<serial>``) cannot be mistaken for a number, ``OK`` or an error line."""
        return "ID?", lambda line: re.fullmatch(r"[A-Za-z]\w*-[0-9A-Fa-f*]+", line) is not None

    def chain(self) -> list[tuple[str, int]]:
        """``NUP=0`` then ``NUPALL?``: (module id, chain index) of every module the chain reports."""
        self.write("NUP=0")
        self.check_set_errors()
        self.write("NUPALL?")
        out = []
        for _ in range(self.modules):
            line = self.read().strip()
            m = re.fullmatch(r"\x00*([^:\s]+)\s*:\s*(\d+)", line)
            if m is None:
                raise InstrumentError(f"{self.link_where()}: unreadable NUPALL? line {line!r}")
            out.append((m.group(1), int(m.group(2))))
        extra = getattr(self.adapter, "read_line_bytes", None)
        while extra is not None and (line_b := extra(0.05)) is not None:
            out.append((line_b.decode(errors="replace").split(":")[0].strip(), -1))
        return out

    def prepare(self) -> None:
        """The chain check: as many modules as ``channels`` needs, each of this driver's type."""
        found = self.chain()
        types = [m.split("-")[0] for m, _ in found]
        if len(found) != self.modules or any(t != self.model for t in types):
            raise InstrumentError(
                f"{self.link_where()}: the bench file says {self.n_channels} channels ({self.modules} {self.model} "
                f"module{'s' if self.modules > 1 else ''}); the daisy chain reports {len(found)} module(s): "
                f"{', '.join(m for m, _ in found) or 'none'} (NUPALL?); fix [instruments.{self.name}] driver / "
                "channels or the backplane"
            )

    def measure_currents_mA(self, ids) -> np.ndarray:
        """``IALL?``: every channel of the chain, one line each, in one round trip (mA)."""
        self.write("IALL?")
        values = [float(self.read()) for _ in range(8 * self.modules)]
        return np.array([values[int(i)] for i in ids], dtype=float)

    def found_states(self, ids) -> list[FoundState]:
        """``IALL?`` and ``VALL?``: every channel's measured current and voltage in two round trips."""
        currents = self.measure_currents_mA(ids)
        self.write("VALL?")
        volts = [float(self.read()) for _ in range(8 * self.modules)]
        out = []
        for i, c in zip(ids, currents, strict=True):
            self.heater(i).limit.observe(float(c))
            self.heater(i).volts.observe(volts[int(i)])
            out.append(FoundState(True, "unknown", float(c), volts[int(i)], float(c)))
        return out

    def read_setpoints_mA(self, ids) -> np.ndarray:
        """A Qontrol reports measured currents only (``IALL?``); they are remembered as the present currents."""
        out = self.measure_currents_mA(ids)
        for i, v in zip(ids, out, strict=True):
            self.heater(i).limit.observe(float(v))
        return out

    # ------------------------------------------------------------------ replies and errors
    def _note(self, line: str) -> bool:
        m = _ERROR.match(line.strip())
        if m is None:
            return False
        code, ch = int(m.group(1)), int(m.group(2))
        if code == 1:
            self._over_voltage.add(ch)  # reported by compliance_tripped and the current check, not an error
        elif code not in _BENIGN:
            self._errors.append((code, ch))
        return True

    def read(self, **kwargs) -> str:
        """One reply line; error lines before it are recorded (``check_errors``), not returned."""
        for _ in range(64):
            line = super().read(**kwargs)
            if not self._note(line):
                return line
        raise InstrumentError(f"{self.name}: no reply among 64 error lines")

    def check_set_errors(self) -> list:
        """Read the answer to a set up to its ``OK``; error lines before it are recorded (over-voltage is
        reported by ``compliance_tripped``), a command error (E10..E16) raises InstrumentError."""
        for _ in range(64):
            line = super().read().strip()
            if line == "OK":
                return []
            if not self._note(line):
                raise InstrumentError(f"{self.name}: expected OK after a set command, got {line!r}")
            m = _ERROR.match(line)
            assert m is not None  # _note matched it
            code, ch = int(m.group(1)), int(m.group(2))
            if 10 <= code <= 16:  # the command itself was refused: no OK follows
                self._errors.remove((code, ch))
                raise InstrumentError(f"{self.name}: error E{code:02d} on channel {ch} in reply to a set command")
        raise InstrumentError(f"{self.name}: no OK among 64 reply lines")

    def check_errors(self) -> list:
        """Errors reported since the last call, as (code, channel) pairs; clears them."""
        out, self._errors = self._errors, []
        return out

    @property
    def id(self) -> str:
        """Get the module identity (``ID?``), e.g. 'Q8iv-0123'."""
        return self.ask("ID?").strip()

    def clear(self) -> None:
        """Forget recorded errors (Qontrol has no status registers to clear)."""
        self._errors.clear()
        self._over_voltage.clear()
