"""Keysight N7776C tunable laser: pymeasure's driver plus settling, lock check and block reads.

:class:`pymeasure.instruments.keysight.KeysightN7776C` is reused for every command it has
(``wavelength`` 'sour0:wav', ``output_enabled``, ``locked`` ':LOCK', the sweep settings with
their validators - ``sweep_speed`` only in the discrete set 0.5, 1, 50, 80, 200 nm/s,
``sweep_step`` >= 0.1 pm - ``trigger_out``, ``wl_logging``, ``sweep_state``). This subclass
adds what chil needs and pymeasure lacks, from the *Keysight N7776C/N7778C/N7779C Tunable
Laser Family Programming Guide* and the 8164B programming guide whose command set it follows
(slot 0):

* ``settle()``: ``*OPC?`` - returns when the laser has settled at its new wavelength or power
  (used after every wavelength change, including the return to the channel wavelength after a
  sweep);
* ``sweep_cycles`` (``sour0:wav:swe:cycl``) and ``expected_triggers``
  (``sour0:wav:swe:exp?``);
* ``lambda_log_nm()``: ``sour0:read:data? llog`` as a little-endian float64 block (m), through
  PyVISA's block parser (pymeasure's ``get_wl_data`` reaches into the VISA resource and cannot
  be replayed);
* ``max_sweep_triggers`` = 100 001: the 8164 family's limit on triggers (logged points) per
  sweep;
* ``power_dBm``: ``SOUR0:POW:UNIT 0`` then ``SOUR0:POW <value> dBm`` (pymeasure's
  ``output_power_dBm`` re-sends the unit on every read).

Wavelength range (pymeasure's validators): 1480-1620 nm; setting resolution 0.1 pm.
"""

from __future__ import annotations

import warnings

import numpy as np
from pymeasure.instruments import Instrument
from pymeasure.instruments.keysight import KeysightN7776C
from pymeasure.instruments.validators import strict_range

from chil.bench.errors import InstrumentError
from chil.bench.link.adapters import query_block
from chil.bench.link.session import LinkMixin

__all__ = ["N7776C", "SWEEP_SPEEDS_NM_S"]

#: Sweep speeds the N7776C accepts, nm/s (pymeasure's ``sweep_speed`` validator).
SWEEP_SPEEDS_NM_S = (0.5, 1.0, 50.0, 80.0, 200.0)


