"""Issue 21, cases 1, 4, 5 and 6 (and issue 24's run-record rule), on the virtual bench in this process.

Where a figure could hide a defect (the virtual bench's own largest-step count), the test samples the
heater currents itself after every message.
"""

import io
import json
import re

import numpy as np
import pytest
from benchfiles import EXAMPLES, example_dict, local_chip, small_bench_dict, source_bench_dict
from pyvisa.util import from_ieee_block

from chil.bench import parse_bench
from chil.bench.virtual import VirtualBench, virtual_twin
from chil.chip import LimitError


def _sampled(vb, names):
    """Record the heater currents after every message to ``names``: returns the list of samples (mA)."""
    samples = [vb.heater_currents_mA().copy()]
    handle = vb.handle

    def sampling(name, message):
        out = handle(name, message)
        if name in names:
            samples.append(vb.heater_currents_mA().copy())
        return out

    vb.handle = sampling
    return samples


def _largest_step(samples) -> float:
    return float(max(np.max(np.abs(b - a)) for a, b in zip(samples, samples[1:], strict=False)))


# ---------------------------------------------------------------------------------- case 1
def test_case1_the_2400_voltage_api_cannot_reach_the_instrument():
    """Issue 21 case 1: ``Keithley2400Heater`` inherited pymeasure's voltage API - ``source_mode = 'voltage';
    source_voltage = 10`` sent ``:SOURCE:FUNCTION VOLT``, ``:SOURCE:VOLTAGE 10`` (26 mA into 380 ohm on a
    10 mA ring), ``apply_voltage()`` the same. Now there is no such API and a raw write is refused."""
    log = io.StringIO()
    chip, vb = local_chip(source_bench_dict("keithley-2400"), stream=log)
    with chip:
        k = chip.instruments["heaters"]
        start = len(log.getvalue())
        with pytest.raises(LimitError):
            k.output.source_mode = "voltage"
        assert not hasattr(k, "apply_voltage") and not hasattr(k, "source_voltage")
        with pytest.raises(LimitError):
            k.write(":SOUR:FUNC VOLT")
        with pytest.raises(LimitError):
            k.output.source_voltage_V = 10.0  # only a step toward 0 V from what was read back
        assert "VOLT" not in log.getvalue()[start:]
    assert vb.violations == []


# ---------------------------------------------------------------------------------- case 4
def test_case4_outputs_and_lasers_are_off_after_close_by_default():
    """Issue 21 case 4: ``outputs_off`` and ``lasers_off`` were opt-in, so outputs and lasers stayed on after
    close. Now they are the default unless the bench file says ``hold``."""
    d = small_bench_dict()
    d["safety"] = {}
    chip, vb = local_chip(d)
    with chip:
        chip.set_controls(np.array([[25.0], [9.0]]))
    assert [o.on for o in vb.outputs()] == [False, False]
    assert vb.instruments["laser1"].on is False
    held, vb2 = local_chip(small_bench_dict(on_close="hold", on_error="hold"))
    with held:
        held.set_controls(np.array([[25.0], [9.0]]))
    assert [o.on for o in vb2.outputs()] == [True, True] and vb2.instruments["laser1"].on


def test_case4_a_heater_left_far_above_its_limit_is_ramped_down_before_the_compliance_is_touched():
    """Issue 21 case 4: a B2902A channel left at 150 mA (compliance at its maximum): the compliance was lowered
    first, so the current fell to 15.8 mA in one message (``:SENS1:VOLT:PROT 6``), and the bench's largest-step
    figure, counting setpoint writes only, missed it. Sampled after every message, no step exceeds 1 mA."""
    chip, vb = local_chip(small_bench_dict(), faults=["heater-above-limit:heaters:1=150"])
    samples = _sampled(vb, {"heaters"})
    with chip:
        found = next(e for e in chip.events if e["event"] == "heaters found")
        assert found["currents_mA"][0][0] == pytest.approx(150.0)  # measured, not the setpoint
    assert _largest_step(samples) <= 1.0 + 1e-9
    assert vb.max_step_mA <= 1.0 + 1e-9  # the bench's figure now counts every change
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


