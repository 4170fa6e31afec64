"""Emulated heater sources: one output model, and the Keysight B2900 and Keithley 2400 SCPI front ends.

:class:`EmulatedOutput` is a current source into its heater load (from the virtual bench's
wiring): the current that flows is the setpoint, limited by the compliance voltage into the
load (an open heater carries none and trips the compliance); in voltage mode it is V / R;
zero while the output is off. Every change is reported to the bench, which keeps the record of
limit violations and of the largest current step (every change of the current that flows, whatever
caused it: a setpoint, a compliance, a mode or an output). The instrument refuses (``-222``) a
setpoint beyond its own range and a number that is not one (``NaN``, ``-104``), as the real one
does; it accepts anything within its range - limits below that are chil's job.

The B2900 front end follows its manual both ways (see ``chil.bench.drivers.keysight_b2900``):
``:OUTP:ON:AUTO`` (on by default: a ``:MEAS``/``:READ``/``:INIT`` switches the output on) and the
ordinary settings of pymeasure's and the guide's clients (ranges, NPLC, sense functions, …) accepted.
The 2400's is :mod:`chil.bench.emulators.k2400`.
"""

from __future__ import annotations

import re

import numpy as np

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number

__all__ = ["EmulatedOutput", "B2900Emulator", "source_mode"]


class EmulatedOutput:
    """One source channel ``id`` of instrument ``name`` (currents in A, voltages in V)."""

    def __init__(self, bench, name: str, id: str, *, range_A: float, max_V: float):
        self.bench, self.name, self.id = bench, name, str(id)
        self.range_A, self.max_V = float(range_A), float(max_V)
        self.reset()

    def reset(self) -> None:
        """Power-on / ``*RST`` state: output off, voltage mode, 0 V, 0 A."""
        self.set_A, self.set_V, self.comp_V, self.on, self.mode = 0.0, 0.0, min(2.0, self.max_V), False, "VOLT"
        self.comp_A = min(0.1, self.range_A)
        self.bench.output_changed(self, 0.0, False)

    @property
    def load_ohm(self) -> float:
        return self.bench.load_ohm(self.name, self.id)

    def actual_A(self) -> float:
        """The current that flows into the heater now, A."""
        r = self.load_ohm
        if not self.on or not np.isfinite(r):
            return 0.0
        if self.mode == "VOLT":
            return float(np.clip(self.set_V / r, -min(self.range_A, self.comp_A), min(self.range_A, self.comp_A)))
        return float(np.sign(self.set_A) * min(abs(self.set_A), self.comp_V / r))

    def volts(self) -> float:
        """The voltage across the output, V."""
        r = self.load_ohm
        if not self.on:
            return 0.0
        if not np.isfinite(r):
            return self.set_V if self.mode == "VOLT" else (self.comp_V if self.set_A else 0.0)
        return self.actual_A() * r

    def tripped(self) -> bool:
        if not self.on or self.mode != "CURR" or self.set_A == 0:
            return False
        r = self.load_ohm
        return (not np.isfinite(r)) or abs(self.set_A) * r > self.comp_V * (1 + 1e-9)

    def _change(self, attr: str, value, *, setpoint: bool = False) -> None:
        old_A, old_on = self.actual_A(), self.on
        setattr(self, attr, value)
        self.bench.output_changed(self, old_A, old_on, setpoint=setpoint)

    def write_current(self, amps: float) -> None:
        if not np.isfinite(amps) or abs(amps) > self.range_A * (1 + 1e-9):
            raise ScpiError(-222, f"Data out of range; {amps:g} A beyond the {self.range_A:g} A range")
        self._change("set_A", float(amps), setpoint=True)

    def write_voltage(self, volts: float) -> None:
        if not np.isfinite(volts) or abs(volts) > self.max_V:
            raise ScpiError(-222, "Data out of range")
        self._change("set_V", float(volts))

    def write_output(self, on: bool) -> None:
        self._change("on", bool(on))

    def write_mode(self, mode: str) -> None:
        self._change("mode", mode)

    def write_compliance(self, volts: float) -> None:
        if not np.isfinite(volts) or not 0 <= volts <= self.max_V:
            raise ScpiError(-222, "Data out of range")
        self._change("comp_V", float(volts))

    def write_compliance_current(self, amps: float) -> None:
        if not np.isfinite(amps) or not 0 <= abs(amps) <= self.range_A:
            raise ScpiError(-222, "Data out of range")
        self._change("comp_A", abs(float(amps)))


