"""Keysight B2900 series precision source/measure units (B2901A/B2902A/B2911A/B2912A and B versions).

Commands from the *Keysight B2900 Series SMU SCPI Command Reference* (subsystem commands; ``c`` is
the channel, 1 or 2):

* SOURce subsystem: ``:SOURce[c]:FUNCtion:MODE CURRent`` (chil never selects VOLTage),
  ``:SOURce[c]:CURRent[:LEVel][:IMMediate][:AMPLitude]`` (A), ``:SOURce[c]:VOLTage`` (V; only ever
  *lowered*, for a channel found on in voltage mode);
* SENSe subsystem: ``:SENSe[c]:VOLTage:PROTection[:LEVel]`` (compliance, V) and
  ``:SENSe[c]:VOLTage:PROTection:TRIPped?`` (1 while limited by the compliance);
* OUTPut subsystem: ``:OUTPut[c][:STATe]`` and ``:OUTPut[c]:ON:AUTO`` - "if this function is enabled
  (the default), the source output is automatically turned on when the :INITiate or :READ command is
  sent"; a spot ``:MEASure`` runs one, so chil sends ``:OUTP[c]:ON:AUTO 0`` at connect before any
  measurement, and measures a channel found off not at all (its current is 0);
* MEASure subsystem: ``:MEASure:CURRent[:DC]? (@c[,c...])`` and ``:MEASure:VOLTage[:DC]? (@c)`` (one
  reply for a list of channels).

Ranges from the B2900 data sheet: +/-3.03 A DC, 210 V. Every channel drives one heater: its
``current_mA`` is validated by the channel's :class:`~chil.bench.drivers.heater.HeaterLimit` before
anything is written, and :meth:`KeysightB2900.guard` refuses every command not listed in ``RULES``.
"""

from __future__ import annotations

import numpy as np
from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.heater import heater_current_control, voltage_down_control
from chil.bench.drivers.source import HeaterOutput, HeaterSource, rules
from chil.bench.errors import InstrumentError

__all__ = ["KeysightB2900", "B2900Channel", "B2900_MODELS"]

#: model -> (channels, current range mA, voltage range V), B2900 data sheet.
B2900_MODELS = {
    m: (int(m[-2]), 3030.0, 210.0)
    for m in ("B2901A", "B2902A", "B2911A", "B2912A", "B2901B", "B2902B", "B2911B", "B2912B")
}


class B2900Channel(HeaterOutput, Channel):
    """One SMU channel ``c`` (1 or 2) sourcing current into a heater."""

    source_mode = Channel.control(
        ":SOUR{ch}:FUNC:MODE?",
        ":SOUR{ch}:FUNC:MODE %s",
        """Control the source function: 'current' (heaters; 'voltage' is refused by the guard).""",
        validator=strict_discrete_set,
        values={"current": "CURR", "voltage": "VOLT"},
        map_values=True,
        cast=str,
    )

    current_mA = heater_current_control(
        ":SOUR{ch}:CURR?",
        ":SOUR{ch}:CURR %.6E",
        """Control the current setpoint in mA (sent in A): within the channel's HeaterLimit
        (the ring's limit, the 3.03 A range, or any step toward zero).""",
    )

    source_voltage_V = voltage_down_control(
        ":SOUR{ch}:VOLT?",
        ":SOUR{ch}:VOLT %.6E",
        """Control the source voltage, V: only a step toward 0 V from the voltage read back (a channel
        found sourcing voltage is brought down this way).""",
    )

    measured_current_mA = Channel.measurement(
        ":MEAS:CURR? (@{ch})", """Measure the output current in mA (connect first).""", get_process=lambda v: v * 1e3
    )

    compliance_V = Channel.control(
        ":SENS{ch}:VOLT:PROT?",
        ":SENS{ch}:VOLT:PROT %g",
        """Control the compliance voltage while sourcing current, V (0..210).""",
        validator=strict_range,
        values=(0.0, 210.0),
    )

    compliance_tripped = Channel.measurement(
        ":SENS{ch}:VOLT:PROT:TRIP?",
        """Get whether the output is limited by its compliance voltage (bool).""",
        get_process=lambda v: bool(int(v)),
    )

    output_enabled = Channel.control(
        ":OUTP{ch}?",
        ":OUTP{ch} %d",
        """Control the output relay (bool); switching it on needs current mode and a setpoint within the limit.""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )


class KeysightB2900(HeaterSource, SCPIMixin, Instrument):
    """Keysight B2900 SMU; ``model`` sets the number of channels (1 or 2). Channel ids: "1", "2"."""

    RULES = rules(
        (r":SOUR(?P<ch>\d):FUNC:MODE CURR", "mode_current"),
        (r":SOUR(?P<ch>\d):CURR {v}", "current_A"),
        (r":SOUR(?P<ch>\d):VOLT {v}", "volts_down"),
        (r":SENS\d:VOLT:PROT {v}", None),
        (r":OUTP(?P<ch>\d) {v}", "output"),
        (r":OUTP\d:ON:AUTO 0", None),
        (r":MEAS:(CURR|VOLT)\? \(@[\d,]+\)", "measure"),
        (r":(SOUR\d:(FUNC:MODE|CURR|VOLT)|SENS\d:VOLT:PROT(:TRIP)?|OUTP\d(:ON:AUTO)?)\?", None),
        (r"(SYST:ERR\?|\*IDN\?|\*CLS|\*OPC\?)", None),
    )

    def __init__(self, adapter, name: str = "Keysight B2900", *, model: str = "B2902A", **kwargs):
        if model not in B2900_MODELS:
            raise ValueError(f"unknown B2900 model {model!r}; choose one of {', '.join(B2900_MODELS)}")
        super().__init__(adapter, name, **kwargs)
        self.model = model
        self._auto_on_disabled = False
        n, range_mA, _ = B2900_MODELS[model]
        self.heaters = {}
        for c in range(1, n + 1):
            ch = self.add_child(B2900Channel, c)
            ch._init_heater(range_mA=range_mA, where=f"{name} channel {c}")
            self.heaters[str(c)] = ch

    def measure_allowed(self, channel) -> bool:
        """A spot measurement is sent only once the automatic output-on is disabled (``prepare``)."""
        return self._auto_on_disabled

    def prepare(self) -> None:
        """``:OUTP[c]:ON:AUTO 0`` on every channel: a measurement never switches an output on."""
        for c in self.heaters:
            self.write(f":OUTP{c}:ON:AUTO 0")
        self._auto_on_disabled = True

    def measure_currents_mA(self, ids) -> np.ndarray:
        """``:MEASure:CURRent? (@1,2)``: every listed channel in one round-trip (mA)."""
        values = self.values(f":MEAS:CURR? (@{','.join(str(int(i)) for i in ids)})")
        if len(values) != len(ids):
            raise InstrumentError(f"{self.name}: :MEAS:CURR? returned {len(values)} values for {len(ids)} channels")
        return np.asarray(values, dtype=float) * 1e3
