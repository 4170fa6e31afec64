"""Keysight N7744A/N7745A/N7744C/N7745C multiport optical power meters.

Commands from the *Keysight N77xx Series Programming Guide* (9018-02434), power meter
commands; ``[n]`` is the port (1..4 or 1..8):

* ``:SENSe[n]:POWer:WAVelength`` (m), ``:SENSe[n]:POWer:ATIMe`` (s), ``:SENSe[n]:POWer:UNIT``
  (0 dBm, 1 W), ``:SENSe[n]:POWer:RANGe[:UPPer]`` (dBm, 10 dB steps), ``...:RANGe:AUTO``;
* triggering: ``:TRIGger[n]:INPut IGNore|SMEasure|...`` and ``:INITiate[n]:CONTinuous``. An
  ``:INITiate`` without ``[n]`` addresses port 1 (SCPI default suffix), and ``:FETCh`` returns
  the value of the *previous* trigger, so chil never pairs them: a reading is
  ``:READ:POWer:ALL?`` - it triggers every port, waits for the measurement and returns one
  little-endian float32 block in W, in port order (one round-trip for the whole meter);
  continuous triggering is switched off and the input trigger ignored before any reading;
* logging (``:SENSe[n]:FUNCtion:PARameter:LOGGing <points>,<averaging time>``,
  ``:SENSe[n]:FUNCtion:STATe LOGGing,STARt|STOP``, ``:SENSe[n]:FUNCtion:STATe?``,
  ``:SENSe[n]:FUNCtion:RESult?`` float32 block in W): the guide's note on the LOGGing
  parameters - stop logging on every port before setting them; the ports share averaging time
  and sample count - so :meth:`KeysightN77xx.arm_logging` stops and configures *all* ports,
  then starts logging on the ones in use (application note 5990-3710EN, transient
  measurements with the N7744A/N7745A).

Averaging time is likewise set on every port. Over-range readings are reported by
:func:`~chil.bench.drivers.meter.check_power`.
"""

from __future__ import annotations

import numpy as np
from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.meter import RANGES_DBM
from chil.bench.errors import InstrumentError
from chil.bench.link.adapters import query_block
from chil.bench.link.session import LinkMixin

__all__ = ["KeysightN77xx", "N77xxPort", "N77XX_PORTS"]

#: model -> number of ports.
N77XX_PORTS = {"N7744A": 4, "N7745A": 8, "N7744C": 4, "N7745C": 8}


