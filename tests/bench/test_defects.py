"""One test per defect 1-9 of issue 12 (the bench, safe and right on real instruments).

Each test runs BenchChip on the virtual bench in this process (the dry-run adapter logs every
message as ``instrument> message``) or over loopback sockets, and checks the behaviour or the
exact command stream the issue asks for. They only use interfaces that existed before the
change (``parse_bench``, ``BenchChip.dry_run``, ``VirtualBench``, ``VirtualBenchServer``), so each
can be run against the earlier code; where a test needs a bench-file field or driver that did
not exist, it says so.
"""

import io
import json
import re
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from chil.bench import BenchChip, parse_bench
from chil.bench.virtual import VirtualBench, virtual_twin

SMALL = {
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
    "spectrum": {"input": 0, "averaging_time_s": 0.0001},
    "safety": {"on_error": "zero", "on_close": "zero"},
    "virtual": {
        "preset": "paper-4x4",
        "seed": 1,
        "params": ["rows=2", "cols=1", "wavelengths_nm=1542.2", "radius_um=20.0"],
    },
}
GRID = np.arange(1540.7, 1543.0, 0.002)


def _bench(edit=None):
    data = json.loads(json.dumps(SMALL))
    if edit is not None:
        edit(data)
    config = parse_bench(data, source="defect-bench.toml")
    return config, VirtualBench(config, virtual_twin(config))


def _chip(edit=None):
    config, vb = _bench(edit)
    log = io.StringIO()
    return BenchChip.dry_run(config, bench=vb, stream=log), vb, log


def _messages(log, name):
    return [line.split("> ", 1)[1] for line in log.getvalue().splitlines() if line.startswith(f"{name}> ")]


# ---------------------------------------------------------------------------------- safety (1-3)
def test_defect1_heater_found_above_its_limit_is_ramped_down():
    """A Qontrol Q8iv channel (24 mA full scale) left at 20 mA on a 10 mA ring: every step down is allowed
    from the read-back, so connect ramps it to zero and succeeds - and since issue 21 the largest step counts
    every change of the current (the compliance used to be set first: 20 mA -> 15.8 mA in one message).
    (Needs the qontrol driver and the ``[virtual] faults`` field, both new.)"""

    def edit(d):
        d["instruments"]["heaters"] = {"driver": "qontrol-q8iv", "channels": 8, "address": "ASRL1::INSTR"}
        d["heaters"]["channels"] = [[0], [1]]
        d["virtual"]["faults"] = ["heater-above-limit:heaters:0=20"]

    chip, vb, log = _chip(edit)
    assert vb.heater_currents_mA()[0, 0] == pytest.approx(20.0)
    with chip:
        np.testing.assert_allclose(vb.heater_currents_mA(), 0.0, atol=1e-9)
        assert any("above their limits" in e["event"] for e in chip.run_record()["events"])
    assert vb.violations == [] and vb.max_step_mA <= 1.0 + 1e-9


def test_defect2_a_driver_write_above_the_ring_limit_is_refused_before_it_is_sent():
    chip, vb, log = _chip()
    with chip:
        before = len(_messages(log, "heaters"))
        with pytest.raises(ValueError):
            chip.source.channel(1).current_mA = 60.0  # ring limit 10 mA, source range 3030 mA
        assert len(_messages(log, "heaters")) == before  # nothing was sent
    assert vb.violations == []


def test_defect2_close_ramps_down_from_what_the_source_reads_back():
    """A current set behind chil's back (9.9 mA on ring (1, 0), which chil left at 0) is ramped to zero on
    close (on_close = "zero"), in steps of at most ramp_step_mA."""
    chip, vb, log = _chip()
    with chip:
        chip.set_controls(np.array([[4.0], [0.0]]))
        vb.handle("heaters", ":SOUR2:CURR 0.0099")
        start = len(_messages(log, "heaters"))
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0, atol=1e-9)
    steps = [
        float(m.split()[1])
        for m in _messages(log, "heaters")[start:]
        if re.match(r":SOUR(CE)?2:CURR", m) and not m.endswith("?")
    ]
    assert len(steps) >= 10 and np.all(np.abs(np.diff([9.9e-3] + steps)) <= 1e-3 + 1e-12)


