"""Emulated Thorlabs PM100 (USB/D/A) with one photodiode sensor head.

``SYSTem:SENSor:IDN?`` (``name,serial,date,type,subtype,flags`` - flags 289: power sensor,
wavelength settable, temperature sensor, as pymeasure decodes them), ``SENSe:CORRection:
WAVelength`` (nm; ``? MIN`` / ``? MAX`` give the sensor's range), ``MEASure[:SCALar]:POWer?``
(W, a fresh reading; also ``READ?``, ``INITiate`` + ``FETCh?``), ``[SENSe:]POWer[:DC]:UNIT W|DBM``,
``[SENSe:]POWer[:DC]:RANGe[:UPPer]`` (W), ``...:RANGe:AUTO``, ``SENSe:AVERage[:COUNt]`` (samples of about
3 ms), ``CONFigure[:SCALar]:POWer``, ``SENSe:CORRection:BEAMdiameter``, ``SYSTem:LFRequency`` (the forms of
the PM100D/PM100USB SCPI command reference and of pymeasure's ``ThorlabsPM100USB``). Fault mode
``stale``: readings are never refreshed.
"""

from __future__ import annotations

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number

__all__ = ["PM100Emulator"]

#: Sensor range of an InGaAs photodiode head (S155C-like), nm.
SENSOR_NM = (800.0, 1700.0)


class PM100Emulator(ScpiEmulator):
    """Thorlabs PM100USB power meter emulated on one row of the twin: wavelength, averaging, power."""

    IDN = "Thorlabs,PM100USB,VIRTUAL,chil"
    COMMANDS = (
        ("SYSTem:SENSor:IDN?", "_sensor"),
        ("SENSe:CORRection:WAVelength", "_set_wl"),
        ("SENSe:CORRection:WAVelength?", "_get_wl"),
        ("MEASure[:SCALar][:POWer]?", "_meas"),
        ("READ?", "_meas"),
        ("INITiate[:IMMediate]", "_init"),
        ("FETCh?", "_fetch"),
        ("CONFigure[:SCALar]:POWer", "_noop"),
        ("CONFigure[:SCALar]:POWer?", "_get_conf"),
        ("SENSe:POWer[:DC]:UNIT", "_set_unit"),
        ("SENSe:POWer[:DC]:UNIT?", "_get_unit"),
        ("POWer[:DC]:UNIT", "_set_unit"),
        ("POWer[:DC]:UNIT?", "_get_unit"),
        ("SENSe:POWer[:DC]:RANGe[:UPPer]", "_set_range"),
        ("SENSe:POWer[:DC]:RANGe[:UPPer]?", "_get_range"),
        ("POWer[:DC]:RANGe[:UPPer]", "_set_range"),
        ("POWer[:DC]:RANGe[:UPPer]?", "_get_range"),
        ("SENSe:POWer[:DC]:RANGe:AUTO", "_set_auto"),
        ("SENSe:POWer[:DC]:RANGe:AUTO?", "_get_auto"),
        ("POWer[:DC]:RANGe:AUTO", "_set_auto"),
        ("POWer[:DC]:RANGe:AUTO?", "_get_auto"),
        ("SENSe:AVERage[:COUNt]", "_set_avg"),
        ("SENSe:AVERage[:COUNt]?", "_get_avg"),
    )
    SETTINGS = (
        ("SENSe:CORRection:BEAMdiameter", ("num", 0.0, 1e6), 5.0),
        ("SYSTem:LFRequency", ("num", 50, 60), 50),
        ("SENSe:CORRection:POWer[:PDIode]:RESPonse", ("num", 0.0, 1e3), 1.0),
    )

    def __init__(self, bench, spec):
        self.stale = False
        super().__init__(bench, spec)

    def reset(self) -> None:
        self.wl_nm, self.unit, self.range_W, self.auto, self.count, self.last_W = 1550.0, "W", 0.01, True, 1, 0.0

    def _sensor(self, sfx, a):
        return "S155C,17011234,01-Jan-2024,1,18,289"

    def _set_wl(self, sfx, a):
        v = number(a)
        if not SENSOR_NM[0] <= v <= SENSOR_NM[1]:
            raise ScpiError(-222, "Data out of range")
        self.wl_nm = v

    def _get_wl(self, sfx, a):
        arg = a.strip().upper()
        value = {"MIN": SENSOR_NM[0], "MAX": SENSOR_NM[1]}.get(arg, self.wl_nm)
        return f"{value:.6E}"

    def _init(self, sfx, a):
        self._meas(sfx, a)

    def _fetch(self, sfx, a):
        return self._value()

    def _get_conf(self, sfx, a):
        return "POW"

    def _value(self) -> str:
        if not self.auto and self.last_W > self.range_W * 1.1:
            return "9.91E+37"
        return f"{self.last_W:.6E}"

    def _meas(self, sfx, a):
        if not self.stale:
            n = self.bench.n_average(self.count * 3e-3)
            self.last_W = float(self.bench.meter_powers_W(self.spec.name, n).get("1", 0.0))
        return self._value()

    def _set_unit(self, sfx, a):
        t = a.strip().upper()
        if t not in ("W", "DBM"):
            raise ScpiError(-224, "Illegal parameter value")
        self.unit = t

    def _get_unit(self, sfx, a):
        return self.unit

    def _set_range(self, sfx, a):
        v = number(a)
        if not 0 < v <= 10:
            raise ScpiError(-222, "Data out of range")
        self.range_W, self.auto = v, False

    def _get_range(self, sfx, a):
        return f"{self.range_W:.6E}"

    def _set_auto(self, sfx, a):
        self.auto = boolean(a)

    def _get_auto(self, sfx, a):
        return "1" if self.auto else "0"

    def _set_avg(self, sfx, a):
        v = int(number(a))
        if not 1 <= v <= 100_000:
            raise ScpiError(-222, "Data out of range")
        self.count = v

    def _get_avg(self, sfx, a):
        return str(self.count)