class N77xxPort(Channel):
    """One detector port ``[n]``."""

    wavelength_nm = Channel.control(
        ":SENS{ch}:POW:WAV?",
        ":SENS{ch}:POW:WAV %.6E",
        """Control the calibration wavelength, nm (1250..1650; m on the wire).""",
        validator=strict_range,
        values=(1250.0, 1650.0),
        set_process=lambda v: v * 1e-9,
        get_process=lambda v: v * 1e9,
    )

    averaging_time_s = Channel.control(
        ":SENS{ch}:POW:ATIM?",
        ":SENS{ch}:POW:ATIM %.6E",
        """Control the averaging time, s (1 us .. 10 s).""",
        validator=strict_range,
        values=(1e-6, 10.0),
    )

    unit = Channel.control(
        ":SENS{ch}:POW:UNIT?",
        ":SENS{ch}:POW:UNIT %d",
        """Control the power unit: 'dBm' or 'W'.""",
        validator=strict_discrete_set,
        values={"dBm": 0, "W": 1},
        map_values=True,
    )

    range_dBm = Channel.control(
        ":SENS{ch}:POW:RANG?",
        ":SENS{ch}:POW:RANG %dDBM",
        """Control the fixed power range, dBm: -30, -20, -10, 0 or +10.""",
        validator=strict_discrete_set,
        values=RANGES_DBM,
    )

    auto_range = Channel.control(
        ":SENS{ch}:POW:RANG:AUTO?",
        ":SENS{ch}:POW:RANG:AUTO %d",
        """Control automatic ranging (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    trigger_input = Channel.control(
        ":TRIG{ch}:INP?",
        ":TRIG{ch}:INP %s",
        """Control the response to an input trigger: 'IGN' ignore, 'SME' one sample, 'CME' whole function.""",
        validator=strict_discrete_set,
        values={"IGN": "IGN", "SME": "SME", "CME": "CME", "MME": "MME"},
        map_values=True,
        cast=str,
        get_process=lambda v: v.strip().upper()[:3],
    )

    continuous = Channel.control(
        ":INIT{ch}:CONT?",
        ":INIT{ch}:CONT %d",
        """Control continuous software triggering (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    function_state = Channel.measurement(
        ":SENS{ch}:FUNC:STAT?",
        """Get the function mode and progress, e.g. 'LOGGING_STABILITY,COMPLETE'.""",
        cast=str,
        get_process_list=lambda v: ",".join(s.strip() for s in v),
    )

    def set_logging(self, points: int, averaging_time_s: float) -> None:
        """``:SENS[n]:FUNC:PAR:LOGG``: ``points`` (1..1 000 000) samples of ``averaging_time_s`` (1 us..10 s)."""
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 1 <= points <= 1_000_000:
            raise ValueError(f"logging points must be an integer in [1, 1000000], got {points!r}; nothing was written")
        strict_range(averaging_time_s, (1e-6, 10.0))
        self.write(f":SENS{{ch}}:FUNC:PAR:LOGG {int(points)},{averaging_time_s:.6E}")

    def start_logging(self) -> None:
        self.write(":SENS{ch}:FUNC:STAT LOGG,STAR")

    def stop_logging(self) -> None:
        self.write(":SENS{ch}:FUNC:STAT LOGG,STOP")

    def logged_W(self) -> np.ndarray:
        """``:SENS[n]:FUNC:RES?``: the logged samples (W), one float32 block."""
        return query_block(self, ":SENS{ch}:FUNC:RES?", "f")


class KeysightN77xx(LinkMixin, SCPIMixin, Instrument):
    """N7744A/N7745A/N7744C/N7745C; ``model`` sets the port count. Channel ids "1".."8"."""

    can_log = True
    max_logging_points = 1_000_000

    def __init__(self, adapter, name: str = "Keysight N77xx", *, model: str = "N7744C", **kwargs):
        if model not in N77XX_PORTS:
            raise ValueError(f"unknown N77xx model {model!r}; choose one of {', '.join(N77XX_PORTS)}")
        super().__init__(adapter, name, **kwargs)
        self.model, self.n_ports = model, N77XX_PORTS[model]
        self.ports = {str(n): self.add_child(N77xxPort, n) for n in range(1, self.n_ports + 1)}

    def port(self, id) -> N77xxPort:
        if str(id) not in self.ports:
            raise ValueError(f"{self.name}: no port {id!r}; the {self.model} has ports 1..{self.n_ports}")
        return self.ports[str(id)]

    def channel(self, id) -> N77xxPort:
        return self.port(id)

    # ------------------------------------------------------------------ readings
    def configure_meter(self, ids, *, range_dBm: int, wavelength_nm: float, averaging_time_s: float) -> None:
        """Every port: logging stopped, input trigger ignored, no continuous triggering, unit W, fixed
        range, wavelength and one shared averaging time."""
        for p in self.ports.values():
            p.stop_logging()
            p.trigger_input = "IGN"
            p.continuous = False
            p.unit = "W"
            p.auto_range = False
            p.range_dBm = int(range_dBm)
            p.wavelength_nm = wavelength_nm
        self.set_averaging_time(ids, averaging_time_s)

    def set_averaging_time(self, ids, seconds: float) -> None:
        """The averaging time of every port (they share it), s."""
        for p in self.ports.values():
            p.averaging_time_s = seconds

    def read_powers_W(self, ids) -> np.ndarray:
        """``:READ:POW:ALL?``: trigger every port, wait, one float32 block (W); the listed ports."""
        values = query_block(self, ":READ:POW:ALL?", "f")
        if len(values) != self.n_ports:
            raise InstrumentError(f"{self.name}: :READ:POW:ALL? returned {len(values)} values, expected {self.n_ports}")
        return values[[int(i) - 1 for i in ids]]

    # ------------------------------------------------------------------ logging (laser sweeps)
    def arm_logging(self, ids, points: int, averaging_time_s: float) -> None:
        """Stop every port, set the shared logging parameters and SME triggering on every port, then start
        logging on ``ids`` and confirm they wait for triggers."""
        for p in self.ports.values():
            p.stop_logging()
        for p in self.ports.values():
            p.set_logging(points, averaging_time_s)
            p.trigger_input = "SME"
        for i in ids:
            self.port(i).start_logging()
        for i in ids:
            state = self.port(i).function_state
            if not state.upper().endswith("PROGRESS"):
                raise InstrumentError(f"{self.name} port {i} did not arm for logging (state {state!r})")

    def logging_done(self, ids) -> bool:
        return all(self.port(i).function_state.upper().endswith("COMPLETE") for i in ids)

    def logged_W(self, ids) -> list:
        return [self.port(i).logged_W() for i in ids]

    def stop_logging(self, ids) -> None:
        """Stop logging on every port and ignore input triggers again."""
        for p in self.ports.values():
            p.stop_logging()
            p.trigger_input = "IGN"
