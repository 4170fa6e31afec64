"""Power-meter modules in a Keysight 8163A/B, 8164A/B or 8166A/B Lightwave mainframe.

Commands from the *Keysight 8163A/B, 8164A/B & 8166A/B Mainframes Programming Guide*, chapter 4
(measurement operations and settings), addressed by slot ``[n]`` and channel ``[m]``
(``:CHANnel[m]``, 2 on the second head of a dual module such as the 81635A):

* ``:SENSe[n]:CHANnel[m]:POWer:WAVelength`` (m), ``...:POWer:UNIT`` (0 dBm, 1 W),
  ``...:POWer:RANGe`` (dBm; "dual sensors: master and slave channels are independent");
* **master only** - the User's Guide, "Dual Power Meters - Master and Slave Channels", Table 2
  ("parameters that can only be set using the master channel": averaging time, range mode, input
  trigger mode, output trigger mode, data points), and the Programming Guide's "dual sensors: can
  only be sent to master channel, slave channel is also affected" for ``:POWer:ATIMe``,
  ``:POWer:RANGe:AUTO``, ``:TRIGger[n]:CHANnel[m]:INPut``, ``:INITiate[n]:CHANnel[m]:CONTinuous``,
  ``:FUNCtion:PARameter:LOGGing`` and ``:FUNCtion:STATe``: chil sends them to channel 1 of each slot only
  (:meth:`Sensor816x.write` refuses them on a slave head before anything is sent);
* readings: ``:READ[n]:POWer:ALL?`` "reads all available power meter channels … provides its own
  software triggering … master channels receive a read command, slave channels a fetch command";
  4-byte Intel floats in W, in slot and channel order - one round trip per mainframe, matched to the
  heads by ``:READ[n]:POWer:ALL:CONFig?`` (slot, channel pairs as 2-byte integers; also the check at
  connect that every head of the bench file's ``slots`` is there). A single head reads with
  ``:READ[n]:CHAN1:POW?`` on a master and ``:FETCh[n]:CHAN2:POW?`` on a slave;
* logging (``...:FUNCtion:PARameter:LOGGing``, ``...:STATe``, ``...:RESult?`` float32 block in W);
  ``:TRIGger:CONFiguration DEFault``: the mainframe's trigger input connector reaches the modules.

Channel ids: ``"<slot>.<channel>"``, e.g. ``"1.1"``, ``"1.2"``; ``slots`` maps each slot with a
power-meter module to its model (channel count from :data:`PM_MODULES`).
"""

from __future__ import annotations

import re

import numpy as np
from pymeasure.instruments import Channel, Instrument, SCPIMixin
from pymeasure.instruments.validators import strict_discrete_set, strict_range

from chil.bench.drivers.meter import RANGES_DBM
from chil.bench.errors import InstrumentError
from chil.bench.link.adapters import query_block
from chil.bench.link.session import LinkMixin

__all__ = ["Keysight816x", "Sensor816x", "PM_MODULES", "MASTER_ONLY"]

#: power-meter module -> heads (channels per slot).
PM_MODULES = {"81635A": 2, "81634B": 1, "81636B": 1, "81630B": 1, "81633B": 1, "81632B": 1, "81618A": 1, "81619A": 2}

#: Commands a slave head refuses (Programming Guide, "dual sensors: can only be sent to master channel").
MASTER_ONLY = re.compile(
    r"^:(SENS\d+:CHAN\d+:(POW:ATIM|POW:RANG:AUTO|FUNC:PAR:LOGG|FUNC:STAT )|TRIG\d+:CHAN\d+:INP|INIT\d+:CHAN\d+:CONT|"
    r"READ\d+:CHAN\d+:POW\?)",
    re.IGNORECASE,
)


