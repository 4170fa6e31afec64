"""Emulated light sources: Keysight N7776C tunable laser and N776x variable optical attenuators (SCPI).

Laser (slot 0 command set, the forms pymeasure's driver sends, e.g. ``sour0:wav 1542.2nm``):

* ``:LOCK 1,<pin>`` locks the laser and ``:LOCK 0,<pin>`` unlocks it (PIN 1234, as pymeasure);
  a locked laser refuses to switch on (``-221``);
* sweeps: ``:WAV:SWE:MODE CONT|STEP|MAN``, ``STARt``, ``STOP``, ``STEP``, ``SPEed`` (coerced to the nearest of
  0.5, 1, 50, 80, 200 nm/s, as the instrument accepts only those), ``CYCLes``, ``LLOGging``,
  ``:TRIG0:OUTP STF``, ``:WAV:SWE:CHEC?`` (``0,OK`` or the guide's codes, e.g. 373 for more than
  100 001 triggers), ``:WAV:SWE 1`` (the sweep runs at once: every armed meter channel gets one
  trigger per step, spaced step/speed in time; in MAN mode it sits at the start and
  ``:WAV:SWE:STEP:NEXT`` moves it one step), ``:READ:DATA? LLOG`` (float64 block, m);
* a wavelength change of a laser that feeds an input is reported to the bench (the twin sees it).

Every setting is read back with its query (``sour0:wav:swe:star?``, ``stop?``, ``step?``, ``rep?``,
``TRIG0:INP?``, …), as the programming guide lists them.

VOA: ``:INPut[n]:ATTenuation`` (dB, ``MIN``/``MAX``; ``:INPut[n]:ATTenuation? MIN|MAX`` the range),
``:INPut[n]:WAVelength`` (m), ``:OUTPut[n][:STATe]``. ``*RST`` turns lasers off and shuts every VOA.
"""

from __future__ import annotations

import numpy as np
from pyvisa.util import to_ieee_block

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number, number_or_limit

__all__ = ["N7776CEmulator", "N776xEmulator"]

_SPEEDS = (0.5, 1.0, 50.0, 80.0, 200.0)
_MAX_TRIGGERS = 100_001
_PIN = "1234"


