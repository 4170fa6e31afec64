"""Power-meter modules in a Keysight 8163A/B, 8164A/B or 8166A/B Lightwave mainframe.

Commands from the *Keysight 8163A/B, 8164A/B, 8166A/B Lightwave Multimeter, Lightwave
Measurement System and Lightwave Multichannel System Programming Guide* (9018-01647), power
meter commands, addressed by slot ``[n]`` and channel ``[m]`` (``:CHANnel[m]``; 2 on the
second head of a dual module such as the 81635A):

* ``:SENSe[n]:CHANnel[m]:POWer:WAVelength`` (m), ``...:POWer:ATIMe`` (s), ``...:POWer:UNIT``
  (0 dBm, 1 W), ``...:POWer:RANGe`` (dBm), ``...:POWer:RANGe:AUTO``;
* ``:TRIGger[n]:CHANnel[m]:INPut IGNore|SMEasure``, ``:INITiate[n]:CHANnel[m]:CONTinuous``; a
  reading is ``:READ[n]:CHANnel[m]:POWer?`` (triggers that channel, waits, returns the value in
  the unit set - W here); the mainframe has no all-slot read;
* logging as on the N77xx (``:SENSe[n]:CHANnel[m]:FUNCtion:PARameter:LOGGing``, ``...:STATe``,
  ``...:RESult?``, float32 block in W - LabExT notes that older modules always log in W);
* ``:TRIGger:CONFiguration DEFault``: the mainframe's trigger input connector reaches the modules
  (the laser's trigger output is cabled to it).

Channel ids: ``"<slot>.<channel>"``, e.g. ``"1.1"``, ``"1.2"``; ``slots`` maps each slot with a
power-meter module to its model (channel count from :data:`PM_MODULES`).
"""

from __future__ import annotations

import numpy as np
from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.adapters import query_block
from chil.bench.drivers.meter import RANGES_DBM
from chil.bench.errors import InstrumentError

__all__ = ["Keysight816x", "Sensor816x", "PM_MODULES"]

#: power-meter module -> heads (channels per slot).
PM_MODULES = {"81635A": 2, "81634B": 1, "81636B": 1, "81630B": 1, "81633B": 1, "81632B": 1, "81618A": 1, "81619A": 2}


