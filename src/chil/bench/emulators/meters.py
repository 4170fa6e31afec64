"""Emulated power meters: Keysight N77xx multiport meters and 816x mainframe modules (SCPI).

Behaviour modelled after the programming guides (see ``chil.bench.drivers``), including what
makes a careless driver fail:

* after ``*RST`` every channel triggers continuously (``:INIT:CONT`` ON); while it does, an
  ``:INITiate`` or ``:READ`` of it is ignored with ``-213,"Init ignored"`` and the reading is
  the old one;
* ``:INITiate[n]`` triggers channel n only - ``n`` defaults to 1 - and ``:FETCh`` returns the
  value of the last trigger, so ``:INIT`` + ``:FETC:POW:ALL?`` reads stale values on ports 2..N;
* ``:READ[n]:POWer:ALL?`` (N77xx) triggers every port and returns one float32 block (W);
* N77xx logging parameters are shared by all ports: setting them while any port is logging is a
  settings conflict (``-221``); a port logs one sample per input trigger (``SME``), and a trigger
  that arrives while a sample is still being averaged is lost;
* 816x dual sensors (81635A, 81619A): channel 1 is the master and channel 2 the slave; the
  master-only settings (averaging time, range mode, input and output trigger, continuous
  triggering, logging parameters and state: Programming Guide, "dual sensors: can only be sent to
  master channel") and ``:READ`` are refused on the slave with ``-221`` and, set on the master, apply
  to both heads; the slave reads with ``:FETCh`` after its master's trigger; ``:READ[n]:POWer:ALL?``
  reads every head of the mainframe (float32 W in slot, channel order) and
  ``:READ[n]:POWer:ALL:CONFig?`` lists them (uint16 slot, channel pairs);
* ``:TRIGger[n]:OUTPut DISabled|AVGover|MEASure`` (the output trigger), accepted and reported;
* fault modes (virtual bench): ``stale`` - readings are never refreshed.
"""

from __future__ import annotations

import abc

import numpy as np
from pyvisa.util import to_ieee_block

from chil.bench.emulators.scpi import ScpiEmulator, ScpiError, boolean, number

__all__ = ["N77xxEmulator", "Mainframe816xEmulator", "MeterChannel"]


class MeterChannel:
    """State of one detector channel."""

    def __init__(self):
        self.wl_m, self.atime, self.unit, self.range_dBm, self.auto = 1550e-9, 1e-4, 0, 10.0, True
        self.trig, self.cont, self.func, self.results, self.last_W = "IGN", True, "NONE", [], 0.0
        self.trig_out = "DIS"
        self.log_points, self.log_atime, self.busy_until = 100, 1e-4, -np.inf