class N7776C(LinkMixin, KeysightN7776C):
    """Keysight N7776C with ``settle``, ``sweep_cycles``, ``lambda_log_nm`` and chil's tuning limits."""

    #: Wavelength range of the wavelength validators, nm.
    wavelength_range_nm = (1480.0, 1620.0)
    #: Smallest wavelength step, nm.
    wavelength_step_nm = 1e-4
    sweep_speeds_nm_s = SWEEP_SPEEDS_NM_S
    max_sweep_triggers = 100_001

    def __init__(self, adapter, name: str = "Keysight N7776C", **kwargs):
        with warnings.catch_warnings():  # pymeasure marks the N7776C's SCPI support as unknown
            warnings.simplefilter("ignore", FutureWarning)
            super().__init__(adapter, name, **kwargs)

    sweep_cycles = Instrument.control(
        "sour0:wav:swe:cycl?",
        "sour0:wav:swe:cycl %d",
        """Control the number of sweep cycles (1..999).""",
        validator=strict_range,
        values=(1, 999),
        cast=int,
    )

    expected_triggers = Instrument.measurement(
        "sour0:wav:swe:exp?", """Get the number of triggers the configured sweep will generate.""", cast=int
    )

    power_unit = Instrument.control(
        "SOUR0:POW:UNIT?",
        "SOUR0:POW:UNIT %d",
        """Control the power unit: 'dBm' or 'W'.""",
        validator=strict_range,
        values=(0, 1),
        cast=int,
    )

    @property
    def power_dBm(self) -> float:
        """Control the output power, dBm (-20..+13 here; sets the unit to dBm first)."""
        self.power_unit = 0
        return float(self.values("SOUR0:POW?")[0])

    @power_dBm.setter
    def power_dBm(self, value: float) -> None:
        v = strict_range(float(value), (-20.0, 13.0))
        self.power_unit = 0
        self.write(f"SOUR0:POW {v:.3f} dBm")

    def settle(self) -> None:
        """``*OPC?``: wait until the pending wavelength/power change has settled."""
        reply = str(self.complete).strip()
        if reply.lstrip("+") != "1":
            raise InstrumentError(f"{self.name}: *OPC? replied {reply!r}")

    def set_wavelength_settled(self, wavelength_nm: float) -> None:
        """Set the wavelength (validated, nm) and wait until it has settled."""
        self.wavelength = wavelength_nm
        self.settle()

    def configure_sweep(self, *, start_nm: float, stop_nm: float, step_nm: float, speed_nm_s: float) -> int:
        """One continuous sweep with an output trigger and a logged wavelength every step; returns the trigger
        count. Everything is validated before anything is written."""
        lo, hi = self.wavelength_range_nm
        for label, v in (("start_nm", start_nm), ("stop_nm", stop_nm)):
            if not lo <= v <= hi:
                raise ValueError(f"sweep {label} = {v} nm is outside [{lo}, {hi}] nm; nothing was written")
        if not stop_nm > start_nm:
            raise ValueError(f"sweep stop_nm = {stop_nm} must be above start_nm = {start_nm}; nothing was written")
        if speed_nm_s not in self.sweep_speeds_nm_s:
            raise ValueError(
                f"sweep speed {speed_nm_s} nm/s is not one the laser accepts "
                f"({', '.join(f'{s:g}' for s in self.sweep_speeds_nm_s)} nm/s); nothing was written"
            )
        if not step_nm >= self.wavelength_step_nm:
            raise ValueError(f"sweep step {step_nm} nm is below {self.wavelength_step_nm} nm; nothing was written")
        points = int(round((stop_nm - start_nm) / step_nm)) + 1
        if points > self.max_sweep_triggers:
            raise ValueError(
                f"a sweep of {points} triggers exceeds the laser's {self.max_sweep_triggers}; "
                "use a coarser step or a shorter range; nothing was written"
            )
        self.sweep_mode = "CONT"
        self.sweep_wl_start = start_nm
        self.sweep_wl_stop = stop_nm
        self.sweep_step = step_nm
        self.sweep_speed = speed_nm_s
        self.sweep_cycles = 1
        self.wl_logging = True
        self.trigger_out = "STF"
        return points

    def start_stepping(self, *, start_nm: float, stop_nm: float, step_nm: float) -> int:
        """A manual sweep (``sour0:wav:swe:mode MAN``) from ``start_nm``: the laser sits at each step until
        ``next_step()``; returns the number of points. Validated before anything is written."""
        lo, hi = self.wavelength_range_nm
        if not (lo <= start_nm < stop_nm <= hi) or not step_nm >= self.wavelength_step_nm:
            raise ValueError(
                f"stepped sweep {start_nm}..{stop_nm} nm by {step_nm} nm is outside [{lo}, {hi}] nm or "
                f"below the {self.wavelength_step_nm} nm step; nothing was written"
            )
        self.sweep_mode = "MAN"
        self.sweep_wl_start = start_nm
        self.sweep_wl_stop = stop_nm
        self.sweep_step = step_nm
        self.wl_logging = False
        self.trigger_out = "DIS"
        self.check_sweep()
        self.sweep_state = 1
        self.settle()
        return int(round((stop_nm - start_nm) / step_nm)) + 1

    def step_settled(self) -> None:
        """``sour0:wav:swe:step:next`` (pymeasure's ``next_step``) and wait until settled."""
        self.next_step()
        self.settle()

    def stop_sweep(self) -> None:
        """``sour0:wav:swe 0``."""
        self.sweep_state = 0

    def check_sweep(self) -> None:
        """``sour0:wav:swe:chec?``: raise unless the laser accepts the sweep parameters ('0,OK')."""
        reply = self.values("sour0:wav:swe:chec?", cast=str)
        if str(reply[0]).strip().lstrip("+") != "0":
            raise InstrumentError(f"{self.name}: sweep parameters rejected: {','.join(map(str, reply))}")

    def lambda_log_nm(self) -> np.ndarray:
        """Wavelengths logged at each trigger of the last sweep, nm."""
        return query_block(self, "sour0:read:data? llog", "d") * 1e9

    def check_unlocked(self) -> None:
        """Raise InstrumentError if the laser is locked (``:LOCK?`` 1): it would refuse to switch on."""
        if self.locked:
            raise InstrumentError(
                f"{self.name} is locked (:LOCK? = 1): unlock it with its PIN (':LOCK 0,<pin>') before connecting"
            )
