"""Tunable lasers on the bench (laser_tuning, set_channel_wavelengths); BenchChip on instruments a lab has open."""

import io
import warnings

import numpy as np
import pytest
from benchfiles import local_chip, paper_bench_dict, small_bench_dict

from chil.bench import BenchChip, KeysightN77xx, parse_bench, with_wavelengths
from chil.bench.link.adapters import EmulatorAdapter
from chil.bench.virtual import VirtualBench, virtual_twin
from chil.chip import LimitError


def test_laser_tuning_comes_from_the_inputs():
    chip, _ = local_chip(paper_bench_dict())
    t = chip.laser_tuning
    np.testing.assert_allclose(t.min_nm, [1541.5, 1542.7, 1543.4, 1544.1])
    np.testing.assert_allclose(t.max_nm, [1542.6, 1543.3, 1544.0, 1544.7])
    assert t.step_nm == 1e-4
    fixed, _ = local_chip(small_bench_dict())
    assert fixed.laser_tuning is None
    with pytest.raises(LimitError, match="fixed"):
        fixed.set_channel_wavelengths([1542.3])


def test_set_channel_wavelengths_tunes_settles_and_retunes_the_twin():
    log = io.StringIO()
    chip, vb = local_chip(paper_bench_dict(), stream=log)
    new = [1542.3, 1542.95, 1543.7, 1544.35]
    with chip:
        start = len(log.getvalue())
        with pytest.raises(LimitError, match="channel 0: 1540.0000 nm is outside"):
            chip.set_channel_wavelengths([1540.0, 1542.95, 1543.7, 1544.35])
        assert len(log.getvalue()) == start  # nothing tuned
        chip.set_channel_wavelengths(new)
        lines = log.getvalue()[start:].splitlines()
        np.testing.assert_allclose(chip.channel_wavelengths_nm, new)
        np.testing.assert_allclose(vb.twin.channel_wavelengths_nm, new)  # the twin sees the new channels
        y = chip.measure(np.array([1.0, 0.0, 0.0, 0.0]))
        assert np.all(np.isfinite(y))
        assert any(e["event"] == "lasers tuned" for e in chip.run_record()["events"])
    for k, line in enumerate(lines):
        if line.startswith("laser") and "sour0:wav " in line:
            assert lines[k + 1] == line.split(">")[0] + "> *OPC?"  # every retuned laser settles
    assert "voa> :INP1:WAV 1.542300E-06" in lines
    assert with_wavelengths("[[inputs]]\nwavelength_nm = 1\n" * 4, chip.channel_wavelengths_nm).count("1542.3000") == 1


class _OwnAdapter(EmulatorAdapter):
    """A connection the lab opened itself (and closes itself)."""

    closed = False

    def close(self):
        type(self).closed = True


def test_bench_chip_on_instruments_the_lab_already_has_open():
    from pymeasure.instruments.keysight import KeysightN7776C

    config = parse_bench(small_bench_dict(), source="t.toml")
    vb = VirtualBench(config, virtual_twin(config))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        laser = KeysightN7776C(_OwnAdapter(vb.responder("laser1"), name="laser1"))  # pymeasure's own driver
    meter = KeysightN77xx(_OwnAdapter(vb.responder("meter"), name="meter"), "my meter", model="N7744C")
    chip = BenchChip.dry_run(config, bench=vb, echo=False, instruments={"laser1": laser, "meter": meter})
    with chip:
        assert chip.instruments["meter"] is meter  # chil's own driver class: used as it is
        assert chip.instruments["laser1"].adapter is laser.adapter  # pymeasure's: chil's driver on its adapter
        chip.set_controls(np.array([[4.0], [0.0]]))
        assert chip.measure(np.array([1.0]))[0] > 0
        chip.read_spectra(np.arange(1541.5, 1542.0, 0.002))
    assert not _OwnAdapter.closed  # the lab's connections stay open
    with pytest.raises(ValueError, match="not in the bench file"):
        BenchChip(config, instruments={"scope": meter})