def source_mode(arg: str) -> str:
    """'CURR' or 'VOLT' from a SCPI source-function argument (-224 otherwise)."""
    t = arg.strip().upper()
    if t.startswith("CURR"):
        return "CURR"
    if t.startswith("VOLT"):
        return "VOLT"
    raise ScpiError(-224, "Illegal parameter value")


class B2900Emulator(ScpiEmulator):
    """Keysight B2901A/B2902A/B2911A/B2912A (1 or 2 channels, +/-3.03 A, 210 V)."""

    COMMANDS = (
        ("SOURce#:FUNCtion[:MODE]", "_set_mode"),
        ("SOURce#:FUNCtion[:MODE]?", "_get_mode"),
        ("SOURce#:CURRent[:LEVel][:IMMediate][:AMPLitude]", "_set_curr"),
        ("SOURce#:CURRent[:LEVel][:IMMediate][:AMPLitude]?", "_get_curr"),
        ("SOURce#:VOLTage[:LEVel][:IMMediate][:AMPLitude]", "_set_volt"),
        ("SOURce#:VOLTage[:LEVel][:IMMediate][:AMPLitude]?", "_get_volt"),
        ("SENSe#:VOLTage[:DC]:PROTection[:LEVel]", "_set_comp"),
        ("SENSe#:VOLTage[:DC]:PROTection[:LEVel]?", "_get_comp"),
        ("SENSe#:CURRent[:DC]:PROTection[:LEVel]", "_set_comp_i"),
        ("SENSe#:CURRent[:DC]:PROTection[:LEVel]?", "_get_comp_i"),
        ("SENSe#:VOLTage[:DC]:PROTection:TRIPped?", "_get_trip"),
        ("SENSe#:FUNCtion[:ON]", "_noop"),
        ("SENSe#:FUNCtion[:ON]?", "_get_sense"),
        ("OUTPut#[:STATe]", "_set_out"),
        ("OUTPut#[:STATe]?", "_get_out"),
        ("OUTPut#:ON:AUTO", "_set_auto"),
        ("OUTPut#:ON:AUTO?", "_get_auto"),
        ("MEASure[:SCALar]:CURRent[:DC]?", "_meas_curr"),
        ("MEASure[:SCALar]:VOLTage[:DC]?", "_meas_volt"),
        ("MEASure?", "_meas_all"),
        ("INITiate[:IMMediate][:ALL]", "_init"),
    )
    SETTINGS = (
        ("SOURce#:CURRent:RANGe[:UPPer]", ("num", 0.0, 3.03), 0.1),
        ("SOURce#:CURRent:RANGe:AUTO", ("bool",), True),
        ("SOURce#:VOLTage:RANGe[:UPPer]", ("num", 0.0, 210.0), 2.0),
        ("SOURce#:VOLTage:RANGe:AUTO", ("bool",), True),
        ("SENSe#:CURRent[:DC]:NPLCycles", ("num", 4e-4, 100.0), 0.1),
        ("SENSe#:VOLTage[:DC]:NPLCycles", ("num", 4e-4, 100.0), 0.1),
        ("SENSe#:CURRent[:DC]:RANGe[:UPPer]", ("num", 0.0, 3.03), 0.1),
        ("SENSe#:CURRent[:DC]:RANGe:AUTO", ("bool",), True),
        ("SENSe#:VOLTage[:DC]:RANGe[:UPPer]", ("num", 0.0, 210.0), 2.0),
        ("SENSe#:VOLTage[:DC]:RANGe:AUTO", ("bool",), True),
        ("SENSe#:REMote", ("bool",), False),
        ("FORMat[:DATA]", ("choice", ("ASCii", "REAL")), "ASC"),
    )

    def __init__(self, bench, spec):
        from chil.bench.drivers.keysight_b2900 import B2900_MODELS

        n, range_mA, max_V = B2900_MODELS[spec.options.get("model", "B2902A")]
        self.IDN = f"Keysight Technologies,{spec.options.get('model', 'B2902A')},VIRTUAL,chil"
        self.outputs = {
            str(c): EmulatedOutput(bench, spec.name, str(c), range_A=range_mA * 1e-3, max_V=max_V)
            for c in range(1, n + 1)
        }
        self.auto_on = dict.fromkeys(self.outputs, True)
        super().__init__(bench, spec)

    def reset(self) -> None:
        for o in self.outputs.values():
            o.reset()
        self.auto_on = dict.fromkeys(self.outputs, True)

    def _out(self, c: int) -> EmulatedOutput:
        if str(c) not in self.outputs:
            raise ScpiError(-114, f"Header suffix out of range; channel {c}")
        return self.outputs[str(c)]

    def _channels(self, args: str) -> list[EmulatedOutput]:
        m = re.match(r"^\s*\(@([\d,:\s]+)\)\s*$", args)
        if not args.strip():
            return [self._out(1)]
        if m is None:
            raise ScpiError(-104, "Data type error; channel list (@1,2) expected")
        return [self._out(int(c)) for c in m.group(1).replace(" ", "").split(",")]

    def _measuring(self, outs) -> list[EmulatedOutput]:
        """A measurement runs an :INITiate: an output that is off turns on where ``:OUTP:ON:AUTO`` is on."""
        for o in outs:
            if not o.on and self.auto_on[o.id]:
                o.write_output(True)
        return outs

    def _set_mode(self, sfx, a):
        self._out(sfx[0]).write_mode(source_mode(a))

    def _get_mode(self, sfx, a):
        return self._out(sfx[0]).mode

    def _set_curr(self, sfx, a):
        self._out(sfx[0]).write_current(number(a))

    def _get_curr(self, sfx, a):
        return f"{self._out(sfx[0]).set_A:+.8E}"

    def _set_volt(self, sfx, a):
        self._out(sfx[0]).write_voltage(number(a))

    def _get_volt(self, sfx, a):
        return f"{self._out(sfx[0]).set_V:+.8E}"

    def _set_comp(self, sfx, a):
        self._out(sfx[0]).write_compliance(number(a))

    def _get_comp(self, sfx, a):
        return f"{self._out(sfx[0]).comp_V:+.8E}"

    def _set_comp_i(self, sfx, a):
        self._out(sfx[0]).write_compliance_current(number(a))

    def _get_comp_i(self, sfx, a):
        return f"{self._out(sfx[0]).comp_A:+.8E}"

    def _get_trip(self, sfx, a):
        return "1" if self._out(sfx[0]).tripped() else "0"

    def _get_sense(self, sfx, a):
        return '"VOLT","CURR"'

    def _set_out(self, sfx, a):
        self._out(sfx[0]).write_output(boolean(a))

    def _get_out(self, sfx, a):
        return "1" if self._out(sfx[0]).on else "0"

    def _set_auto(self, sfx, a):
        self._out(sfx[0])
        self.auto_on[str(sfx[0])] = boolean(a)

    def _get_auto(self, sfx, a):
        return "1" if self.auto_on[str(self._out(sfx[0]).id)] else "0"

    def _init(self, sfx, a):
        self._measuring(self._channels(a))

    def _meas_curr(self, sfx, a):
        return ",".join(f"{o.actual_A():+.8E}" for o in self._measuring(self._channels(a)))

    def _meas_volt(self, sfx, a):
        return ",".join(f"{o.volts():+.8E}" for o in self._measuring(self._channels(a)))

    def _meas_all(self, sfx, a):
        out = []
        for o in self._measuring(self._channels(a)):
            i, v = o.actual_A(), o.volts()
            r = v / i if i else 9.91e37
            out += [f"{v:+.8E}", f"{i:+.8E}", f"{r:+.8E}", f"{0.0:+.8E}", f"{0:+.8E}", f"{o.set_V:+.8E}"]
        return ",".join(out)
