"""Bench files and virtual benches for the bench tests (all in-process or on 127.0.0.1)."""

import copy
import tomllib
from pathlib import Path

from chil.bench import BenchChip, parse_bench
from chil.bench.virtual import VirtualBench, virtual_twin

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
EXAMPLE = EXAMPLES / "paper-bench.toml"
EXAMPLE_FILES = sorted(EXAMPLES.glob("*.toml"))


def example_dict(path=EXAMPLE, **safety) -> dict:
    """An example bench file with no settle/dwell waits (the virtual instruments answer at once)."""
    d = tomllib.loads(Path(path).read_text())
    d["heaters"].update(settle_time_s=0.0, ramp_dwell_s=0.0)
    d["safety"].pop("record", None)  # no run record unless a test asks for one (in its tmp_path)
    d["safety"].update(safety)
    return d


def paper_bench_dict(**safety) -> dict:
    return example_dict(EXAMPLE, **safety)


def small_bench_dict(**safety) -> dict:
    """A 2 x 1 bank (two rings in one column) on a Keysight B2902A: fast safety tests."""
    d = {
        "name": "small",
        "instruments": {
            "meter": {"driver": "keysight-n7744c", "address": "TCPIP::192.0.2.1::INSTR"},
            "heaters": {"driver": "keysight-b2900", "model": "B2902A", "address": "TCPIP::192.0.2.2::INSTR"},
            "laser1": {"driver": "keysight-n7776c", "address": "TCPIP::192.0.2.3::INSTR"},
            "voa": {"driver": "keysight-n7764a", "address": "TCPIP::192.0.2.4::INSTR"},
        },
        "heaters": {
            "source": "heaters",
            "channels": [[1], [2]],
            "i_max_mA": 10.0,
            "resistance_ohm": 380.0,
            "total_power_mW": 1000.0,
            "compliance_V": 6.0,
            "ramp_step_mA": 1.0,
            "ramp_dwell_s": 0.0,
            "settle_time_s": 0.0,
        },
        "detector": {
            "meter": "meter",
            "channels": [1, 2],
            "averaging_time_s": 0.001,
            "range_dBm": 0,
            "wavelength_nm": 1543.0,
            "insertion_loss_dB": 20.0,
        },
        "inputs": [{"laser": "laser1", "wavelength_nm": 1542.2, "power_dBm": 10.0, "voa": "voa", "voa_channel": 1}],
        "spectrum": {"input": 0},
        "safety": {"on_error": "zero", "on_close": "zero"},
        "virtual": {
            "preset": "paper-4x4",
            "seed": 1,
            "params": ["rows=2", "cols=1", "wavelengths_nm=1542.2", "radius_um=20.0"],
        },
    }
    d["safety"].update(safety)
    return d


#: The heater-source drivers and the channels of a two-ring bank on them (rows 0 and 1 of one column).
SOURCE_BENCHES = {
    "keysight-b2900": ({"heaters": {"driver": "keysight-b2900", "model": "B2902A"}}, [[1], [2]]),
    "qontrol-q8iv": ({"heaters": {"driver": "qontrol-q8iv", "channels": 8}}, [[0], [1]]),
    "keithley-2600b": ({"heaters": {"driver": "keithley-2600b", "model": "2602B", "nodes": [1]}}, [["1a"], ["1b"]]),
    "keithley-2400": (
        {"heaters": {"driver": "keithley-2400"}, "k2": {"driver": "keithley-2400"}},
        [["heaters:1"], ["k2:1"]],
    ),
}


def source_bench_dict(driver: str, **safety) -> dict:
    """The small bench with its two rings on heater source(s) of ``driver`` (names "heaters", and "k2")."""
    d = small_bench_dict(**safety)
    sources, channels = SOURCE_BENCHES[driver]
    for k, (name, spec) in enumerate(sources.items()):
        d["instruments"][name] = {**spec, "address": f"TCPIP::192.0.2.{10 + k}::INSTR"}
    d["heaters"]["source"] = list(sources) if len(sources) > 1 else "heaters"
    d["heaters"]["channels"] = channels
    return d


def local_chip(data: dict, *, record=None, faults=None, stream=None, echo=False):
    """(BenchChip, VirtualBench) talking in-process; ``stream`` (with ``echo``) logs every message."""
    data = copy.deepcopy(data)
    if record is not None:
        data.setdefault("safety", {})["record"] = str(record)
    config = parse_bench(data, source="test-bench.toml")
    vb = VirtualBench(config, virtual_twin(config), faults=faults)
    chip = BenchChip.dry_run(config, bench=vb, stream=stream, echo=echo or stream is not None)
    return chip, vb
