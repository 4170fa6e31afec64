"""The lab bench: drivers on pymeasure, bench files, ``BenchChip`` and the virtual bench.

* ``drivers`` - pymeasure instrument drivers (heater sources, power meters, laser, VOAs); every
  heater channel enforces its ring's limit itself (``drivers.heater``);
* ``config`` / ``parse`` - bench files (TOML): ``load_bench``, ``with_wavelengths``;
* ``BenchChip`` - :class:`chil.chip.Chip` on the instruments of a bench file (``heaters``,
  ``inputs``, ``detectors``, ``sweep``, ``session`` are its parts);
* ``emulators`` / ``virtual`` / ``server`` - the instruments emulated on a digital twin and served
  over loopback TCP (``chil virtual-bench``); ``wiring`` - the bring-up wiring map
  (``chil bench-check``).
"""

from chil.bench.bench_chip import BenchChip
from chil.bench.config import BenchConfig, ChannelRef, with_wavelengths
from chil.bench.drivers import (
    N7776C,
    Keithley2400Heater,
    Keithley2600B,
    Keysight816x,
    KeysightB2900,
    KeysightN77xx,
    KeysightN776x,
    QontrolQ8,
    ThorlabsPM100,
)
from chil.bench.errors import BenchInterrupted, HeaterFault, InstrumentError, OverRangeError
from chil.bench.parse import load_bench, parse_bench

__all__ = [
    "BenchChip",
    "BenchConfig",
    "ChannelRef",
    "load_bench",
    "parse_bench",
    "with_wavelengths",
    "InstrumentError",
    "HeaterFault",
    "OverRangeError",
    "BenchInterrupted",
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
