"""Safety of BenchChip: refusals before any write, ramps, checks, safe state from read-backs, signals, records."""

import io
import json
import os
import signal

import numpy as np
import pytest
from benchfiles import local_chip, small_bench_dict

from chil.bench import BenchChip, BenchInterrupted, HeaterFault, InstrumentError, parse_bench
from chil.chip import LimitError
from chil.control import OneRingModel, program


def _writes(log, name="heaters"):
    return [
        line.split("> ", 1)[1]
        for line in log.getvalue().splitlines()
        if line.startswith(f"{name}> ") and ":CURR " in line
    ]


def test_constructor_does_no_io():
    config = parse_bench(small_bench_dict(), source="t.toml")

    def refuse(spec):
        raise AssertionError("the constructor must not open instruments")

    chip = BenchChip(config, open_adapter=refuse)
    with pytest.raises(RuntimeError, match="not connected"):
        chip.measure(np.ones(1))


@pytest.mark.parametrize(
    "p, match",
    [
        (np.array([[101.0], [0.0]]), "exceeds its limit"),  # I_max = 10 mA -> P_max = 100 mA^2
        (np.array([[-1.0], [0.0]]), ">= 0"),
        (np.array([[np.nan], [0.0]]), "NaN"),
    ],
)
def test_limit_violation_is_refused_before_any_write(p, match):
    log = io.StringIO()
    chip, vb = local_chip(small_bench_dict(), stream=log)
    with chip:
        chip.set_controls(np.array([[4.0], [9.0]]))
        before = len(log.getvalue())
        with pytest.raises(LimitError, match=match):
            chip.set_controls(p)
        assert len(log.getvalue()) == before  # not one message
        np.testing.assert_allclose(vb.heater_currents_mA(), [[2.0], [3.0]])


def test_total_power_budget_is_refused_before_any_write():
    d = small_bench_dict()
    d["heaters"]["total_power_mW"] = 50.0  # 380 ohm: 2 x 81 mA^2 -> 61.6 mW
    chip, vb = local_chip(d)
    with chip:
        with pytest.raises(LimitError, match="budget"):
            chip.set_controls(np.full((2, 1), 81.0))
        assert vb.max_current_mA == 0.0


def test_currents_are_ramped_in_steps_and_lowered_before_others_rise():
    d = small_bench_dict()
    d["heaters"]["total_power_mW"] = 380.0 * 81e-3 * 1.0001  # room for 9 mA on one ring only
    log = io.StringIO()
    chip, vb = local_chip(d, stream=log)
    with chip:
        start = len(_writes(log))
        chip.set_controls(np.array([[81.0], [0.0]]))
        amps = [float(m.split()[1]) for m in _writes(log)[start:] if m.startswith(":SOUR1:CURR ")]
        assert len(amps) == 9 and np.all(np.diff([0.0] + amps) <= 1e-3 + 1e-12)
        chip.set_controls(np.array([[0.0], [81.0]]))
    assert vb.violations == [] and vb.max_step_mA <= 1.0 + 1e-9


def test_every_update_checks_the_measured_currents():
    chip, vb = local_chip(small_bench_dict(), faults=["open-heater:heaters:2"])
    with pytest.raises(HeaterFault, match=r"ring \(1, 0\) on heaters:2 is in compliance") as e:
        with chip:
            chip.set_controls(np.array([[4.0], [4.0]]))
    assert e.value.ring == (1, 0) and e.value.tripped and e.value.measured_mA == 0.0
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


def test_exception_mid_run_leaves_every_heater_at_zero(tmp_path):
    record = tmp_path / "run.json"
    chip, vb = local_chip(small_bench_dict(), record=record)
    with pytest.raises(RuntimeError, match="boom"):
        with chip:
            chip.set_controls(np.array([[49.0], [25.0]]))
            raise RuntimeError("boom")
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
    rec = json.loads(record.read_text())
    assert rec["status"] == "error" and "boom" in rec["error"]
    assert rec["heater_currents_mA"] == [[0.0], [0.0]]  # read back after the ramp


def test_the_safe_state_ramps_from_what_is_read_back():
    log = io.StringIO()
    chip, vb = local_chip(small_bench_dict(), stream=log)
    with pytest.raises(KeyboardInterrupt):
        with chip:
            chip.set_controls(np.array([[4.0], [0.0]]))
            vb.handle("heaters", ":SOUR2:CURR 0.0075")  # behind chil's back
            vb.max_step_mA = 0.0
            raise KeyboardInterrupt
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
    assert vb.max_step_mA <= 1.0 + 1e-9


def test_a_source_that_cannot_be_ramped_leaves_a_record_that_says_so(tmp_path):
    record = tmp_path / "run.json"
    chip, vb = local_chip(small_bench_dict(), record=record)
    with pytest.raises(RuntimeError):
        with chip:
            chip.set_controls(np.array([[25.0], [0.0]]))
            vb.instruments["heaters"].handle = lambda message: None  # the source stops answering
            raise RuntimeError("boom")
    rec = json.loads(record.read_text())
    assert "safe state failed" in rec["status"] and any("failed" in e["event"] for e in rec["events"])


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_termination_signals_unwind_like_ctrl_c(tmp_path, signame):
    record = tmp_path / "run.json"
    chip, vb = local_chip(small_bench_dict(), record=record)
    previous = signal.getsignal(getattr(signal, signame))
    with pytest.raises(BenchInterrupted) as e:
        with chip:
            chip.set_controls(np.array([[49.0], [25.0]]))
            os.kill(os.getpid(), getattr(signal, signame))
    assert e.value.signal_name == signame
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
    assert json.loads(record.read_text())["status"] == f"interrupted ({signame})"
    assert signal.getsignal(getattr(signal, signame)) is previous  # handlers restored


