"""Emulated heater sources: one output model, and the Keysight B2900 and Keithley 2400 SCPI front ends.

:class:`EmulatedOutput` is a current source into its heater load (from the virtual bench's
wiring): the current that flows is the setpoint, limited by the compliance voltage into the
load (an open heater carries none and trips the compliance); in voltage mode it is V / R;
zero while the output is off. Every setpoint or output change is reported to the bench, which keeps the
record of limit violations and ramp steps. The instrument refuses (``-222``) a setpoint beyond
its own range, as the real one does; it accepts anything within its range - limits below that
are chil's job.
"""

from __future__ import annotations

import re

import numpy as np

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number

__all__ = ["EmulatedOutput", "B2900Emulator", "Keithley2400Emulator"]


class EmulatedOutput:
    """One source channel ``id`` of instrument ``name`` (currents in A, voltages in V)."""

    def __init__(self, bench, name: str, id: str, *, range_A: float, max_V: float):
        self.bench, self.name, self.id = bench, name, str(id)
        self.range_A, self.max_V = float(range_A), float(max_V)
        self.reset()

    def reset(self) -> None:
        self.set_A, self.set_V, self.comp_V, self.on, self.mode = 0.0, 0.0, min(2.0, self.max_V), False, "VOLT"
        self.bench.output_changed(self, 0.0, False)

    @property
    def load_ohm(self) -> float:
        return self.bench.load_ohm(self.name, self.id)

    def actual_A(self) -> float:
        r = self.load_ohm
        if not self.on or not np.isfinite(r):
            return 0.0
        if self.mode == "VOLT":
            return float(np.clip(self.set_V / r, -self.range_A, self.range_A))
        return float(np.sign(self.set_A) * min(abs(self.set_A), self.comp_V / r))

    def tripped(self) -> bool:
        if not self.on or self.mode != "CURR" or self.set_A == 0:
            return False
        r = self.load_ohm
        return (not np.isfinite(r)) or abs(self.set_A) * r > self.comp_V * (1 + 1e-9)

    def write_current(self, amps: float) -> None:
        if abs(amps) > self.range_A * (1 + 1e-9):
            raise ScpiError(-222, f"Data out of range; {amps:g} A beyond the {self.range_A:g} A range")
        old_A, old_on = self.actual_A(), self.on
        self.set_A = float(amps)
        self.bench.output_changed(self, old_A, old_on, setpoint=True)

    def write_voltage(self, volts: float) -> None:
        if abs(volts) > self.max_V:
            raise ScpiError(-222, "Data out of range")
        old_A, old_on = self.actual_A(), self.on
        self.set_V = float(volts)
        self.bench.output_changed(self, old_A, old_on)

    def write_output(self, on: bool) -> None:
        old_A, old_on = self.actual_A(), self.on
        self.on = bool(on)
        self.bench.output_changed(self, old_A, old_on)

    def write_mode(self, mode: str) -> None:
        old_A, old_on = self.actual_A(), self.on
        self.mode = mode
        self.bench.output_changed(self, old_A, old_on)

    def write_compliance(self, volts: float) -> None:
        if not 0 <= volts <= self.max_V:
            raise ScpiError(-222, "Data out of range")
        old_A, old_on = self.actual_A(), self.on
        self.comp_V = float(volts)
        self.bench.output_changed(self, old_A, old_on)


