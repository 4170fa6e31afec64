"""Instrument drivers on pymeasure, and the registry that bench files name them by.

Each entry of :data:`DRIVERS` says which class a bench-file ``driver = "..."`` builds, what
kind of instrument it is (heater ``source``, power ``meter``, ``laser``, ``attenuator``), which
driver options the bench file may give, and which channel ids and limits those options imply
(known before anything is opened, so a bench file is checked without hardware).

The drivers of one kind look alike on purpose: each declares its own instrument's commands as
pymeasure properties (a property per SCPI command, its validator and its unit), so the duplicate
finder pairs them by shape; what they share as logic (the heater limit, the guard that lets only
current-sourcing commands through) lives once, in :mod:`chil.bench.drivers.heater`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from chil.bench.drivers.heater import HeaterLimit, heater_current
from chil.bench.drivers.keithley_2400 import Keithley2400Heater
from chil.bench.drivers.keithley_2600 import K2600B_MODELS, Keithley2600B
from chil.bench.drivers.keysight_816x import PM_MODULES, Keysight816x
from chil.bench.drivers.keysight_b2900 import B2900_MODELS, KeysightB2900
from chil.bench.drivers.keysight_n77xx import N77XX_PORTS, KeysightN77xx
from chil.bench.drivers.keysight_n776x import N776X_CHANNELS, KeysightN776x
from chil.bench.drivers.keysight_n7776c import N7776C
from chil.bench.drivers.meter import check_power
from chil.bench.drivers.qontrol import QONTROL_MODELS, QontrolQ8
from chil.bench.drivers.source import HeaterSource
from chil.bench.drivers.thorlabs_pm100 import ThorlabsPM100

__all__ = [
    "DRIVERS",
    "DriverInfo",
    "HeaterLimit",
    "HeaterSource",
    "heater_current",
    "check_power",
    "KeysightB2900",
    "QontrolQ8",
    "Keithley2600B",
    "Keithley2400Heater",
    "KeysightN77xx",
    "Keysight816x",
    "ThorlabsPM100",
    "N7776C",
    "KeysightN776x",
]


@dataclass(frozen=True)
class DriverInfo:
    """A bench-file driver name: class, kind, options (name -> (type, allowed, default)), fixed kwargs."""

    name: str
    cls: type
    kind: str
    options: dict = field(default_factory=dict)
    fixed: dict = field(default_factory=dict)

    def kwargs(self, options: dict) -> dict:
        """Constructor keyword arguments for validated ``options``."""
        out = dict(self.fixed)
        out.update({k: options[k] for k in self.options if k in options})
        return out

    def channel_ids(self, options: dict) -> tuple:
        """Channel ids of the instrument these options describe (strings, as bench files name them)."""
        kw = self.kwargs(options)
        if self.cls is KeysightB2900:
            return tuple(str(c) for c in range(1, B2900_MODELS[kw["model"]][0] + 1))
        if self.cls is QontrolQ8:
            return tuple(str(c) for c in range(kw["channels"]))
        if self.cls is Keithley2600B:
            return tuple(f"{n}{s}" for n in kw["nodes"] for s in K2600B_MODELS[kw["model"]][0])
        if self.cls is KeysightN77xx:
            return tuple(str(c) for c in range(1, N77XX_PORTS[kw["model"]] + 1))
        if self.cls is Keysight816x:
            slots = sorted(kw["slots"].items())
            return tuple(f"{s}.{m}" for s, model in slots for m in range(1, PM_MODULES[model] + 1))
        if self.cls is KeysightN776x:
            return tuple(str(c) for c in range(1, N776X_CHANNELS[kw["model"]] + 1))
        if self.cls in (Keithley2400Heater, ThorlabsPM100):
            return ("1",)
        return ()

    def source_limits(self, options: dict) -> tuple[float, float]:
        """(current range mA, largest compliance V) of a heater source's channels."""
        kw = self.kwargs(options)
        if self.cls is KeysightB2900:
            return B2900_MODELS[kw["model"]][1:]
        if self.cls is QontrolQ8:
            return QONTROL_MODELS[kw["model"]]
        if self.cls is Keithley2600B:
            return K2600B_MODELS[kw["model"]][1:]
        if self.cls is Keithley2400Heater:
            return 1050.0, 210.0
        raise ValueError(f"{self.name} is not a heater source")

    def build(self, adapter, name: str, options: dict):
        """The driver on an open pymeasure adapter."""
        return self.cls(adapter, name, **self.kwargs(options))


def _models(models, default):
    return {"model": ("choice", tuple(models), default)}


DRIVERS = {
    d.name: d
    for d in (
        DriverInfo("keysight-b2900", KeysightB2900, "source", _models(B2900_MODELS, "B2902A")),
        DriverInfo("qontrol-q8iv", QontrolQ8, "source", {"channels": ("int", (1, 512), 8)}, {"model": "Q8iv"}),
        DriverInfo("qontrol-q8b", QontrolQ8, "source", {"channels": ("int", (1, 512), 8)}, {"model": "Q8b"}),
        DriverInfo(
            "keithley-2600b",
            Keithley2600B,
            "source",
            {**_models(K2600B_MODELS, "2602B"), "nodes": ("int-list", (1, 64), [1])},
        ),
        DriverInfo("keithley-2400", Keithley2400Heater, "source"),
        *(DriverInfo(f"keysight-{m.lower()}", KeysightN77xx, "meter", fixed={"model": m}) for m in N77XX_PORTS),
        DriverInfo("keysight-816x", Keysight816x, "meter", {"slots": ("slots", tuple(PM_MODULES), {1: "81635A"})}),
        DriverInfo("thorlabs-pm100", ThorlabsPM100, "meter"),
        DriverInfo("keysight-n7776c", N7776C, "laser"),
        *(DriverInfo(f"keysight-{m.lower()}", KeysightN776x, "attenuator", fixed={"model": m}) for m in N776X_CHANNELS),
    )
}