class _MeterBase(ScpiEmulator, abc.ABC):
    """Shared per-channel commands; subclasses map header suffixes to channel ids with ``_id``."""

    shared_logging = False
    PREFIX = "#[:CHANnel#]"

    def __init__(self, bench, spec, ids):
        self.ids = tuple(ids)
        self.stale = False
        p = self.PREFIX
        self.COMMANDS = (
            (f"SENSe{p}:POWer:WAVelength", "_set_wl"),
            (f"SENSe{p}:POWer:WAVelength?", "_get_wl"),
            (f"SENSe{p}:POWer:ATIMe", "_set_atime"),
            (f"SENSe{p}:POWer:ATIMe?", "_get_atime"),
            (f"SENSe{p}:POWer:UNIT", "_set_unit"),
            (f"SENSe{p}:POWer:UNIT?", "_get_unit"),
            (f"SENSe{p}:POWer:RANGe[:UPPer]", "_set_range"),
            (f"SENSe{p}:POWer:RANGe[:UPPer]?", "_get_range"),
            (f"SENSe{p}:POWer:RANGe:AUTO", "_set_auto"),
            (f"SENSe{p}:POWer:RANGe:AUTO?", "_get_auto"),
            (f"TRIGger{p}:INPut", "_set_trig"),
            (f"TRIGger{p}:INPut?", "_get_trig"),
            (f"TRIGger{p}:OUTPut", "_set_trig_out"),
            (f"TRIGger{p}:OUTPut?", "_get_trig_out"),
            (f"INITiate{p}:CONTinuous", "_set_cont"),
            (f"INITiate{p}:CONTinuous?", "_get_cont"),
            (f"INITiate{p}[:IMMediate]", "_init"),
            (f"READ{p}[:SCALar]:POWer[:DC]?", "_read"),
            (f"FETCh{p}[:SCALar]:POWer[:DC]?", "_fetch"),
            (f"SENSe{p}:FUNCtion:PARameter:LOGGing", "_set_logg"),
            (f"SENSe{p}:FUNCtion:PARameter:LOGGing?", "_get_logg"),
            (f"SENSe{p}:FUNCtion:STATe", "_set_func"),
            (f"SENSe{p}:FUNCtion:STATe?", "_get_func"),
            (f"SENSe{p}:FUNCtion:RESult?", "_get_result"),
        ) + tuple(self.EXTRA)
        super().__init__(bench, spec)

    EXTRA: tuple = ()

    def reset(self) -> None:
        self.ch = {i: MeterChannel() for i in self.ids}

    @abc.abstractmethod
    def _id(self, sfx) -> str:
        """The channel a command's numeric suffix addresses (``sfx``: the suffix groups of the header).
        Every meter family addresses its channels differently, so each subclass defines it."""

    def _c(self, sfx) -> MeterChannel:
        key = self._id(sfx)
        if key not in self.ch:
            raise ScpiError(-114, f"Header suffix out of range; channel {key}")
        return self.ch[key]

    # ------------------------------------------------------------------ settings
    def _set_wl(self, sfx, a):
        v = number(a)
        if not 800e-9 <= v <= 1700e-9:
            raise ScpiError(-222, "Data out of range")
        self._c(sfx).wl_m = v

    def _get_wl(self, sfx, a):
        return f"{self._c(sfx).wl_m:+.8E}"

    def _set_atime(self, sfx, a):
        v = number(a)
        if not 1e-6 <= v <= 10.0:
            raise ScpiError(-222, "Data out of range")
        self._c(sfx).atime = v

    def _get_atime(self, sfx, a):
        return f"{self._c(sfx).atime:+.8E}"

    def _set_unit(self, sfx, a):
        t = a.strip().upper()
        if t not in ("0", "1", "DBM", "W", "WATT"):
            raise ScpiError(-224, "Illegal parameter value")
        self._c(sfx).unit = 0 if t in ("0", "DBM") else 1

    def _get_unit(self, sfx, a):
        return f"+{self._c(sfx).unit}"

    def _set_range(self, sfx, a):
        v = number(a, default_unit="DBM")
        if not -60 <= v <= 30:
            raise ScpiError(-222, "Data out of range")
        c = self._c(sfx)
        c.range_dBm, c.auto = 10.0 * round(v / 10), False

    def _get_range(self, sfx, a):
        return f"{self._c(sfx).range_dBm:+.8E}"

    def _set_auto(self, sfx, a):
        self._c(sfx).auto = boolean(a)

    def _get_auto(self, sfx, a):
        return "1" if self._c(sfx).auto else "0"

    def _set_trig(self, sfx, a):
        t = a.strip().upper()
        for token in ("IGN", "SME", "CME", "MME"):
            if t.startswith(token):
                self._c(sfx).trig = token
                return
        raise ScpiError(-224, "Illegal parameter value")

    def _get_trig(self, sfx, a):
        return self._c(sfx).trig

    def _set_trig_out(self, sfx, a):
        t = a.strip().upper()
        for token in ("DIS", "AVG", "MEAS"):
            if t.startswith(token):
                self._c(sfx).trig_out = token
                return
        raise ScpiError(-224, "Illegal parameter value")

    def _get_trig_out(self, sfx, a):
        return self._c(sfx).trig_out

    def _set_cont(self, sfx, a):
        self._c(sfx).cont = boolean(a)

    def _get_cont(self, sfx, a):
        return "1" if self._c(sfx).cont else "0"

    # ------------------------------------------------------------------ readings
    def _over(self, c: MeterChannel, watts: float) -> bool:
        return bool(not c.auto and watts > 10 ** (c.range_dBm / 10) * 1e-3 * 2.0)

    def _value(self, c: MeterChannel, watts: float) -> float:
        if self._over(c, watts):
            return 9.91e37
        return 10 * np.log10(max(watts, 1e-15) * 1e3) if c.unit == 0 else watts

    def _trigger(self, keys) -> None:
        """A software trigger of channels ``keys``: each measures now unless it triggers continuously."""
        keys = [k for k in keys if not self.ch[k].cont]
        if self.stale or not keys:
            return
        atime = max(self.ch[k].atime for k in keys)
        powers = self.bench.meter_powers_W(self.spec.name, self.bench.n_average(atime))
        for k in keys:
            self.ch[k].last_W = float(powers.get(k, 0.0))

    def _init(self, sfx, a):
        c = self._c(sfx)
        if c.cont:
            raise ScpiError(-213, "Init ignored")
        self._trigger([self._id(sfx)])

    def _read(self, sfx, a):
        c = self._c(sfx)
        if c.cont:
            self.push_error(-213, "Init ignored")
        else:
            self._trigger([self._id(sfx)])
        return f"{self._value(c, c.last_W):+.8E}"

    def _fetch(self, sfx, a):
        c = self._c(sfx)
        return f"{self._value(c, c.last_W):+.8E}"

    # ------------------------------------------------------------------ logging
    def _targets(self, sfx) -> list:
        return list(self.ch) if self.shared_logging else [self._id(sfx)]

    def _set_logg(self, sfx, a):
        parts = a.split(",")
        if len(parts) != 2:
            raise ScpiError(-109, "Missing parameter")
        points, t = int(number(parts[0])), number(parts[1])
        if not 1 <= points <= 1_000_000 or not 1e-6 <= t <= 10.0:
            raise ScpiError(-222, "Data out of range")
        targets = self._targets(sfx)
        if any(self.ch[k].func == "PROGRESS" for k in targets):
            raise ScpiError(-221, "Settings conflict; stop logging on every port before setting LOGGing parameters")
        for k in targets:
            self.ch[k].log_points, self.ch[k].log_atime = points, t

    def _get_logg(self, sfx, a):
        c = self._c(sfx)
        return f"+{c.log_points},{c.log_atime:+.8E}"

    def _set_func(self, sfx, a):
        mode, _, action = a.strip().upper().partition(",")
        c = self._c(sfx)
        if action.startswith("STOP"):
            c.func = "COMPLETE" if c.results else "NONE"
            return
        if not (mode.startswith("LOGG") and action.startswith("STAR")):
            raise ScpiError(-224, "Illegal parameter value")
        c.results, c.busy_until = [], -np.inf
        if c.trig == "IGN":  # free running: every sample now
            w = self.bench.meter_powers_W(self.spec.name, self.bench.n_average(c.log_atime)).get(self._id(sfx), 0.0)
            c.results = [self._logged(c, w) for _ in range(c.log_points)]
            c.func = "COMPLETE"
        else:
            c.func = "PROGRESS"

    def _get_func(self, sfx, a):
        c = self._c(sfx)
        return "NONE,COMPLETE" if c.func == "NONE" else f"LOGGING_STABILITY,{c.func}"

    def _get_result(self, sfx, a):
        return to_ieee_block([float(v) for v in self._c(sfx).results], "f", False)

    def _logged(self, c: MeterChannel, watts: float) -> float:
        return 9.91e37 if self._over(c, watts) else float(watts)

    def armed(self) -> list:
        """Channel ids waiting for one sample per trigger."""
        return [k for k, c in self.ch.items() if c.func == "PROGRESS" and c.trig == "SME"]

    def add_samples(self, key: str, samples_W, times_s) -> None:
        """Triggers at ``times_s`` (s) with powers ``samples_W``; a trigger during a running sample is lost."""
        c = self.ch[key]
        for w, t in zip(samples_W, times_s, strict=True):
            if len(c.results) >= c.log_points:
                break
            if t < c.busy_until - 1e-12:
                continue
            c.results.append(self._logged(c, w))
            c.busy_until = t + c.log_atime
        if len(c.results) >= c.log_points:
            c.func = "COMPLETE"