def test_a_signal_during_close_waits_until_the_heaters_are_safe():
    chip, vb = local_chip(small_bench_dict())
    zero = None

    with pytest.raises(BenchInterrupted):
        with chip:
            chip.set_controls(np.array([[49.0], [25.0]]))
            zero = chip.heaters.zero

            def zero_with_signal(**kwargs):
                os.kill(os.getpid(), signal.SIGTERM)  # arrives while the ramp runs: deferred
                return zero(**kwargs)

            chip.heaters.zero = zero_with_signal
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


def test_ctrl_c_in_a_run_saves_the_record_and_zeroes_the_heaters(tmp_path):
    record = tmp_path / "run.json"
    chip, vb = local_chip(small_bench_dict(), record=record)

    def ctrl_c(state):
        if state.k >= 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        with chip:
            program(chip, np.full((2, 1), 0.5), OneRingModel.paper(), p0_mA2=np.full((2, 1), 16.0), callback=ctrl_c)
    rec = json.loads(record.read_text())
    assert rec["status"] == "interrupted" and rec["counters"]["control_updates"] >= 2
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


def test_hold_mode_keeps_the_heaters():
    chip, vb = local_chip(small_bench_dict(on_error="hold", on_close="hold"))
    with pytest.raises(ValueError):
        with chip:
            chip.set_controls(np.array([[36.0], [16.0]]))
            chip.measure(np.array([2.0]))  # malformed input -> ValueError
    np.testing.assert_allclose(vb.heater_currents_mA(), [[6.0], [4.0]])


def test_outputs_and_lasers_off_and_their_condition():
    chip, vb = local_chip(small_bench_dict(outputs_off=True, lasers_off=True))
    with chip:
        chip.set_controls(np.array([[36.0], [16.0]]))
    assert [o.on for o in vb.outputs()] == [False, False] and not vb.instruments["laser1"].on
    with pytest.raises(ValueError, match="outputs_off.*on_close"):
        parse_bench(small_bench_dict(outputs_off=True, on_close="hold"), source="t.toml")


def test_heaters_found_above_the_limits_are_ramped_down_at_connect():
    chip, vb = local_chip(small_bench_dict(), faults=["heater-above-limit:heaters:1=14.5"])
    assert vb.heater_currents_mA()[0, 0] == pytest.approx(14.5)
    with chip:
        np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
        events = [e["event"] for e in chip.run_record()["events"]]
    assert any("above their limits" in e for e in events) and vb.violations == [] and vb.max_step_mA <= 1.0


def test_a_stale_meter_is_refused():
    chip, vb = local_chip(small_bench_dict(), faults=["stale-reading:meter"])
    with pytest.raises(InstrumentError, match="stale"):
        with chip:
            vb.instruments["meter"].stale = False
            chip.measure(np.array([1.0]))
            vb.instruments["meter"].stale = True
            chip.set_controls(np.array([[25.0], [0.0]]))
            chip.measure(np.array([1.0]))


def test_a_locked_laser_is_reported_at_connect():
    chip, vb = local_chip(small_bench_dict(), faults=["laser-locked:laser1"])
    with pytest.raises(InstrumentError, match="locked"):
        chip.connect()
    assert not chip._connected


def test_measure_and_spectra_through_the_chip_interface():
    chip, vb = local_chip(small_bench_dict())
    with chip:
        y0 = chip.measure(np.array([0.0]))
        y1 = chip.measure(np.array([1.0]), n_average=4)
        assert np.all(np.abs(y0) < 1e-3) and np.all((y1 > 0.05) & (y1 < 1.2))
        wl = np.arange(1539.7, 1542.8, 0.002)
        both = chip.read_spectra(wl)
        assert both.shape == (2, len(wl)) and chip.counters.spectra == 1  # one sweep, every row
        s1 = chip.read_spectrum(1, wl)  # same controls and grid: served from that sweep
        assert chip.counters.spectra == 1 and np.array_equal(s1, both[1])
        chip.set_controls(np.array([[4.0], [0.0]]))
        chip.read_spectrum(0, wl)
        assert chip.counters.spectra == 2
        with pytest.raises(ValueError, match="uniform"):
            chip.read_spectrum(0, np.array([1540.0, 1540.1, 1540.3]))
        with pytest.raises(ValueError, match="x\\[0\\]"):
            chip.measure(np.array([1e-6]))  # 60 dB: beyond the VOA


def test_wait_sleeps_with_the_controls_held():
    slept = []
    config = parse_bench(small_bench_dict(), source="t.toml")
    with BenchChip.dry_run(config, echo=False, sleep=slept.append) as chip:
        chip.wait(0.25)
    assert slept[-1] == 0.25 and chip.counters.lab_time_s >= 0.25


def test_dry_run_prints_the_commands_it_sends():
    out = io.StringIO()
    config = parse_bench(small_bench_dict(), source="t.toml")
    with BenchChip.dry_run(config, stream=out) as chip:
        chip.set_controls(np.array([[4.0], [0.0]]))
        chip.measure(np.array([1.0]))
    text = out.getvalue()
    assert "heaters> :SOUR1:CURR 2.000000E-03" in text and "meter> :READ:POW:ALL?" in text
    assert "voa> :OUTP1:STAT 1" in text and "voa> *OPC?" in text


def test_a_reply_left_by_an_interrupted_query_does_not_reach_the_safe_state():
    chip, vb = local_chip(small_bench_dict())
    with pytest.raises(KeyboardInterrupt):
        with chip:
            chip.set_controls(np.array([[9.0], [4.0]]))
            chip.source.adapter._pending += b"+9.90000000E-02\n"  # the late reply of a query cut by Ctrl-C
            raise KeyboardInterrupt
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
    assert vb.max_step_mA <= 1.0 + 1e-9