def test_case4_a_source_found_on_in_voltage_mode_is_measured_and_brought_down():
    """Issue 21 case 4: a B2902A left on in voltage mode (13.2 mA on a 10 mA ring) was refused at connect
    with "switch it off by hand" and stayed at 13.2 mA; "heaters found" said 0 mA (it read the setpoint). Now
    its current is measured (13.2 mA reported) and its voltage stepped to 0 V (<= 1 mA per step), then the
    channel is armed in current mode."""
    volts = 13.2e-3 * 380.0
    chip, vb = local_chip(small_bench_dict(), faults=[f"voltage-mode:heaters:1={volts:.4f}"])
    assert vb.heater_currents_mA()[0, 0] == pytest.approx(13.2, rel=1e-3)
    samples = _sampled(vb, {"heaters"})
    with chip:
        found = next(e for e in chip.events if e["event"] == "heaters found")
        assert found["currents_mA"][0][0] == pytest.approx(13.2, rel=1e-3)
        assert found["channels"]["heaters:1"]["mode"] == "voltage"
        assert any(e["event"] == "heater taken over" for e in chip.events)
        chip.set_controls(np.array([[4.0], [0.0]]))  # armed in current mode: it works
        assert vb.instruments["heaters"].outputs["1"].mode == "CURR"
    assert _largest_step(samples) <= 1.0 + 1e-9
    assert vb.violations == []
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)


# ---------------------------------------------------------------------------------- case 5
MASTER_ONLY_ON_SLAVE = re.compile(
    r":(SENS1:CHAN2:(POW:ATIM|POW:RANG:AUTO|FUNC:PAR:LOGG|FUNC:STAT )|TRIG1:CHAN2:INP|INIT1:CHAN2:CONT|READ1:CHAN2)",
    re.IGNORECASE,
)


def test_case5_the_81635A_slave_gets_no_master_only_command_and_the_mainframe_is_read_in_one_query():
    """Issue 21 case 5: chil sent master-only settings to the 81635A's slave channel (``:SENS1:CHAN2:POW:ATIM``,
    ``:TRIG1:CHAN2:INP``, ``:INIT1:CHAN2:CONT 0``, ``…:FUNC:PAR:LOGG``) and ``:READ1:CHAN2:POW?`` where the slave
    takes FETCh (8163A/B/8164A/B/8166A/B User's Guide Table 2; Programming Guide "dual sensors"), and read one
    head per round trip although ``:READ[n]:POWer:ALL?`` exists."""
    log = io.StringIO()
    chip, vb = local_chip(example_dict(EXAMPLES / "keithley-8164-bench.toml"), stream=log)
    with chip:
        chip.set_controls(np.full((2, 2), 4.0))
        start = len(log.getvalue())
        chip.measure(np.ones(2))
        reading = [m.split("> ", 1)[1] for m in log.getvalue()[start:].splitlines() if m.startswith("mainframe> ")]
        chip.read_spectra(np.arange(1541.4, 1541.9, 0.002))
    sent = [m.split("> ", 1)[1] for m in log.getvalue().splitlines() if m.startswith("mainframe> ")]
    assert not [m for m in sent if MASTER_ONLY_ON_SLAVE.search(m)], [m for m in sent if "CHAN2" in m]
    assert reading == [":READ1:POW:ALL?"]
    assert vb.handle("mainframe", ":SYST:ERR?").startswith(b"+0")  # the emulator refused nothing


def test_case5_the_qontrol_chain_is_checked_against_the_bench_file_and_read_in_one_round_trip():
    """Issue 21 case 5: the Qontrol module count and type were never checked against the chain (``NUP=0``,
    ``NUPALL?``), and 16 heater reads took 16 round trips where ``IALL?`` is one."""
    from pymeasure.test import expected_protocol

    from chil.bench import InstrumentError, QontrolQ8

    with expected_protocol(
        QontrolQ8, [("NUP=0", "OK"), ("NUPALL?", "Q8iv-00A1 : 0"), (None, "Q8b-00A2 : 1")], channels=16
    ) as q:
        with pytest.raises(InstrumentError, match=r"16 channels \(2 Q8iv modules\).*Q8b-00A2"):
            q.prepare()
    values = [f"{0.5 * k:.4f}" for k in range(16)]
    with expected_protocol(QontrolQ8, [("IALL?", values[0])] + [(None, v) for v in values[1:]], channels=16) as q:
        np.testing.assert_allclose(q.measure_currents_mA(["3", "15"]), [1.5, 7.5])
    chip, vb = local_chip(example_dict(EXAMPLES / "paper-bench.toml"))
    with chip:  # the emulated chain matches the bench file: connect succeeds
        assert len(chip.instruments["heaters"].chain()) == 2


# ---------------------------------------------------------------------------------- case 6
def _vb(data):
    config = parse_bench(data, source="e.toml")
    return VirtualBench(config, virtual_twin(config))