def test_defect2_outputs_and_lasers_off_on_close():
    """``[safety] outputs_off`` / ``lasers_off`` (new fields): relays open and lasers off after the ramp."""
    chip, vb, log = _chip(lambda d: d["safety"].update(outputs_off=True, lasers_off=True))
    with chip:
        chip.set_controls(np.array([[4.0], [9.0]]))
    assert vb.handle("heaters", ":OUTP1?") == b"0" and vb.handle("heaters", ":OUTP2?") == b"0"
    assert vb.handle("laser1", "SOUR0:POW:STAT?") == b"0"
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0, atol=1e-9)


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP"])
def test_defect2_sigterm_and_sighup_are_handled_like_ctrl_c(tmp_path, signame):
    record = tmp_path / "run.json"
    data = json.loads(json.dumps(SMALL))
    data["safety"]["record"] = str(record)
    script = textwrap.dedent(f"""
        import io, json, os, signal, sys, time
        import numpy as np
        from chil.bench import BenchChip, parse_bench
        from chil.bench.virtual import VirtualBench, virtual_twin
        config = parse_bench(json.loads(sys.argv[1]), source="t.toml")
        vb = VirtualBench(config, virtual_twin(config))
        with BenchChip.dry_run(config, bench=vb, stream=io.StringIO()) as chip:
            chip.set_controls(np.array([[49.0], [25.0]]))
            os.kill(os.getpid(), signal.{signame})
            time.sleep(5)
        """)
    proc = subprocess.run([sys.executable, "-c", script, json.dumps(data)], capture_output=True, timeout=120)
    assert proc.returncode != 0 and record.exists(), proc.stderr.decode()[-2000:]
    rec = json.loads(record.read_text())
    assert rec["status"].startswith("interrupted") and signame in rec["status"]
    assert rec["heater_currents_mA"] == [[0.0], [0.0]]


def test_defect3_a_heater_in_compliance_is_a_fault_naming_its_ring():
    """Compliance lowered behind chil's back on channel 2 (ring (1, 0)): the next update is refused as a fault."""
    chip, vb, log = _chip()
    with pytest.raises(RuntimeError, match=r"ring \(1, 0\)"):
        with chip:
            chip.set_controls(np.array([[4.0], [4.0]]))
            vb.handle("heaters", ":SENS2:VOLT:PROT 0.2")  # 0.2 V / 380 ohm = 0.53 mA
            chip.set_controls(np.array([[4.0], [9.0]]))
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0, atol=1e-9)


# ---------------------------------------------------------------------------------- read paths (4-7)
def test_defect4_every_reading_triggers_every_row_with_continuous_triggering_off():
    chip, vb, log = _chip()
    with chip:
        start = len(_messages(log, "meter"))
        chip.measure(np.array([1.0]))
        reading = _messages(log, "meter")[start:]
    setup = _messages(log, "meter")[:start]
    for port in (1, 2):  # trigger state set explicitly before any reading
        assert any(re.fullmatch(rf":INIT(IATE)?{port}(:CHAN(NEL)?1)?:CONT(INUOUS)? (0|OFF)", m, re.I) for m in setup)
    assert reading == [":READ:POW:ALL?"] or all(f":INIT{p}" in " ".join(reading).upper() for p in (1, 2))
    assert not any(re.match(r":INIT(IATE)?(:IMM(EDIATE)?)?$", m, re.I) for m in reading)  # no slot-less INIT


def test_defect5_every_port_is_configured_before_logging_starts_on_any():
    chip, vb, log = _chip()
    with chip:
        start = len(_messages(log, "meter"))
        chip.read_spectrum(0, GRID)
        sweep = _messages(log, "meter")[start:]
    first_start = next(k for k, m in enumerate(sweep) if re.search(r"FUNC(TION)?:STAT(E)? LOGG(ING)?,STAR", m, re.I))
    before = " ".join(sweep[:first_start]).upper()
    for port in (1, 2, 3, 4):  # all four ports of the N7744C share averaging time and sample count
        assert re.search(rf":SENS(E)?{port}:FUNC(TION)?:PAR(AMETER)?:LOGG(ING)? ", before), port
        assert re.search(rf":TRIG(GER)?{port}:INP(UT)? SME", before), port


def _nm_per_s(message):
    m = re.search(r"SPE(ED)?\s+([0-9.eE+-]+)\s*(NM/S)?", message, re.I)
    v = float(m.group(2))
    return v if m.group(3) else v * 1e9


def test_defect6_the_sweep_speed_is_one_the_laser_accepts():
    chip, vb, log = _chip()
    with chip:
        chip.read_spectrum(0, GRID)
    speeds = [_nm_per_s(m) for m in _messages(log, "laser1") if re.search(r"SWE(EP)?:SPE", m, re.I)]
    assert speeds and all(min(abs(s - a) for a in (0.5, 1, 50, 80, 200)) < 1e-9 for s in speeds), speeds


def test_defect6_a_sweep_beyond_100001_triggers_is_refused_before_anything_is_sent():
    chip, vb, log = _chip()
    with chip:
        start = len(_messages(log, "laser1"))
        with pytest.raises(ValueError, match="100001|100 001|trigger"):
            chip.read_spectrum(0, 1540.0 + 0.0002 * np.arange(100_002))
        assert not any("SWE" in m.upper() for m in _messages(log, "laser1")[start:])