class N7776CEmulator(ScpiEmulator):
    """Keysight N7776C tunable laser emulated on the twin: wavelength, power, output, sweeps."""

    IDN = "Keysight Technologies,N7776C,VIRTUAL,chil"
    p = "SOURce#:WAVelength:SWEep"
    COMMANDS = (
        ("LOCK", "_set_lock"),
        ("LOCK?", "_get_lock"),
        ("SOURce#:POWer:STATe", "_set_on"),
        ("SOURce#:POWer:STATe?", "_get_on"),
        ("SOURce#:POWer:UNIT", "_set_unit"),
        ("SOURce#:POWer:UNIT?", "_get_unit"),
        ("SOURce#:POWer[:LEVel][:IMMediate][:AMPLitude]", "_set_pow"),
        ("SOURce#:POWer[:LEVel][:IMMediate][:AMPLitude]?", "_get_pow"),
        ("SOURce#:WAVelength[:CW]", "_set_wl"),
        ("SOURce#:WAVelength[:CW]?", "_get_wl"),
        (f"{p}:MODE", "_set_mode"),
        (f"{p}:MODE?", "_get_mode"),
        (f"{p}:STARt", "_set_start"),
        (f"{p}:STARt?", "_get_start"),
        (f"{p}:STOP", "_set_stop"),
        (f"{p}:STOP?", "_get_stop"),
        (f"{p}:STEP[:WIDTh]", "_set_step"),
        (f"{p}:STEP[:WIDTh]?", "_get_step"),
        (f"{p}:SPEed", "_set_speed"),
        (f"{p}:SPEed?", "_get_speed"),
        (f"{p}:CYCLes", "_set_cycles"),
        (f"{p}:CYCLes?", "_get_cycles"),
        (f"{p}:LLOGging", "_set_llog"),
        (f"{p}:LLOGging?", "_get_llog"),
        (f"{p}:REPeat", "_set_repeat"),
        (f"{p}:REPeat?", "_get_repeat"),
        (f"{p}:CHECkparams?", "_check"),
        (f"{p}:EXPectedtriggers?", "_expected"),
        (f"{p}[:STATe]", "_set_sweep"),
        (f"{p}[:STATe]?", "_get_sweep"),
        (f"{p}:STEP:NEXT", "_step_next"),
        (f"{p}:STEP:PREVious", "_step_prev"),
        ("TRIGger#:OUTPut", "_set_trig"),
        ("TRIGger#:OUTPut?", "_get_trig"),
        ("TRIGger#:INPut", "_set_trig_in"),
        ("TRIGger#:INPut?", "_get_trig_in"),
        ("SOURce#:READout:DATA?", "_read_data"),
        ("SOURce#:READout:POINts?", "_read_points"),
    )

    def __init__(self, bench, spec):
        self.locked = False
        super().__init__(bench, spec)

    def reset(self) -> None:
        self.wl_m, self.power_dBm, self.on, self.unit = 1550e-9, 0.0, False, 0
        self.mode, self.start_m, self.stop_m, self.step_m, self.speed = "CONT", 1540e-9, 1560e-9, 1e-12, 50e-9
        self.cycles, self.llog, self.trig_out, self.trig_in, self.repeat = 1, False, "DIS", "IGN", "ONEW"
        self.llog_data: np.ndarray = np.zeros(0)
        self.manual = False
        self.bench.laser_changed(self.spec.name)

    # ------------------------------------------------------------------ output
    def _set_lock(self, sfx, a):
        parts = [s.strip() for s in a.split(",")]
        if len(parts) != 2 or parts[1] != _PIN:
            raise ScpiError(-224, "Illegal parameter value; wrong PIN")
        self.locked = boolean(parts[0])
        if self.locked:
            self.on = False
            self.bench.laser_changed(self.spec.name)

    def _get_lock(self, sfx, a):
        return "1" if self.locked else "0"

    def _set_on(self, sfx, a):
        on = boolean(a)
        if on and self.locked:
            raise ScpiError(-221, "Settings conflict; the laser is locked")
        self.on = on
        self.bench.laser_changed(self.spec.name)

    def _get_on(self, sfx, a):
        return "1" if self.on else "0"

    def _set_unit(self, sfx, a):
        t = a.strip().upper()
        if t not in ("0", "1", "DBM", "W"):
            raise ScpiError(-224, "Illegal parameter value")
        self.unit = 0 if t in ("0", "DBM") else 1

    def _get_unit(self, sfx, a):
        return f"+{self.unit}"

    def _set_pow(self, sfx, a):
        v = number(a, default_unit="DBM" if self.unit == 0 else "W")
        if "W" in a.upper() and "DBM" not in a.upper():
            v = 10 * np.log10(max(v, 1e-12) * 1e3)
        if not -20 <= v <= 13:
            raise ScpiError(-222, "Data out of range")
        self.power_dBm = v
        self.bench.laser_changed(self.spec.name)

    def _get_pow(self, sfx, a):
        return f"{self.power_dBm if self.unit == 0 else 10 ** (self.power_dBm / 10) * 1e-3:+.8E}"

    def _set_wl(self, sfx, a):
        v = number(a, default_unit="M")
        if not 1480e-9 <= v <= 1620e-9:
            raise ScpiError(-222, "Data out of range")
        self.wl_m = v
        self.bench.laser_changed(self.spec.name, tuned=True)

    def _get_wl(self, sfx, a):
        return f"{self.wl_m:+.10E}"

    # ------------------------------------------------------------------ sweeps
    def _set_mode(self, sfx, a):
        t = a.strip().upper()
        if not t.startswith(("CONT", "STEP", "MAN")):
            raise ScpiError(-224, "Illegal parameter value")
        self.mode = t[:4]

    def _get_mode(self, sfx, a):
        return self.mode

    def _set_start(self, sfx, a):
        self.start_m = number(a)

    def _get_start(self, sfx, a):
        return f"{self.start_m:+.10E}"

    def _set_stop(self, sfx, a):
        self.stop_m = number(a)

    def _get_stop(self, sfx, a):
        return f"{self.stop_m:+.10E}"

    def _set_step(self, sfx, a):
        self.step_m = number(a)

    def _get_step(self, sfx, a):
        return f"{self.step_m:+.10E}"

    def _set_repeat(self, sfx, a):
        t = a.strip().upper()
        if t not in ("ONEW", "TWOW"):
            raise ScpiError(-224, "Illegal parameter value")
        self.repeat = t

    def _get_repeat(self, sfx, a):
        return self.repeat

    def _set_trig_in(self, sfx, a):
        t = a.strip().upper()
        if not t.startswith(("IGN", "NEXT", "SWS")):
            raise ScpiError(-224, "Illegal parameter value")
        self.trig_in = t[:4] if t.startswith("NEXT") else t[:3]

    def _get_trig_in(self, sfx, a):
        return self.trig_in

    def _set_speed(self, sfx, a):
        v = number(a) * 1e9  # nm/s
        self.speed = min(_SPEEDS, key=lambda s: abs(s - v)) * 1e-9

    def _get_speed(self, sfx, a):
        return f"{self.speed:+.8E}"

    def _set_cycles(self, sfx, a):
        self.cycles = int(number(a))

    def _get_cycles(self, sfx, a):
        return f"+{self.cycles}"

    def _set_llog(self, sfx, a):
        self.llog = boolean(a)

    def _get_llog(self, sfx, a):
        return "1" if self.llog else "0"

    def _set_trig(self, sfx, a):
        t = a.strip().upper()
        self.trig_out = "STF" if t.startswith("STF") else t[:4]

    def _get_trig(self, sfx, a):
        return self.trig_out

    def _count(self) -> int:
        return int(round((self.stop_m - self.start_m) / self.step_m)) + 1

    def _problem(self):
        if not self.stop_m > self.start_m:
            return '368,"End Wavelength <= Start Wavelength"'
        if self.step_m < 1e-13:
            return '372,"Stepsize too small"'
        if self._count() > _MAX_TRIGGERS:
            return '373,"Number of triggers exceeds allowed limit"'
        if self.llog and (self.mode != "CONT" or self.trig_out != "STF"):
            return '375,"Lambda logging only works Step Finished output trigger configuration"'
        return None

    def _check(self, sfx, a):
        return self._problem() or "0,OK"

    def _expected(self, sfx, a):
        return f"+{self._count()}"

    def _set_sweep(self, sfx, a):
        state = int(number(a))
        if state != 1:
            self.manual = False
            return
        problem = self._problem()
        if problem is not None:
            raise ScpiError(-221, f"Settings conflict; {problem}")
        if not self.on:
            raise ScpiError(-221, "Settings conflict; laser output is off")
        if self.mode == "MAN":  # manual sweep: sit at the start until STEP:NEXT
            self.manual, self.wl_m = True, self.start_m
            self.bench.laser_changed(self.spec.name, tuned=False)
            return
        wl = self.start_m + self.step_m * np.arange(self._count())
        self.llog_data = np.asarray(wl if self.llog else np.zeros(0), dtype=float)
        if self.trig_out == "STF":
            self.bench.sweep(self.spec.name, wl, spacing_s=self.step_m / self.speed)
        self.wl_m = float(wl[-1])
        self.bench.laser_changed(self.spec.name, tuned=False)

    def _get_sweep(self, sfx, a):
        return "+1" if self.manual else "+0"

    def _step(self, sign: int) -> None:
        if not self.manual:
            raise ScpiError(-221, "Settings conflict; no manual sweep is running")
        self.wl_m = float(np.clip(self.wl_m + sign * self.step_m, self.start_m, self.stop_m))
        self.bench.laser_changed(self.spec.name, tuned=False)

    def _step_next(self, sfx, a):
        self._step(+1)

    def _step_prev(self, sfx, a):
        self._step(-1)

    def _read_data(self, sfx, a):
        if not a.strip().upper().startswith("LLOG"):
            raise ScpiError(-224, "Illegal parameter value")
        return to_ieee_block(np.asarray(self.llog_data, dtype=float).tolist(), "d", False)

    def _read_points(self, sfx, a):
        return f"+{len(self.llog_data)}"


