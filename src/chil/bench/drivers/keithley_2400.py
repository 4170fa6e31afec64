"""Keithley 2400 SourceMeter as a heater source: pymeasure's driver with the heater limit added.

:class:`pymeasure.instruments.keithley.Keithley2400` is reused as is (its ``__init__`` sets
``:FORMAT:ELEMENTS VOLTAGE, CURRENT, RESISTANCE, TIME, STATUS``); this subclass adds one
:class:`Keithley2400Output` channel (id "1") whose ``current_mA`` is validated by the heater
limit, and routes pymeasure's own ``source_current`` (A) through it, so neither path can
exceed the ring's limit. Commands (2400 SCPI reference, as in pymeasure): ``:SOURce:CURRent``,
``:SENSe:VOLTage:PROTection`` (compliance), ``:SENSe:VOLTage:PROTection:TRIPped?``,
``:MEASure:CURRent?`` (the elements above; current is the second), ``:OUTPut``. Range:
+/-1.05 A, 210 V.
"""

from __future__ import annotations

from pymeasure.instruments import Channel
from pymeasure.instruments.keithley import Keithley2400
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.heater import HeaterOutput, HeaterSource, heater_current_control

__all__ = ["Keithley2400Heater", "Keithley2400Output"]


class Keithley2400Output(HeaterOutput, Channel):
    """The single output of a 2400 (id "1")."""

    source_mode = Channel.control(
        ":SOUR:FUNC?",
        ":SOUR:FUNC %s",
        """Control the source function: 'current' or 'voltage'.""",
        validator=strict_discrete_set,
        values={"current": "CURR", "voltage": "VOLT"},
        map_values=True,
        cast=str,
    )

    current_mA = heater_current_control(
        ":SOUR:CURR?", ":SOUR:CURR %.6E", """Control the current setpoint in mA (sent in A), within the HeaterLimit."""
    )

    measured_current_mA = Channel.measurement(
        ":MEAS:CURR?", """Measure the output current, mA.""", get_process_list=lambda v: v[1] * 1e3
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
        """Control the output (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )


class Keithley2400Heater(HeaterSource, Keithley2400):
    """pymeasure's Keithley 2400 with one heater-limited output ``heater("1")``."""

    def __init__(self, adapter, name: str = "Keithley 2400", **kwargs):
        super().__init__(adapter, name, **kwargs)
        self.output = self.add_child(Keithley2400Output, 1, attr_name="output")
        self.output._init_heater(range_mA=1050.0, where=f"{name} output")
        self.heaters = {"1": self.output}

    @property
    def source_current(self) -> float:
        """Control the source current in A, through the heater limit of ``output``."""
        return self.output.current_mA * 1e-3

    @source_current.setter
    def source_current(self, amps: float) -> None:
        self.output.current_mA = float(amps) * 1e3
