"""Keithley 2400 SourceMeter as a heater source: the current-sourcing commands chil needs, and nothing else.

pymeasure's :class:`pymeasure.instruments.keithley.Keithley2400` exposes the whole instrument
(``source_voltage``, ``apply_voltage``, ranges, triggers, …) and writes ``:FORMAT:ELEMENTS`` in its
``__init__``; any of those could put a ring above its limit, so this driver does not inherit it (a
lab's pymeasure 2400 object handed to ``BenchChip`` is used through its adapter). Commands, from
the *2400 Series SourceMeter User's Manual*, section 18 (SCPI command reference):

* SOURce subsystem: ``:SOURce:FUNCtion CURRent`` (never VOLTage), ``:SOURce:CURRent[:LEVel]`` (A),
  ``:SOURce:VOLTage[:LEVel]`` (V; only lowered, for an output found on in voltage mode),
  ``:SOURce:CLEar:AUTO OFF`` - "with auto output-off disabled, the source output must be on before an
  :INITiate or :READ? can be used" - sent at connect, so a reading never switches an output on;
* SENSe subsystem: ``:SENSe:VOLTage:PROTection[:LEVel]`` (compliance, V),
  ``:SENSe:VOLTage:PROTection:TRIPped?``;
* OUTPut subsystem: ``:OUTPut[:STATe]``;
* ``:READ?`` (section 17, signal oriented measurement commands) returns the elements of
  ``:FORMat:ELEMents VOLTage,CURRent,RESistance,TIME,STATus`` (current second); ``:MEASure?`` is
  never sent: "when :MEASure? is sent, the source turns on".

Range: +/-1.05 A, 210 V. One output, id "1".
"""

from __future__ import annotations

from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.heater import heater_current_control, voltage_down_control
from chil.bench.drivers.source import HeaterOutput, HeaterSource, rules

__all__ = ["Keithley2400Heater", "Keithley2400Output"]

_ELEMENTS = ":FORM:ELEM VOLT,CURR,RES,TIME,STAT"


class Keithley2400Output(HeaterOutput, Channel):
    """The single output of a 2400 (id "1")."""

    source_mode = Channel.control(
        ":SOUR:FUNC?",
        ":SOUR:FUNC %s",
        """Control the source function: 'current' ('voltage' is refused by the guard).""",
        validator=strict_discrete_set,
        values={"current": "CURR", "voltage": "VOLT"},
        map_values=True,
        cast=str,
    )

    current_mA = heater_current_control(
        ":SOUR:CURR?", ":SOUR:CURR %.6E", """Control the current setpoint in mA (sent in A), within the HeaterLimit."""
    )

    source_voltage_V = voltage_down_control(
        ":SOUR:VOLT?", ":SOUR:VOLT %.6E", """Control the source voltage, V: only a step toward 0 V."""
    )

    measured_current_mA = Channel.measurement(
        ":READ?", """Measure the output current, mA (the output must be on).""", get_process_list=lambda v: v[1] * 1e3
    )

    compliance_V = Channel.control(
        ":SENS:VOLT:PROT?",
        ":SENS:VOLT:PROT %g",
        """Control the compliance voltage, V (0..210).""",
        validator=strict_range,
        values=(0.0, 210.0),
    )

    compliance_tripped = Channel.measurement(
        ":SENS:VOLT:PROT:TRIP?",
        """Get whether the output is in compliance (bool).""",
        get_process=lambda v: bool(int(v)),
    )

    output_enabled = Channel.control(
        ":OUTP?",
        ":OUTP %d",
        """Control the output (bool); on needs current mode and a setpoint within the limit.""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )


class Keithley2400Heater(HeaterSource, SCPIMixin, Instrument):
    """Keithley 2400 with one heater-limited output ``heater("1")``."""

    RULES = rules(
        (r":SOUR:FUNC (?P<ch>)CURR", "mode_current"),
        (r":SOUR:CURR (?P<ch>){v}", "current_A"),
        (r":SOUR:VOLT (?P<ch>){v}", "volts_down"),
        (r":SENS:VOLT:PROT {v}", None),
        (r":OUTP (?P<ch>){v}", "output"),
        (r":SOUR:CLE:AUTO OFF", None),
        (_ELEMENTS.replace(",", r",\s*"), None),
        (r":READ\?", "measure"),
        (r":(SOUR:(FUNC|CURR|VOLT)|SENS:VOLT:PROT(:TRIP)?|OUTP)\?", None),
        (r"(SYST:ERR\?|\*IDN\?|\*CLS|\*OPC\?)", None),
    )

    def __init__(self, adapter, name: str = "Keithley 2400", **kwargs):
        super().__init__(adapter, name, **kwargs)
        self._prepared = False
        self.output = self.add_child(Keithley2400Output, 1, attr_name="output")
        self.output._init_heater(range_mA=1050.0, where=f"{name} output")
        self.heaters = {"1": self.output}

    def wire_channel(self, text: str):
        """The 2400 has one output: every channel command is its."""
        return self.output

    def measure_allowed(self, channel) -> bool:
        """``:READ?`` only after ``:SOUR:CLE:AUTO OFF`` (then it never switches the output on)."""
        return self._prepared

    def prepare(self) -> None:
        """``:SOUR:CLE:AUTO OFF`` and the reading elements (current is the second)."""
        self.write(":SOUR:CLE:AUTO OFF")
        self.write(_ELEMENTS)
        self._prepared = True

    @property
    def source_current(self) -> float:
        """Control the source current in A, through the heater limit of ``output``."""
        return self.output.current_mA * 1e-3

    @source_current.setter
    def source_current(self, amps: float) -> None:
        self.output.current_mA = float(amps) * 1e3
