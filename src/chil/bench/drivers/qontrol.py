"""Qontrol Q8iv / Q8b multichannel current drivers (daisy-chained modules, one serial port).

Protocol of the Qontrol ASCII interface as implemented by Qontrol's own Python package
``qontrol`` (github.com/takeqontrol/api, ``qontrol.py``: ``Qontroller.issue_command`` and
``QXOutput``; the *Qontrol programming manual* it cites was not read offline):

* a command is ``<CMD><ch><op><value>\\n`` with ``op`` ``=`` (set) or ``?`` (get), e.g. ``I3=5.0``
  (channel 3 to 5 mA, current mode) or ``I3?``; channels count from 0 across the daisy chain;
* a set is answered ``OK`` (unless the module is in quiet mode), a get by one number;
* errors arrive as lines ``E<code>:<channel>`` (``[A-Za-z]{1,3}(\\d+):(\\d+)``), e.g. ``E01:03``
  over-voltage (the compliance limit ``VMAX``) on channel 3, ``E02`` over-current, ``E10``
  unrecognised command, ``E11`` bad parameter, ``E12`` bad channel;
* ``I<ch>?`` reads the channel's *measured* current (mA) and ``V<ch>?`` its voltage (V);
  ``VMAX<ch>=`` sets its compliance voltage; ``ID?``, ``NCHAN?``, ``VFULL?``, ``IFULL?``
  identify the module. Full scale (``DEVICE_PROPERTIES`` in qontrol.py): Q8iv 24 mA / 12 V,
  Q8b 83.33 mA / 12 V.

A Qontrol channel has no output relay: ``output_enabled = False`` sets it to 0 V (``V<ch>=0``).
Over-voltage (E01) in answer to a channel's last set is its ``compliance_tripped``.
"""

from __future__ import annotations

import re

from pymeasure.instruments import Channel, Instrument
from pymeasure.instruments.validators import strict_range

from chil.bench.drivers.heater import HeaterOutput, HeaterSource, heater_current_control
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

    def arm(self, *, compliance_V: float) -> None:
        self.compliance_V = compliance_V


class QontrolQ8(HeaterSource, Instrument):
    """Qontrol Q8iv / Q8b daisy chain of ``channels`` outputs (8 per module), over one serial port."""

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