class N77xxEmulator(_MeterBase):
    """N7744A/N7745A/N7744C/N7745C: ports 1..N; ``:READ:POW:ALL?`` / ``:FETC:POW:ALL?`` blocks."""

    shared_logging = True
    EXTRA = (("READ#[:CHANnel#]:POWer:ALL?", "_read_all"), ("FETCh#[:CHANnel#]:POWer:ALL?", "_fetch_all"))

    def __init__(self, bench, spec):
        self.IDN = f"Keysight Technologies,{spec.info.fixed['model']},VIRTUAL,chil"
        super().__init__(bench, spec, spec.channel_ids)

    def _id(self, sfx) -> str:
        return str(sfx[0])

    def _block(self) -> bytes:
        return to_ieee_block([float(self._value(c, c.last_W)) for c in self.ch.values()], "f", False)

    def _read_all(self, sfx, a):
        cont = [k for k, c in self.ch.items() if c.cont]
        if cont:
            self.push_error(-213, "Init ignored")
        self._trigger(list(self.ch))
        return self._block()

    def _fetch_all(self, sfx, a):
        return self._block()


class Mainframe816xEmulator(_MeterBase):
    """8163/8164/8166 mainframe with power-meter modules: channels ``slot.head``; ``:TRIG:CONF``."""

    IDN = "Keysight Technologies,8164B,VIRTUAL,chil"
    EXTRA = (
        ("TRIGger:CONFiguration", "_set_conf"),
        ("TRIGger:CONFiguration?", "_get_conf"),
        ("SLOT#:IDN?", "_slot_idn"),
        ("READ#[:CHANnel#][:SCALar]:POWer[:DC]:ALL:CONFig?", "_read_conf"),
        ("READ#[:CHANnel#][:SCALar]:POWer[:DC]:ALL?", "_read_all"),
        ("FETCh#[:CHANnel#][:SCALar]:POWer[:DC]:ALL?", "_fetch_all"),
    )
    #: Handlers a slave head refuses ("dual sensors: can only be sent to master channel"); set on the master,
    #: the settings apply to the slave too.
    MASTER_ONLY = (
        "_set_atime",
        "_get_atime",
        "_set_auto",
        "_get_auto",
        "_set_trig",
        "_get_trig",
        "_set_trig_out",
        "_get_trig_out",
        "_set_cont",
        "_get_cont",
        "_set_logg",
        "_get_logg",
        "_set_func",
        "_read",
        "_init",
    )

    def __init__(self, bench, spec):
        self.trigger_conf = "DEF"
        self.slots = dict(spec.options.get("slots", {1: "81635A"}))
        super().__init__(bench, spec, spec.channel_ids)
        self._table = [
            (rx, self._master_only(m) if getattr(m, "__name__", "") in self.MASTER_ONLY else m) for rx, m in self._table
        ]

    def _id(self, sfx) -> str:
        return f"{sfx[0]}.{sfx[1] if len(sfx) > 1 else 1}"

    def _dual(self, slot: int) -> bool:
        from chil.bench.drivers.keysight_816x import PM_MODULES

        return PM_MODULES.get(self.slots.get(slot, ""), 1) > 1

    def _master_only(self, method):
        def handler(sfx, a):
            slot, head = sfx[0], sfx[1] if len(sfx) > 1 else 1
            self._c(sfx)  # -114 for a head that is not there
            if head != 1 and self._dual(slot):
                raise ScpiError(-221, "Settings conflict; dual sensors: can only be sent to the master channel")
            out = method(sfx, a)
            if method.__name__.startswith("_set") and self._dual(slot):
                method((slot, 2), a)  # the slave channel is also affected
            return out

        return handler

    def _trigger(self, keys) -> None:
        heads = set(keys)
        for k in keys:  # a master's trigger measures its slave too (they share the trigger system)
            if k.endswith(".1") and self._dual(int(k.split(".")[0])):
                heads.add(k[:-1] + "2")
        super()._trigger(sorted(h for h in heads if h in self.ch))

    def _read_all(self, sfx, a):
        self._trigger(list(self.ch))
        return self._fetch_all(sfx, a)

    def _fetch_all(self, sfx, a):
        return to_ieee_block([float(self._logged(self.ch[k], self.ch[k].last_W)) for k in self.ch], "f", False)

    def _read_conf(self, sfx, a):
        pairs = [int(v) for k in self.ch for v in k.split(".")]
        return to_ieee_block(pairs, "H", False)

    def _set_conf(self, sfx, a):
        t = a.strip().upper()[:3]
        if t not in ("DIS", "DEF", "PAS", "LOO"):
            raise ScpiError(-224, "Illegal parameter value")
        self.trigger_conf = t

    def _get_conf(self, sfx, a):
        return self.trigger_conf

    def _slot_idn(self, sfx, a):
        if sfx[0] not in self.slots:
            raise ScpiError(-114, "Header suffix out of range; empty slot")
        return f"Keysight Technologies,{self.slots[sfx[0]]},VIRTUAL,chil"
