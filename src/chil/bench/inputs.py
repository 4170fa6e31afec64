"""The input columns: one laser and one VOA channel each - input powers x and channel wavelengths.

* ``configure()`` (at connect): every laser unlocked (``:LOCK?``), at its power and wavelength,
  settled (``*OPC?``), on; every VOA channel shut, calibrated at its laser's wavelength;
* ``set_x(x)``: x_j = 0 shuts column j's VOA, otherwise its attenuation is -10 log10 x_j dB (on
  top of the equalisation of stronger lasers to the weakest); unchanged channels are not
  re-sent; then ``*OPC?`` on every VOA touched, so a reading never sees a VOA still moving;
* ``tune(wavelengths)``: each laser to its new wavelength and settled, its VOA recalibrated.
"""

from __future__ import annotations

import math

import numpy as np

from chil.bench.drivers.source import raise_errors

__all__ = ["Inputs"]


class Inputs:
    """Lasers and VOAs of ``config`` on the connected ``instruments``."""

    def __init__(self, config, instruments: dict, *, events: list):
        self.config, self.instruments, self.events = config, instruments, events
        self.wavelengths_nm = config.wavelengths_nm.copy()
        self._state: dict = {}

    def laser(self, j: int):
        return self.instruments[self.config.inputs[j].laser]

    def voa(self, j: int):
        inp = self.config.inputs[j]
        return self.instruments[inp.voa].channel(inp.voa_channel)

    def configure(self) -> None:
        for j, inp in enumerate(self.config.inputs):
            laser = self.laser(j)
            laser.check_unlocked()
            laser.power_dBm = inp.power_dBm
            laser.set_wavelength_settled(inp.wavelength_nm)
            laser.output_enabled = True
            voa = self.voa(j)
            voa.shutter_open = False
            voa.wavelength_nm = inp.wavelength_nm
            self._state[j] = (False, None)
        self._settle_and_check({i.voa for i in self.config.inputs} | {i.laser for i in self.config.inputs})

    def _settle_and_check(self, names) -> None:
        for name in sorted(names):
            inst = self.instruments[name]
            inst.settle()
            raise_errors(inst)

    def attenuation_dB(self, j: int, xj: float) -> float:
        """VOA attenuation for relative power ``xj`` of column j (dB); ValueError beyond the VOA's range."""
        inp = self.config.inputs[j]
        att = round(-10 * math.log10(xj) + (inp.power_dBm - self.config.reference_power_dBm), 3)
        top = self.instruments[inp.voa].max_attenuation_dB
        if att > top:
            raise ValueError(
                f"x[{j}] = {xj:.3g} needs {att:.1f} dB of attenuation; VOA {inp.voa} reaches {top:g} dB; "
                "use 0 (shutter) or a larger value"
            )
        return att

    def set_x(self, x) -> None:
        """Relative input powers x (cols,) in [0, 1]; waits until every changed VOA has settled."""
        want = {
            j: (False, self._state[j][1]) if x[j] == 0 else (True, self.attenuation_dB(j, x[j]))
            for j in range(self.config.cols)
        }
        touched = set()
        for j, (open_, att) in want.items():
            have = self._state[j]
            if (open_, att) == have:
                continue
            ch = self.voa(j)
            if open_ and att != have[1]:
                ch.attenuation_dB = att
            if open_ != have[0]:
                ch.shutter_open = open_
            self._state[j] = (open_, att)
            touched.add(self.config.inputs[j].voa)
        self._settle_and_check(touched)

    def tune(self, wavelengths_nm) -> None:
        """Every laser to ``wavelengths_nm`` (validated), settled; VOAs recalibrated there."""
        touched = set()
        for j, wl in enumerate(wavelengths_nm):
            if wl == self.wavelengths_nm[j]:
                continue
            self.laser(j).set_wavelength_settled(float(wl))
            self.voa(j).wavelength_nm = float(wl)
            touched |= {self.config.inputs[j].laser, self.config.inputs[j].voa}
        self.wavelengths_nm = np.asarray(wavelengths_nm, dtype=float).copy()
        self._settle_and_check(touched)

    def return_to_channel(self, j: int) -> None:
        """Laser j back at its channel wavelength after a sweep, settled."""
        self.laser(j).set_wavelength_settled(float(self.wavelengths_nm[j]))

    def shut_all(self, *, voa: str | None = None) -> None:
        """Every VOA channel of an input shut (of the VOA ``voa`` when given)."""
        for j, inp in enumerate(self.config.inputs):
            if voa is None or inp.voa == voa:
                self.voa(j).shutter_open = False
                self._state[j] = (False, self._state.get(j, (False, None))[1])

    def lasers_off(self, *, laser: str | None = None) -> None:
        """Every input's laser off (only ``laser`` when given)."""
        for j, inp in enumerate(self.config.inputs):
            if laser is None or inp.laser == laser:
                self.laser(j).output_enabled = False