class Sensor816x(Channel):
    """One power-meter head: slot ``n``, channel ``m``."""

    def __init__(self, parent, id, **kwargs):
        self.slot, self.head = (int(v) for v in str(id).split("."))
        super().__init__(parent, id, **kwargs)

    def insert_id(self, command: str) -> str:
        return command.format_map({"n": self.slot, "m": self.head})

    wavelength_nm = Channel.control(
        ":SENS{n}:CHAN{m}:POW:WAV?",
        ":SENS{n}:CHAN{m}:POW:WAV %.6E",
        """Control the calibration wavelength, nm (m on the wire).""",
        validator=strict_range,
        values=(800.0, 1700.0),
        set_process=lambda v: v * 1e-9,
        get_process=lambda v: v * 1e9,
    )

    averaging_time_s = Channel.control(
        ":SENS{n}:CHAN{m}:POW:ATIM?",
        ":SENS{n}:CHAN{m}:POW:ATIM %.6E",
        """Control the averaging time, s.""",
        validator=strict_range,
        values=(1e-4, 10.0),
    )

    unit = Channel.control(
        ":SENS{n}:CHAN{m}:POW:UNIT?",
        ":SENS{n}:CHAN{m}:POW:UNIT %d",
        """Control the unit: 'dBm' or 'W'.""",
        validator=strict_discrete_set,
        values={"dBm": 0, "W": 1},
        map_values=True,
    )

    range_dBm = Channel.control(
        ":SENS{n}:CHAN{m}:POW:RANG?",
        ":SENS{n}:CHAN{m}:POW:RANG %dDBM",
        """Control the fixed range, dBm.""",
        validator=strict_discrete_set,
        values=RANGES_DBM,
    )

    auto_range = Channel.control(
        ":SENS{n}:CHAN{m}:POW:RANG:AUTO?",
        ":SENS{n}:CHAN{m}:POW:RANG:AUTO %d",
        """Control auto ranging (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    trigger_input = Channel.control(
        ":TRIG{n}:CHAN{m}:INP?",
        ":TRIG{n}:CHAN{m}:INP %s",
        """Control the input-trigger response: 'IGN' or 'SME'.""",
        validator=strict_discrete_set,
        values={"IGN": "IGN", "SME": "SME", "CME": "CME"},
        map_values=True,
        cast=str,
        get_process=lambda v: v.strip().upper()[:3],
    )

    continuous = Channel.control(
        ":INIT{n}:CHAN{m}:CONT?",
        ":INIT{n}:CHAN{m}:CONT %d",
        """Control continuous triggering (bool).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    power_W = Channel.measurement(":READ{n}:CHAN{m}:POW?", """Measure the power now (triggered by the query), W.""")

    function_state = Channel.measurement(
        ":SENS{n}:CHAN{m}:FUNC:STAT?",
        """Get the function mode and progress.""",
        cast=str,
        get_process_list=lambda v: ",".join(s.strip() for s in v),
    )

    def set_logging(self, points: int, averaging_time_s: float) -> None:
        """``...:FUNCtion:PARameter:LOGGing`` ``points`` samples of ``averaging_time_s``."""
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 1 <= points <= 100_001:
            raise ValueError(f"logging points must be an integer in [1, 100001], got {points!r}; nothing was written")
        strict_range(averaging_time_s, (1e-4, 10.0))
        self.write(f":SENS{{n}}:CHAN{{m}}:FUNC:PAR:LOGG {int(points)},{averaging_time_s:.6E}")

    def start_logging(self) -> None:
        self.write(":SENS{n}:CHAN{m}:FUNC:STAT LOGG,STAR")

    def stop_logging(self) -> None:
        self.write(":SENS{n}:CHAN{m}:FUNC:STAT LOGG,STOP")

    def logged_W(self) -> np.ndarray:
        return query_block(self, ":SENS{n}:CHAN{m}:FUNC:RES?", "f")


class Keysight816x(SCPIMixin, Instrument):
    """8163/8164/8166 mainframe; ``slots`` = {slot: module model} of its power-meter modules."""

    can_log = True
    max_logging_points = 100_001

    def __init__(self, adapter, name: str = "Keysight 816x", *, slots=None, **kwargs):
        slots = {1: "81635A"} if slots is None else {int(k): str(v) for k, v in dict(slots).items()}
        for s, model in slots.items():
            if model not in PM_MODULES or not 0 <= s <= 17:
                raise ValueError(f"slot {s}: unknown power-meter module {model!r} (known: {', '.join(PM_MODULES)})")
        super().__init__(adapter, name, **kwargs)
        self.slots = slots
        self.sensors = {}
        for s, model in sorted(slots.items()):
            for m in range(1, PM_MODULES[model] + 1):
                self.sensors[f"{s}.{m}"] = self.add_child(Sensor816x, f"{s}.{m}")

    def sensor(self, id) -> Sensor816x:
        if str(id) not in self.sensors:
            raise ValueError(f"{self.name}: no power-meter channel {id!r}; channels are {', '.join(self.sensors)}")
        return self.sensors[str(id)]

    def channel(self, id) -> Sensor816x:
        return self.sensor(id)

    def configure_meter(self, ids, *, range_dBm: int, wavelength_nm: float, averaging_time_s: float) -> None:
        """Listed heads: logging stopped, input trigger ignored, no continuous triggering, W, fixed range."""
        self.write(":TRIG:CONF DEF")
        for i in ids:
            s = self.sensor(i)
            s.stop_logging()
            s.trigger_input = "IGN"
            s.continuous = False
            s.unit = "W"
            s.auto_range = False
            s.range_dBm = int(range_dBm)
            s.wavelength_nm = wavelength_nm
        self.set_averaging_time(ids, averaging_time_s)

    def set_averaging_time(self, ids, seconds: float) -> None:
        for i in ids:
            self.sensor(i).averaging_time_s = seconds

    def read_powers_W(self, ids) -> np.ndarray:
        """``:READ[n]:CHAN[m]:POW?`` per listed head (one round-trip each), W."""
        return np.array([self.sensor(i).power_W for i in ids], dtype=float)

    def arm_logging(self, ids, points: int, averaging_time_s: float) -> None:
        """Stop, configure and SME-trigger every listed head, then start them and confirm they wait."""
        heads = [self.sensor(i) for i in ids]
        for s in heads:
            s.stop_logging()
        for s in heads:
            s.set_logging(points, averaging_time_s)
            s.trigger_input = "SME"
        for s in heads:
            s.start_logging()
        for i, s in zip(ids, heads, strict=True):
            state = s.function_state
            if not state.upper().endswith("PROGRESS"):
                raise InstrumentError(f"{self.name} channel {i} did not arm for logging (state {state!r})")

    def logging_done(self, ids) -> bool:
        return all(self.sensor(i).function_state.upper().endswith("COMPLETE") for i in ids)

    def logged_W(self, ids) -> list:
        return [self.sensor(i).logged_W() for i in ids]

    def stop_logging(self, ids) -> None:
        for i in ids:
            s = self.sensor(i)
            s.stop_logging()
            s.trigger_input = "IGN"
