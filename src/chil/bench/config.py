"""The bench file (TOML): instruments, wiring, limits, normalisation, safety - as validated data.

``chil.bench.parse.load_bench(path)`` reads and validates a bench file (:mod:`chil.bench.parse` does the
checking; every problem is a ValueError naming the file, the table and the field). Layout (see
``examples/*.toml`` and docs/bench.md):

* ``[instruments.<name>]``: ``driver``, ``address`` (VISA resource), ``timeout_s``, driver options;
* ``[heaters]``: the current source(s) and the channel of every ring (rows x cols), limits,
  ramp, settle, current tolerance;
* ``[detector]``: the power meter(s) and the channel of every output row, averaging, range,
  insertion loss;
* ``[[inputs]]``: one per column: laser, wavelength, power, VOA and its channel, optional tuning;
* ``[spectrum]``: how spectra are measured; ``[safety]``: safe state, close actions, run record;
* ``[virtual]``: the twin and fault modes behind ``chil virtual-bench`` (ignored on hardware).

A channel is written ``"<instrument>:<id>"`` (``"smu:1a"``, ``"mainframe:1.2"``), or by its id
alone (a number for numbered channels) when the table names a single instrument.
``with_wavelengths(text, wavelengths_nm)`` rewrites a bench file's ``[[inputs]] wavelength_nm``
lines (what ``chil plan --bench`` writes back after tuning the lasers).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import numpy as np

from chil.bench.drivers import DRIVERS, DriverInfo
from chil.chip import LaserTuning

__all__ = [
    "BenchConfig",
    "InstrumentSpec",
    "InputSpec",
    "ChannelRef",
    "with_wavelengths",
    "DRIVERS",
]


@dataclass(frozen=True)
class ChannelRef:
    """Channel ``id`` of instrument ``instrument``."""

    instrument: str
    id: str

    def __str__(self) -> str:
        return f"{self.instrument}:{self.id}"


@dataclass(frozen=True)
class InstrumentSpec:
    """One instrument: driver name, VISA address and validated driver options (no I/O)."""

    name: str
    driver: str
    address: str
    options: dict = field(default_factory=dict)
    timeout_s: float = 5.0

    @property
    def info(self) -> DriverInfo:
        return DRIVERS[self.driver]

    @property
    def kind(self) -> str:
        return self.info.kind

    @property
    def channel_ids(self) -> tuple:
        return self.info.channel_ids(self.options)

    def build(self, adapter):
        """The driver on an open pymeasure adapter (pymeasure drivers may talk to the instrument here)."""
        return self.info.build(adapter, self.name, self.options)


@dataclass(frozen=True)
class InputSpec:
    """Input column j: laser, wavelength (nm), power at x = 1 (dBm), VOA channel, optional tuning (nm)."""

    laser: str
    wavelength_nm: float
    power_dBm: float
    voa: str
    voa_channel: str
    tuning_range_nm: tuple | None = None
    tuning_step_nm: float | None = None


@dataclass(frozen=True)
class BenchConfig:
    """A validated bench file. Arrays are (rows, cols) per ring or (rows,) per output row."""

    source: str
    name: str
    instruments: dict
    heater_refs: tuple  # (rows, cols) of ChannelRef
    i_max_mA: np.ndarray
    heater_resistance_ohm: np.ndarray
    total_power_mW: float
    compliance_V: float
    ramp_step_mA: float
    ramp_dwell_s: float
    settle_time_s: float
    current_tolerance_mA: float
    row_refs: tuple  # (rows,) of ChannelRef
    averaging_time_s: float
    range_dBm: int
    meter_wavelength_nm: float
    insertion_loss_dB: np.ndarray
    inputs: tuple
    sweep_input: int
    sweep_averaging_time_s: float
    sweep_max_speed_nm_s: float
    spectrum_method: str
    on_error: str
    on_close: str
    outputs_off: bool
    lasers_off: bool
    record: str | None
    virtual: dict

    def laser_tuning(self) -> LaserTuning | None:
        """The lasers' tuning range and step from the ``[[inputs]]`` tables (None when no input tunes)."""
        if all(i.tuning_range_nm is None for i in self.inputs):
            return None
        rng = [i.tuning_range_nm or (i.wavelength_nm, i.wavelength_nm) for i in self.inputs]
        return LaserTuning(
            min_nm=np.array([r[0] for r in rng]),
            max_nm=np.array([r[1] for r in rng]),
            step_nm=max(i.tuning_step_nm or 0.0 for i in self.inputs),
        )

    @property
    def rows(self) -> int:
        return len(self.heater_refs)

    @property
    def cols(self) -> int:
        return len(self.heater_refs[0])

    @property
    def heater_sources(self) -> tuple:
        """Names of the instruments that drive heaters, in order of first use."""
        return tuple(dict.fromkeys(r.instrument for row in self.heater_refs for r in row))

    @property
    def meters(self) -> tuple:
        """Names of the power meters that see the output rows, in order of first use."""
        return tuple(dict.fromkeys(r.instrument for r in self.row_refs))

    @property
    def heater_source(self) -> str:
        """The heater source when there is one (the first otherwise)."""
        return self.heater_sources[0]

    @property
    def meter(self) -> str:
        """The power meter when there is one (the first otherwise)."""
        return self.meters[0]

    @property
    def wavelengths_nm(self) -> np.ndarray:
        return np.array([i.wavelength_nm for i in self.inputs])

    @property
    def reference_power_dBm(self) -> float:
        """Power of a fully lit channel at the chip input (x = 1): the weakest laser's, dBm."""
        return min(i.power_dBm for i in self.inputs)

    def ring_of(self, ref: ChannelRef) -> tuple | None:
        """The ring driven by heater channel ``ref`` (None if unused)."""
        for i, row in enumerate(self.heater_refs):
            for j, r in enumerate(row):
                if r == ref:
                    return (i, j)
        return None

    def with_addresses(self, addresses: dict) -> BenchConfig:
        """A copy with some instruments' VISA addresses replaced (e.g. the virtual bench's ports)."""
        inst = dict(self.instruments)
        for name, addr in addresses.items():
            inst[name] = replace(inst[name], address=addr)
        return replace(self, instruments=inst)

    def with_wavelengths(self, wavelengths_nm) -> BenchConfig:
        """A copy whose inputs sit at ``wavelengths_nm`` (nm, one per column)."""
        wl = [float(w) for w in np.asarray(wavelengths_nm, dtype=float).ravel()]
        if len(wl) != self.cols:
            raise ValueError(f"{len(wl)} wavelengths given for {self.cols} inputs")
        inputs = tuple(replace(i, wavelength_nm=w) for i, w in zip(self.inputs, wl, strict=True))
        return replace(self, inputs=inputs)