def _mode(arg: str) -> str:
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
        ("SENSe#:VOLTage[:DC]:PROTection[:LEVel]", "_set_comp"),
        ("SENSe#:VOLTage[:DC]:PROTection[:LEVel]?", "_get_comp"),
        ("SENSe#:VOLTage[:DC]:PROTection:TRIPped?", "_get_trip"),
        ("OUTPut#[:STATe]", "_set_out"),
        ("OUTPut#[:STATe]?", "_get_out"),
        ("MEASure:CURRent[:DC]?", "_meas_curr"),
        ("MEASure:VOLTage[:DC]?", "_meas_volt"),
    )

    def __init__(self, bench, spec):
        from chil.bench.drivers.keysight_b2900 import B2900_MODELS

        n, range_mA, max_V = B2900_MODELS[spec.options.get("model", "B2902A")]
        self.IDN = f"Keysight Technologies,{spec.options.get('model', 'B2902A')},VIRTUAL,chil"
        self.outputs = {
            str(c): EmulatedOutput(bench, spec.name, str(c), range_A=range_mA * 1e-3, max_V=max_V)
            for c in range(1, n + 1)
        }
        super().__init__(bench, spec)

    def reset(self) -> None:
        for o in self.outputs.values():
            o.reset()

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

    def _set_mode(self, sfx, a):
        self._out(sfx[0]).write_mode(_mode(a))

    def _get_mode(self, sfx, a):
        return self._out(sfx[0]).mode

    def _set_curr(self, sfx, a):
        self._out(sfx[0]).write_current(number(a))

    def _get_curr(self, sfx, a):
        return f"{self._out(sfx[0]).set_A:+.8E}"

    def _set_comp(self, sfx, a):
        self._out(sfx[0]).write_compliance(number(a))

    def _get_comp(self, sfx, a):
        return f"{self._out(sfx[0]).comp_V:+.8E}"

    def _get_trip(self, sfx, a):
        return "1" if self._out(sfx[0]).tripped() else "0"

    def _set_out(self, sfx, a):
        self._out(sfx[0]).write_output(boolean(a))

    def _get_out(self, sfx, a):
        return "1" if self._out(sfx[0]).on else "0"

    def _meas_curr(self, sfx, a):
        return ",".join(f"{o.actual_A():+.8E}" for o in self._channels(a))

    def _meas_volt(self, sfx, a):
        outs = self._channels(a)
        return ",".join(f"{o.actual_A() * (o.load_ohm if np.isfinite(o.load_ohm) else 0.0):+.8E}" for o in outs)


class Keithley2400Emulator(ScpiEmulator):
    """Keithley 2400 SourceMeter (one output, +/-1.05 A, 210 V); ``:MEAS:CURR?`` returns the five elements."""

    IDN = "KEITHLEY INSTRUMENTS INC.,MODEL 2400,VIRTUAL,chil"
    COMMANDS = (
        ("SOURce:FUNCtion[:MODE]", "_set_mode"),
        ("SOURce:FUNCtion[:MODE]?", "_get_mode"),
        ("SOURce:CURRent[:LEVel][:IMMediate][:AMPLitude]", "_set_curr"),
        ("SOURce:CURRent[:LEVel][:IMMediate][:AMPLitude]?", "_get_curr"),
        ("SENSe:VOLTage[:DC]:PROTection[:LEVel]", "_set_comp"),
        ("SENSe:VOLTage[:DC]:PROTection[:LEVel]?", "_get_comp"),
        ("SENSe:VOLTage[:DC]:PROTection:TRIPped?", "_get_trip"),
        ("OUTPut[:STATe]", "_set_out"),
        ("OUTPut[:STATe]?", "_get_out"),
        ("MEASure:CURRent[:DC]?", "_meas"),
        ("FORMat:ELEMents", "_noop"),
    )

    def __init__(self, bench, spec):
        self.output = EmulatedOutput(bench, spec.name, "1", range_A=1.05, max_V=210.0)
        super().__init__(bench, spec)

    def reset(self) -> None:
        self.output.reset()

    def _set_mode(self, sfx, a):
        self.output.write_mode(_mode(a))

    def _get_mode(self, sfx, a):
        return self.output.mode

    def _set_curr(self, sfx, a):
        self.output.write_current(number(a))

    def _get_curr(self, sfx, a):
        return f"{self.output.set_A:+.6E}"

    def _set_comp(self, sfx, a):
        self.output.write_compliance(number(a))

    def _get_comp(self, sfx, a):
        return f"{self.output.comp_V:+.6E}"

    def _get_trip(self, sfx, a):
        return "1" if self.output.tripped() else "0"

    def _set_out(self, sfx, a):
        self.output.write_output(boolean(a))

    def _get_out(self, sfx, a):
        return "1" if self.output.on else "0"

    def _meas(self, sfx, a):
        i = self.output.actual_A()
        r = self.output.load_ohm if np.isfinite(self.output.load_ohm) else 9.9e37
        v = i * r if np.isfinite(self.output.load_ohm) else 0.0
        status = 8 if self.output.tripped() else 0
        return f"{v:+.6E},{i:+.6E},{r:+.6E},{0.0:+.6E},{status:+.6E}"