class Sensor816x(Channel):
    """One power-meter head: slot ``n``, channel ``m`` (``m`` = 2: the slave head of a dual module)."""

    def __init__(self, parent, id, *, slave: bool = False, **kwargs):
        self.slot, self.head = (int(v) for v in str(id).split("."))
        self.slave = slave
        super().__init__(parent, id, **kwargs)

    def insert_id(self, command: str) -> str:
        return command.format_map({"n": self.slot, "m": self.head})

    def write(self, command: str, **kwargs) -> None:
        """Send ``command``; a master-only setting on a slave head raises ValueError before anything is sent."""
        text = self.insert_id(command)
        if self.slave and MASTER_ONLY.match(text):
            raise ValueError(
                f"{self.parent.name} {self.id} is the slave head of its module: {text!r} can only be sent to the "
                "master channel (8163A/B, 8164A/B & 8166A/B Programming Guide, 'dual sensors'); nothing was written"
            )
        self.parent.write(text, **kwargs)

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
        """Control the averaging time, s (master head only; the slave follows).""",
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
        """Control the fixed range, dBm (each head its own).""",
        validator=strict_discrete_set,
        values=RANGES_DBM,
    )

    auto_range = Channel.control(
        ":SENS{n}:CHAN{m}:POW:RANG:AUTO?",
        ":SENS{n}:CHAN{m}:POW:RANG:AUTO %d",
        """Control auto ranging (bool; master head only, the slave follows).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    trigger_input = Channel.control(
        ":TRIG{n}:CHAN{m}:INP?",
        ":TRIG{n}:CHAN{m}:INP %s",
        """Control the input-trigger response: 'IGN', 'SME' or 'CME' (master head only).""",
        validator=strict_discrete_set,
        values={"IGN": "IGN", "SME": "SME", "CME": "CME"},
        map_values=True,
        cast=str,
        get_process=lambda v: v.strip().upper()[:3],
    )

    continuous = Channel.control(
        ":INIT{n}:CHAN{m}:CONT?",
        ":INIT{n}:CHAN{m}:CONT %d",
        """Control continuous triggering (bool; master head only).""",
        validator=strict_discrete_set,
        values={True: 1, False: 0},
        map_values=True,
    )

    function_state = Channel.measurement(
        ":SENS{n}:CHAN{m}:FUNC:STAT?",
        """Get the function mode and progress.""",
        cast=str,
        get_process_list=lambda v: ",".join(s.strip() for s in v),
    )

    @property
    def power_W(self) -> float:
        """One reading, W: ``:READ[n]:CHAN1:POW?`` on a master (triggers it and its slave); a slave head
        returns the value of its master's last trigger (``:FETCh[n]:CHAN2:POW?``)."""
        verb = "FETC" if self.slave else "READ"
        return float(self.values(f":{verb}{{n}}:CHAN{{m}}:POW?")[0])

    def set_logging(self, points: int, averaging_time_s: float) -> None:
        """``...:FUNCtion:PARameter:LOGGing`` ``points`` samples of ``averaging_time_s`` (master head only)."""
        if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or not 1 <= points <= 100_001:
            raise ValueError(f"logging points must be an integer in [1, 100001], got {points!r}; nothing was written")
        strict_range(averaging_time_s, (1e-4, 10.0))
        self.write(f":SENS{{n}}:CHAN{{m}}:FUNC:PAR:LOGG {int(points)},{averaging_time_s:.6E}")

    def start_logging(self) -> None:
        """Start logging (master head only; the slave logs with it)."""
        self.write(":SENS{n}:CHAN{m}:FUNC:STAT LOGG,STAR")

    def stop_logging(self) -> None:
        """Stop logging (master head only)."""
        self.write(":SENS{n}:CHAN{m}:FUNC:STAT LOGG,STOP")

    def logged_W(self) -> np.ndarray:
        """The logged samples of this head, W (float32 block)."""
        return query_block(self, ":SENS{n}:CHAN{m}:FUNC:RES?", "f")


class Keysight816x(LinkMixin, SCPIMixin, Instrument):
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
        self._order: list[str] | None = None
        for s, model in sorted(slots.items()):
            for m in range(1, PM_MODULES[model] + 1):
                self.sensors[f"{s}.{m}"] = self.add_child(Sensor816x, f"{s}.{m}", slave=m > 1)

    def sensor(self, id) -> Sensor816x:
        """The head ``"slot.channel"`` (ValueError naming the heads for an unknown id)."""
        if str(id) not in self.sensors:
            raise ValueError(f"{self.name}: no power-meter channel {id!r}; channels are {', '.join(self.sensors)}")
        return self.sensors[str(id)]

    def channel(self, id) -> Sensor816x:
        """Alias of :meth:`sensor`."""
        return self.sensor(id)

    def masters(self, ids) -> list[Sensor816x]:
        """The master head (channel 1) of every slot the listed heads sit in."""
        return [self.sensor(f"{s}.1") for s in sorted({self.sensor(i).slot for i in ids})]

    def heads_order(self) -> list[str]:
        """``:READ1:POW:ALL:CONF?``: every power-meter head of the mainframe as "slot.channel", in reading order."""
        pairs = query_block(self, ":READ1:POW:ALL:CONF?", "H").astype(int)
        if len(pairs) % 2:
            raise InstrumentError(f"{self.link_where()}: :READ:POW:ALL:CONF? returned an odd number of values")
        return [f"{pairs[k]}.{pairs[k + 1]}" for k in range(0, len(pairs), 2)]

    def configure_meter(self, ids, *, range_dBm: int, wavelength_nm: float, averaging_time_s: float) -> None:
        """Master heads: logging stopped, input trigger ignored, no continuous triggering, fixed range mode;
        listed heads: W, range, wavelength. Checks that the mainframe has every head of ``slots``."""
        order = self.heads_order()
        missing = [h for h in self.sensors if h not in order]
        if missing:
            raise InstrumentError(
                f"{self.link_where()}: no power-meter head {', '.join(missing)} in the mainframe (it reports "
                f"{', '.join(order) or 'none'}): fix [instruments.{self.name}] slots"
            )
        self._order = order
        self.write(":TRIG:CONF DEF")
        for s in self.masters(ids):
            s.stop_logging()
            s.trigger_input = "IGN"
            s.continuous = False
            s.auto_range = False
        for i in ids:
            s = self.sensor(i)
            s.unit = "W"
            s.range_dBm = int(range_dBm)
            s.wavelength_nm = wavelength_nm
        self.set_averaging_time(ids, averaging_time_s)

    def set_averaging_time(self, ids, seconds: float) -> None:
        """The averaging time of every listed head's module (set on its master), s."""
        for s in self.masters(ids):
            s.averaging_time_s = seconds

    def read_powers_W(self, ids) -> np.ndarray:
        """``:READ1:POW:ALL?``: every head of the mainframe in one round trip (W); the listed heads."""
        if self._order is None:
            self._order = self.heads_order()
        values = query_block(self, ":READ1:POW:ALL?", "f")
        if len(values) != len(self._order):
            raise InstrumentError(
                f"{self.link_where()}: :READ:POW:ALL? returned {len(values)} values for {len(self._order)} heads"
            )
        return np.array([values[self._order.index(str(i))] for i in ids], dtype=float)

    def arm_logging(self, ids, points: int, averaging_time_s: float) -> None:
        """Stop, configure and SME-trigger every master head, then start them and confirm they wait."""
        heads = self.masters(ids)
        for s in heads:
            s.stop_logging()
        for s in heads:
            s.set_logging(points, averaging_time_s)
            s.trigger_input = "SME"
        for s in heads:
            s.start_logging()
        for s in heads:
            state = s.function_state
            if not state.upper().endswith("PROGRESS"):
                raise InstrumentError(f"{self.name} channel {s.id} did not arm for logging (state {state!r})")

    def logging_done(self, ids) -> bool:
        """True once every master head reports its logging complete."""
        return all(s.function_state.upper().endswith("COMPLETE") for s in self.masters(ids))

    def logged_W(self, ids) -> list:
        """The logged samples of every listed head (W)."""
        return [self.sensor(i).logged_W() for i in ids]

    def stop_logging(self, ids) -> None:
        """Stop logging on every master head and ignore input triggers again."""
        for s in self.masters(ids):
            s.stop_logging()
            s.trigger_input = "IGN"
