"""Thorlabs PM100 power meters (PM100USB, PM100D, PM100A): pymeasure's driver plus what chil needs.

:class:`pymeasure.instruments.thorlabs.ThorlabsPM100USB` is reused: its ``__init__`` reads the
sensor (``SYST:SENSOR:IDN?``) and its ``power`` is ``MEAS:POW?`` (W). This subclass adds, from
the *PM100D/PM100USB SCPI command reference* (Thorlabs PM100 operation manuals):
``SENS:POW:UNIT W|DBM``, ``SENS:POW:RANG:AUTO``, ``SENS:POW:RANG[:UPP]`` (W),
``SENS:AVER[:COUN]`` (samples averaged, about 3 ms each) and a *strict* wavelength setter
(pymeasure's truncates a wavelength outside the sensor's range silently; this one refuses it
before anything is written). One channel, id "1"; no triggered logging (``can_log = False``):
spectra on a PM100 bench are stepped (laser step, settle, read).
"""

from __future__ import annotations

import warnings

import numpy as np
from pymeasure.instruments import Instrument
from pymeasure.instruments.thorlabs import ThorlabsPM100USB
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.link.session import LinkMixin

__all__ = ["ThorlabsPM100", "PM100_SAMPLE_S"]

#: Duration of one averaged sample, s (operation manual: "1 sample takes approx. 3 ms").
PM100_SAMPLE_S = 3e-3


class ThorlabsPM100(LinkMixin, ThorlabsPM100USB):
    """One PM100 head; ``read_powers_W(["1"])`` is one ``MEAS:POW?``."""

    can_log = False

    def __init__(self, adapter, name: str = "Thorlabs PM100", **kwargs):
        with warnings.catch_warnings():  # pymeasure marks the PM100's SCPI support as unknown
            warnings.simplefilter("ignore", FutureWarning)
            super().__init__(adapter, name, **kwargs)

    unit = Instrument.control(
        "SENS:POW:UNIT?",
        "SENS:POW:UNIT %s",
        """Control the power unit: 'W' or 'dBm'.""",
        validator=strict_discrete_set,
        values={"W": "W", "dBm": "DBM"},
        map_values=True,
        cast=str,
    )

    auto_range = Instrument.control(
        "SENS:POW:RANG:AUTO?",
        "SENS:POW:RANG:AUTO %d",
        """Control automatic ranging (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    range_W = Instrument.control(
        "SENS:POW:RANG?",
        "SENS:POW:RANG %.6E",
        """Control the upper limit of the power range, W.""",
        validator=strict_range,
        values=(1e-9, 10.0),
    )

    averaging_count = Instrument.control(
        "SENS:AVER?",
        "SENS:AVER %d",
        """Control the number of samples averaged per reading (about 3 ms each).""",
        validator=strict_range,
        values=(1, 100_000),
        cast=int,
    )

    @property
    def wavelength_nm(self) -> float:
        """Control the correction wavelength, nm; refused (nothing written) outside the sensor's range."""
        return self.wavelength

    @wavelength_nm.setter
    def wavelength_nm(self, value: float) -> None:
        if not hasattr(self, "_wavelength_min"):
            self._wavelength_min, self._wavelength_max = self.wavelength_min, self.wavelength_max
        v = strict_range(float(value), (self._wavelength_min, self._wavelength_max))
        self.write(f"SENS:CORR:WAV {v:g}")

    def channel(self, id):
        if str(id) != "1":
            raise ValueError(f"{self.name}: a PM100 has one channel, '1'; got {id!r}")
        return self

    def configure_meter(self, ids, *, range_dBm: int, wavelength_nm: float, averaging_time_s: float) -> None:
        """W, fixed range (its upper limit), wavelength, averaging."""
        self.channel(ids[0])
        self.unit = "W"
        self.auto_range = False
        self.range_W = 10 ** (range_dBm / 10) * 1e-3
        self.wavelength_nm = wavelength_nm
        self.set_averaging_time(ids, averaging_time_s)

    def set_averaging_time(self, ids, seconds: float) -> None:
        self.averaging_count = max(1, int(round(seconds / PM100_SAMPLE_S)))

    def read_powers_W(self, ids) -> np.ndarray:
        """``MEAS:POW?`` (pymeasure's ``power``): one fresh reading, W."""
        self.channel(ids[0])
        return np.array([self.power], dtype=float)