def test_defect7_voas_and_the_laser_settle_before_the_next_reading():
    chip, vb, log = _chip()
    with chip:
        chip.read_spectrum(0, GRID)
        chip.measure(np.array([0.5]))
    lines = [line for line in log.getvalue().splitlines() if line.startswith(("voa> ", "laser1> ", "meter> "))]
    for k, line in enumerate(lines):
        if re.match(r"voa> :(INP(UT)?1:ATT|OUTP(UT)?1(:STAT(E)?)? )", line, re.I):  # a VOA change ...
            rest = lines[k + 1 :]
            nxt = next((m for m in rest if m.startswith("meter> ") and ("READ" in m or "INIT" in m)), None)
            if nxt is not None:  # ... is followed by *OPC? on the VOA before the next reading
                assert "voa> *OPC?" in rest[: rest.index(nxt)], line
    back = [k for k, line in enumerate(lines) if abs(_wavelength_nm(line) - 1542.2) < 1e-6]
    assert back and all("laser1> *OPC?" in lines[k + 1 : k + 3] for k in back)  # the laser back on its channel, settled


def _wavelength_nm(line):
    """The wavelength a ``laser1> ...:WAVelength <value>`` line sets, nm (NaN for other lines)."""
    m = re.match(r"laser1> :?SOUR(CE)?0:WAV(ELENGTH)?(:CW)? ([0-9.eE+-]+)\s*(NM)?$", line, re.I)
    if m is None:
        return float("nan")
    v = float(m.group(4))
    return v if m.group(5) else v * 1e9


# ---------------------------------------------------------------------------------- virtual bench (8-9)
def test_defect8_a_query_that_broke_the_emulator_keeps_the_connection():
    """``:MEASure:CURRent? (@1)`` once raised a TypeError inside the emulator and killed the connection thread."""
    from chil.bench.virtual import VirtualBenchServer

    config, vb = _bench()
    with VirtualBenchServer(vb) as server:
        port = int(server.socket_addresses["heaters"].split("::")[2])
        with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
            f = s.makefile("rwb")
            f.write(b":MEASure:CURRent? (@1)\n*IDN?\n")
            f.flush()
            replies = [f.readline().strip() for _ in range(2)]
    assert float(replies[0]) == 0.0  # output off: no current
    assert b"B2902A" in replies[1]


@pytest.mark.parametrize(
    "name, commands, query, expect",
    [
        ("heaters", [":SOUR1:FUNC:MODE CURR;:SOUR1:CURR 0.001"], ":SOUR1:CURR?", 1e-3),  # ; chain
        ("heaters", [":SOUR1:CURR:LEV 0.002"], ":SOUR1:CURR?", 2e-3),  # optional node [:LEVel]
        ("meter", [":SENS1:CHAN1:POW:ATIM 0.01"], ":SENS1:POW:ATIM?", 1e-2),  # optional [:CHANnel1]
        ("voa", [":INP1:ATT 3", "*RST"], ":INP1:ATT?", 0.0),  # *RST resets
    ],
)
def test_defect9_emulators_accept_what_instruments_accept(name, commands, query, expect):
    config, vb = _bench()
    for c in commands:
        vb.handle(name, c)
    assert vb.handle(name, ":SYST:ERR?").startswith(b"+0")
    assert float(vb.handle(name, query).split(b";")[-1]) == pytest.approx(expect)


def test_defect9_init_of_one_slot_triggers_only_that_slot():
    config, vb = _bench()
    for port in (1, 2):
        vb.handle("meter", f":INIT{port}:CONT 0")
        vb.handle("meter", f":SENS{port}:POW:UNIT 1")
    vb.handle("laser1", "SOUR0:POW:STAT 1")
    vb.handle("voa", ":OUTP1:STAT 1")
    vb.handle("meter", ":INIT:IMM")  # no suffix: port 1
    p1, p2 = float(vb.handle("meter", ":FETC1:POW?")), float(vb.handle("meter", ":FETC2:POW?"))
    assert p1 > 0 and p2 == 0.0


def test_defect9_error_queue_overflows_with_350():
    config, vb = _bench()
    for _ in range(200):
        vb.handle("meter", ":BOGus")
    errors = []
    while not (e := vb.handle("meter", ":SYST:ERR?")).startswith(b"+0"):
        errors.append(e)
        assert len(errors) < 200
    assert errors[-1].startswith(b"-350") and errors[0].startswith(b"-113")


def test_defect9_a_locked_laser_refuses_to_switch_on():
    config, vb = _bench()
    vb.handle("laser1", ":LOCK 1,1234")
    assert vb.handle("laser1", ":LOCK?") == b"1"
    vb.handle("laser1", "SOUR0:POW:STAT 1")
    assert vb.handle("laser1", "SOUR0:POW:STAT?") == b"0"
    assert vb.handle("laser1", ":SYST:ERR?").startswith(b"-221")
