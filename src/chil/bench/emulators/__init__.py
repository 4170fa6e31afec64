"""Instrument emulators for the virtual bench (state and command parsing; physics comes from the bench).

:data:`EMULATORS` maps every bench-file driver name to the emulator that answers its commands.

Emulators look alike on purpose: each lists its own instrument's command table (pattern -> handler)
and the handlers' argument checks; the parsing, the error queue and the physics they share live once,
in :mod:`chil.bench.emulators.scpi` and the virtual bench.
"""

from __future__ import annotations

from chil.bench.emulators.k2400 import Keithley2400Emulator
from chil.bench.emulators.meters import Mainframe816xEmulator, N77xxEmulator
from chil.bench.emulators.optics import N776xEmulator, N7776CEmulator
from chil.bench.emulators.pm100 import PM100Emulator
from chil.bench.emulators.qontrol import QontrolEmulator
from chil.bench.emulators.scpi import ScpiEmulator, ScpiError
from chil.bench.emulators.sources import B2900Emulator, EmulatedOutput
from chil.bench.emulators.tsp import Keithley2600Emulator

__all__ = ["EMULATORS", "ScpiEmulator", "ScpiError", "EmulatedOutput"]

EMULATORS = {
    "keysight-b2900": B2900Emulator,
    "qontrol-q8iv": QontrolEmulator,
    "qontrol-q8b": QontrolEmulator,
    "keithley-2600b": Keithley2600Emulator,
    "keithley-2400": Keithley2400Emulator,
    "keysight-n7744a": N77xxEmulator,
    "keysight-n7745a": N77xxEmulator,
    "keysight-n7744c": N77xxEmulator,
    "keysight-n7745c": N77xxEmulator,
    "keysight-816x": Mainframe816xEmulator,
    "thorlabs-pm100": PM100Emulator,
    "keysight-n7776c": N7776CEmulator,
    "keysight-n7761a": N776xEmulator,
    "keysight-n7762a": N776xEmulator,
    "keysight-n7764a": N776xEmulator,
}