def test_case6_the_emulators_refuse_what_the_instruments_refuse():
    """Issue 21 case 6: the emulators accepted ``I0=nan`` and ``smua.source.leveli = nan`` (and a master-only
    setting on a slave head); the instruments refuse them."""
    q = _vb(example_dict(EXAMPLES / "paper-bench.toml"))
    assert q.handle("heaters", "I0=nan") == b"E11:00" and q.handle("heaters", "I0=inf") == b"E11:00"
    k = _vb(example_dict(EXAMPLES / "keithley-8164-bench.toml"))
    k.handle("smu", "smua.source.leveli = nan")
    assert float(k.handle("smu", "print(errorqueue.next())").split(b"\t")[0]) == -285
    assert k.handle("smu", "print(smua.source.leveli)") == b"0.00000e+00"
    k.handle("mainframe", ":SENS1:CHAN2:POW:ATIM 1e-3")
    assert k.handle("mainframe", ":SYST:ERR?").startswith(b"-221")
    b = _vb(small_bench_dict())
    b.handle("heaters", ":SOUR1:CURR NAN")
    assert b.handle("heaters", ":SYST:ERR?").startswith(b"-104")


def test_case6_the_emulators_accept_what_the_instruments_accept():
    """The calls the issue found refused (a sample; tests/bench/test_interop.py drives every client)."""
    k = _vb(example_dict(EXAMPLES / "keithley-8164-bench.toml"))
    for command in (
        "smua.source.limiti = 0.01",
        "smua.measure.autorangei = 1",
        "smua.source.autorangei=1",
        "smua.measure.i()",
    ):
        k.handle("smu", command)
    assert k.handle("smu", "print(errorqueue.count)") == b"0.00000e+00"
    for name, command in [
        ("k2400", ":MEASURE:VOLTAGE?"),
        ("k2400", ":SOURCE:CURRENT:RANGE:AUTO 1"),
        ("mainframe", "trig1:outp dis"),
        ("laser1", "sour0:wav:swe:star?"),
        ("laser1", "sour0:wav:swe:step?"),
        ("voa", ":INP1:ATT MAX"),
        ("voa", ":INP1:ATT? MAX"),
    ]:
        k.handle(name, command)
        assert k.handle(name, ":SYST:ERR?").startswith(b"+0"), (name, command)
    assert len(from_ieee_block(k.handle("mainframe", ":READ1:POW:ALL?"), "f", False)) == 2
    q = _vb(example_dict(EXAMPLES / "paper-bench.toml"))
    assert q.handle("heaters", "IVEC0=1,2,3") == b"OK"
    assert q.handle("heaters", "Iall?").split(b"\n")[:3] == [b"1.0000", b"2.0000", b"3.0000"]


def test_case6_the_virtual_bench_serves_instr_addresses_that_pyvisa_opens_with_its_defaults():
    """The virtual bench served raw ``::SOCKET`` only, while the example files name ``::INSTR``: a client with
    PyVISA's default terminations could not connect. Every instrument is now also served over HiSLIP."""
    pyvisa = pytest.importorskip("pyvisa")
    from chil.bench.server import VirtualBenchServer

    config = parse_bench(small_bench_dict(), source="t.toml")
    rm = pyvisa.ResourceManager("@py")
    with VirtualBenchServer(VirtualBench(config, virtual_twin(config))) as server:
        assert server.addresses["heaters"].endswith("::INSTR")  # the bench file names TCPIP::…::INSTR
        res = rm.open_resource(server.instr_addresses["heaters"])  # PyVISA's default terminations
        try:
            assert "B2902A" in res.query("*IDN?")
            res.write(":SOUR1:CURR 4")  # beyond the range: refused, the link stays up
            assert res.query(":SYST:ERR?").startswith("-222")
        finally:
            res.close()
            rm.close()


# ---------------------------------------------------------------------------------- issue 24, bench part
def test_the_run_log_is_per_run(tmp_path):
    """Issue 24: the bench's ``bench-run.json`` was overwritten by every run. A second run writes
    ``bench-run-2.json``; the first run's record is intact."""
    record = tmp_path / "bench-run.json"
    for k in range(2):
        chip, vb = local_chip(small_bench_dict(), record=record)
        with chip:
            chip.set_controls(np.array([[float(k + 1)], [0.0]]))
    first, second = json.loads(record.read_text()), json.loads((tmp_path / "bench-run-2.json").read_text())
    assert first["record"] == str(record) and second["record"] == str(tmp_path / "bench-run-2.json")
    assert [e for e in first["events"] if e["event"] == "connected"] != []
    assert first["counters"]["control_updates"] == 1 and second["counters"]["control_updates"] == 1