class N776xEmulator(ScpiEmulator):
    """N7761A/N7762A/N7764A: attenuation, calibration wavelength and shutter per channel."""

    COMMANDS = (
        ("INPut#:ATTenuation", "_set_att"),
        ("INPut#:ATTenuation?", "_get_att"),
        ("INPut#:WAVelength", "_set_wl"),
        ("INPut#:WAVelength?", "_get_wl"),
        ("OUTPut#[:STATe]", "_set_out"),
        ("OUTPut#[:STATe]?", "_get_out"),
    )
    MAX_DB = 40.0

    def __init__(self, bench, spec):
        self.n = len(spec.channel_ids)
        self.IDN = f"Keysight Technologies,{spec.info.fixed['model']},VIRTUAL,chil"
        super().__init__(bench, spec)

    def reset(self) -> None:
        self.att_dB = np.zeros(self.n + 1)
        self.wl_m = np.full(self.n + 1, 1550e-9)
        self.open = np.zeros(self.n + 1, dtype=bool)

    def _ch(self, n: int) -> int:
        if not 1 <= n <= self.n:
            raise ScpiError(-114, f"Header suffix out of range; channel {n}")
        return n

    def _set_att(self, sfx, a):
        self.att_dB[self._ch(sfx[0])] = number_or_limit(a, 0.0, self.MAX_DB, default=0.0, default_unit="DB")

    def _get_att(self, sfx, a):
        limit = {"MIN": 0.0, "MAX": self.MAX_DB}.get(a.strip().upper()[:3])
        return f"{self.att_dB[self._ch(sfx[0])] if limit is None else limit:+.6E}"

    def _set_wl(self, sfx, a):
        self.wl_m[self._ch(sfx[0])] = number(a)

    def _get_wl(self, sfx, a):
        return f"{self.wl_m[self._ch(sfx[0])]:+.8E}"

    def _set_out(self, sfx, a):
        self.open[self._ch(sfx[0])] = boolean(a)

    def _get_out(self, sfx, a):
        return "1" if self.open[self._ch(sfx[0])] else "0"

    def transmission(self, id: str) -> float:
        n = int(id)
        return float(10 ** (-self.att_dB[n] / 10)) if self.open[n] else 0.0
