"""Emulated Keithley 2400 SourceMeter (SCPI): one :class:`~chil.bench.emulators.sources.EmulatedOutput`.

Follows the *2400 Series SourceMeter User's Manual* both ways (see ``chil.bench.drivers.keithley_2400``):
``:MEASure?`` switches the output on, ``:READ?`` / ``:INITiate`` need it on while auto output-off
(``:SOURce:CLEar:AUTO``) is disabled, readings carry the ``:FORMat:ELEMents`` chosen (current second
by default), and the ordinary settings of pymeasure's ``Keithley2400`` (ranges, NPLC, sense
functions, display, …) are accepted and read back.
"""

from __future__ import annotations

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number
from chil.bench.emulators.sources import EmulatedOutput, source_mode

__all__ = ["Keithley2400Emulator"]


class Keithley2400Emulator(ScpiEmulator):
    """Keithley 2400 SourceMeter (one output, +/-1.05 A, 210 V); readings of the ``:FORMat:ELEMents`` chosen."""

    IDN = "KEITHLEY INSTRUMENTS INC.,MODEL 2400,VIRTUAL,chil"
    COMMANDS = (
        ("SOURce:FUNCtion[:MODE]", "_set_mode"),
        ("SOURce:FUNCtion[:MODE]?", "_get_mode"),
        ("SOURce:CURRent[:LEVel][:IMMediate][:AMPLitude]", "_set_curr"),
        ("SOURce:CURRent[:LEVel][:IMMediate][:AMPLitude]?", "_get_curr"),
        ("SOURce:VOLTage[:LEVel][:IMMediate][:AMPLitude]", "_set_volt"),
        ("SOURce:VOLTage[:LEVel][:IMMediate][:AMPLitude]?", "_get_volt"),
        ("SOURce:CLEar:AUTO", "_set_clear_auto"),
        ("SOURce:CLEar:AUTO?", "_get_clear_auto"),
        ("SOURce:CLEar[:IMMediate]", "_clear"),
        ("SENSe:VOLTage[:DC]:PROTection[:LEVel]", "_set_comp"),
        ("SENSe:VOLTage[:DC]:PROTection[:LEVel]?", "_get_comp"),
        ("SENSe:CURRent[:DC]:PROTection[:LEVel]", "_set_comp_i"),
        ("SENSe:CURRent[:DC]:PROTection[:LEVel]?", "_get_comp_i"),
        ("SENSe:VOLTage[:DC]:PROTection:TRIPped?", "_get_trip"),
        ("SENSe:FUNCtion[:ON]", "_noop"),
        ("SENSe:FUNCtion[:ON]:ALL", "_noop"),
        ("OUTPut[:STATe]", "_set_out"),
        ("OUTPut[:STATe]?", "_get_out"),
        ("FORMat:ELEMents[:SENSe]", "_set_elements"),
        ("FORMat:ELEMents[:SENSe]?", "_get_elements"),
        ("READ?", "_read"),
        ("MEASure[:CURRent[:DC]]?", "_measure"),
        ("MEASure:VOLTage[:DC]?", "_measure"),
        ("MEASure:RESistance?", "_measure"),
        ("INITiate", "_init"),
        ("FETCh?", "_fetch"),
        ("ABORt", "_noop"),
        ("SYSTem:BEEPer[:IMMediate]", "_noop"),
    )
    SETTINGS = (
        ("SOURce:CURRent:RANGe", ("num", -1.05, 1.05), 1e-4),
        ("SOURce:CURRent:RANGe:AUTO", ("bool",), True),
        ("SOURce:VOLTage:RANGe", ("num", -210.0, 210.0), 21.0),
        ("SOURce:VOLTage:RANGe:AUTO", ("bool",), True),
        ("SOURce:CURRent:MODE", ("choice", ("FIXed", "LIST", "SWEep")), "FIX"),
        ("SOURce:VOLTage:MODE", ("choice", ("FIXed", "LIST", "SWEep")), "FIX"),
        ("SOURce:DELay", ("num", 0.0, 999.9999), 0.0),
        ("SOURce:DELay:AUTO", ("bool",), True),
        ("SENSe:CURRent[:DC]:NPLCycles", ("num", 0.01, 10.0), 1.0),
        ("SENSe:VOLTage[:DC]:NPLCycles", ("num", 0.01, 10.0), 1.0),
        ("SENSe:RESistance:NPLCycles", ("num", 0.01, 10.0), 1.0),
        ("SENSe:CURRent[:DC]:RANGe[:UPPer]", ("num", -1.05, 1.05), 1.05e-4),
        ("SENSe:CURRent[:DC]:RANGe:AUTO", ("bool",), True),
        ("SENSe:VOLTage[:DC]:RANGe[:UPPer]", ("num", -210.0, 210.0), 21.0),
        ("SENSe:VOLTage[:DC]:RANGe:AUTO", ("bool",), True),
        ("SENSe:RESistance:RANGe[:UPPer]", ("num", 0.0, 2.1e8), 2.1e5),
        ("SENSe:RESistance:RANGe:AUTO", ("bool",), True),
        ("SENSe:RESistance:MODE", ("choice", ("MANual", "AUTO")), "MAN"),
        ("SYSTem:RSENse", ("bool",), False),
        ("SYSTem:AZERo[:STATe]", ("choice", ("ON", "OFF", "ONCE", "1", "0")), "ON"),
        ("DISPlay:ENABle", ("bool",), True),
        ("TRIGger:COUNt", ("num", 1, 2500), 1),
        ("ARM:COUNt", ("num", 1, 2500), 1),
    )
    _ELEMENTS = ("VOLT", "CURR", "RES", "TIME", "STAT")

    def __init__(self, bench, spec):
        self.output = EmulatedOutput(bench, spec.name, "1", range_A=1.05, max_V=210.0)
        super().__init__(bench, spec)

    def reset(self) -> None:
        self.output.reset()
        self.elements, self.clear_auto = list(self._ELEMENTS), False

    def _set_mode(self, sfx, a):
        self.output.write_mode(source_mode(a))

    def _get_mode(self, sfx, a):
        return self.output.mode

    def _set_curr(self, sfx, a):
        self.output.write_current(number(a))

    def _get_curr(self, sfx, a):
        return f"{self.output.set_A:+.6E}"

    def _set_volt(self, sfx, a):
        self.output.write_voltage(number(a))

    def _get_volt(self, sfx, a):
        return f"{self.output.set_V:+.6E}"

    def _set_clear_auto(self, sfx, a):
        self.clear_auto = boolean(a)

    def _get_clear_auto(self, sfx, a):
        return "1" if self.clear_auto else "0"

    def _clear(self, sfx, a):
        self.output.write_output(False)

    def _set_comp(self, sfx, a):
        self.output.write_compliance(number(a))

    def _get_comp(self, sfx, a):
        return f"{self.output.comp_V:+.6E}"

    def _set_comp_i(self, sfx, a):
        self.output.write_compliance_current(number(a))

    def _get_comp_i(self, sfx, a):
        return f"{self.output.comp_A:+.6E}"

    def _get_trip(self, sfx, a):
        return "1" if self.output.tripped() else "0"

    def _set_out(self, sfx, a):
        self.output.write_output(boolean(a))

    def _get_out(self, sfx, a):
        return "1" if self.output.on else "0"

    def _set_elements(self, sfx, a):
        words = [w.strip().upper() for w in a.split(",") if w.strip()]
        chosen = [e for e in self._ELEMENTS if any(w.startswith(e[:3]) for w in words)]
        if not words or len(chosen) != len(words):
            raise ScpiError(-224, "Illegal parameter value")
        self.elements = chosen

    def _get_elements(self, sfx, a):
        return ",".join(self.elements)

    def _reading(self) -> str:
        o = self.output
        i, v = o.actual_A(), o.volts()
        values = {"VOLT": v, "CURR": i, "RES": v / i if i else 9.91e37, "TIME": 0.0, "STAT": 8 if o.tripped() else 0}
        return ",".join(f"{values[e]:+.6E}" for e in self.elements)

    def _init(self, sfx, a):
        if not self.output.on and not self.clear_auto:
            raise ScpiError(-221, "Settings conflict; the output must be on before :INITiate (auto output-off off)")

    def _read(self, sfx, a):
        self._init(sfx, a)
        return self._reading()

    def _fetch(self, sfx, a):
        return self._reading()

    def _measure(self, sfx, a):
        if not self.output.on:  # ":MEASure? ... the source turns on" (2400 manual, section 17)
            self.output.write_output(True)
        return self._reading()