_TABLE = re.compile(r"^\s*\[")
_INPUTS = re.compile(r"^\s*\[\[\s*inputs\s*\]\]")
_WL = re.compile(r"^(\s*wavelength_nm\s*=\s*)([^#\n]*?)(\s*(#.*)?)$")


def with_wavelengths(text: str, wavelengths_nm) -> str:
    """Bench-file ``text`` with the ``wavelength_nm`` of its ``[[inputs]]`` tables (in order) set to
    ``wavelengths_nm`` (nm). Comments and every other line are kept; ValueError if the file has a
    different number of inputs, an input without a ``wavelength_nm`` line, or the wavelengths do
    not increase."""
    wl = [float(w) for w in np.asarray(wavelengths_nm, dtype=float).ravel()]
    if not all(np.isfinite(wl)) or any(b <= a for a, b in zip(wl, wl[1:], strict=False)):
        raise ValueError(f"channel wavelengths must be finite and increase from column to column, got {wl} nm")
    out, k, in_input, done = [], -1, False, []
    for line in text.splitlines(keepends=True):
        if _INPUTS.match(line):
            k, in_input = k + 1, True
            done.append(False)
        elif _TABLE.match(line):
            in_input = False
        m = _WL.match(line.rstrip("\n")) if in_input else None
        if m is not None and k < len(wl):
            end = "\n" if line.endswith("\n") else ""
            line = f"{m.group(1)}{wl[k]:.4f}{m.group(3) or ''}{end}"
            done[k] = True
        out.append(line)
    if len(done) != len(wl):
        raise ValueError(f"the bench file has {len(done)} [[inputs]] tables; {len(wl)} wavelengths were given")
    if not all(done):
        raise ValueError(f"[[inputs]] #{done.index(False)} has no wavelength_nm line to rewrite")
    return "".join(out)
