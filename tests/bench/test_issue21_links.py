"""Issue 21, cases 2, 3 and 7: dropped and silent links, interrupted exchanges, errors that name the instrument.

The subprocess tests run ``chil bench-check`` (the CLI: exit codes, messages, the run record) against a
virtual bench served from this process; a run that hangs fails the test by its timeout instead of
hanging pytest.
"""

import json
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from benchfiles import local_chip, paper_bench_dict
from click.testing import CliRunner

from chil.bench import parse_bench
from chil.bench.server import VirtualBenchServer
from chil.bench.virtual import VirtualBench, virtual_twin
from chil.cli.bench_cmds import rewrite_addresses
from chil.cli.main import cli

pytest.importorskip("pyvisa_py")

#: Two rings on two B2902A sources (one channel each), one N7744C, one laser, one VOA.
TWO_SOURCES = """
name = "two sources"
[instruments.smu1]
driver = "keysight-b2900"
model = "B2902A"
address = "TCPIP::192.0.2.51::INSTR"
timeout_s = 0.5
[instruments.smu2]
driver = "keysight-b2900"
model = "B2902A"
address = "TCPIP::192.0.2.52::INSTR"
timeout_s = 0.5
[instruments.meter]
driver = "keysight-n7744c"
address = "TCPIP::192.0.2.1::INSTR"
[instruments.laser1]
driver = "keysight-n7776c"
address = "TCPIP::192.0.2.3::INSTR"
[instruments.voa]
driver = "keysight-n7764a"
address = "TCPIP::192.0.2.4::INSTR"
[heaters]
source = ["smu1", "smu2"]
channels = [["smu1:1"], ["smu2:1"]]
i_max_mA = 10.0
resistance_ohm = 380.0
total_power_mW = 1000.0
compliance_V = 6.0
ramp_step_mA = 1.0
settle_time_s = 0.0
[detector]
meter = "meter"
channels = [1, 2]
averaging_time_s = 0.001
range_dBm = 0
wavelength_nm = 1543.0
insertion_loss_dB = 20.0
[[inputs]]
laser = "laser1"
wavelength_nm = 1542.2
power_dBm = 10.0
voa = "voa"
voa_channel = 1
[spectrum]
input = 0
averaging_time_s = 0.0001
[safety]
record = "bench-run.json"
[virtual]
preset = "paper-4x4"
seed = 1
params = ["rows=2", "cols=1", "wavelengths_nm=1542.2", "radius_um=20.0"]
"""


def _served(tmp_path, text, faults, *, kind="socket"):
    """(server, virtual bench, bench file for the CLI) with the instruments of ``text`` served on 127.0.0.1."""
    import tomllib

    config = parse_bench(tomllib.loads(text), source="two.toml")
    vb = VirtualBench(config, virtual_twin(config), faults=faults)
    server = VirtualBenchServer(vb).start()
    addresses = server.socket_addresses if kind == "socket" else server.instr_addresses
    bench = tmp_path / "bench.toml"
    bench.write_text(rewrite_addresses(text, addresses))
    return server, vb, bench


def _cli(*args, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "chil.cli.main", *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


@pytest.mark.parametrize("kind", ["socket", "instr"])
def test_case2_a_dropped_link_is_a_named_error_and_the_other_source_still_reaches_zero(tmp_path, kind):
    """Issue 21 case 2: smu2's link drops mid-run. Before, pyvisa-py's ``clear()`` spun forever on the closed
    socket (``_discard_late_replies`` -> ``flush_read_buffer``), SIGTERM was ignored and no record written. Now:
    exit 4 within seconds, a LinkError naming smu2, its address and its bench-file table, smu1 at zero, the
    record written (status "error; safe state failed", smu2 unreachable)."""
    server, vb, bench = _served(tmp_path, TWO_SOURCES, ["drop-connection:smu2:25"], kind=kind)
    try:
        proc = _cli("bench-check", "--bench", str(bench), cwd=tmp_path)
        try:
            out, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail("bench-check hung on a dropped link")
    finally:
        server.stop()
    text = err.decode()
    assert proc.returncode == 4, text[-3000:]
    assert "Traceback" not in text and "smu2" in text and "[instruments.smu2]" in text
    assert server.socket_addresses["smu2"] in text or server.instr_addresses["smu2"] in text
    assert f"run record: {tmp_path / 'bench-run.json'}" in text or "run record: bench-run.json" in text
    assert vb.heater_currents_mA()[0, 0] == 0.0  # the other source reached zero
    record = json.loads((tmp_path / "bench-run.json").read_text())
    assert record["status"].startswith("error") and record["unreachable"] == ["smu2"]


def test_case2_sigterm_inside_a_blocked_read_is_honoured_at_once(tmp_path):
    """Issue 21 case 2: smu2 stops answering (link up, 30 s timeout) and SIGTERM arrives while chil waits for
    its reply. Before, the signal was deferred behind the I/O and the safe state waited out every timeout;
    now the read is interrupted, the safe state gives smu2 at most 1 s to resynchronise, brings smu1 to zero,
    and the run exits 130 with its record written and named."""
    text = TWO_SOURCES.replace("timeout_s = 0.5", "timeout_s = 30.0")
    server, vb, bench = _served(tmp_path, text, ["hang:smu2:25"])
    try:
        proc = _cli("bench-check", "--bench", str(bench), cwd=tmp_path)
        deadline = time.monotonic() + 60
        while "smu2" not in server.hung and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "smu2" in server.hung, proc.communicate(timeout=30)[1].decode()[-2000:]
        time.sleep(0.3)  # inside the read of a reply that never comes
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail("SIGTERM was not honoured inside a blocked read")
        elapsed = time.monotonic() - t0
    finally:
        server.stop()
    assert proc.returncode == 130, err.decode()[-2000:]
    assert elapsed < 15.0, elapsed  # not after smu2's 25 s hang and 30 s timeout (~3 s on a loaded machine)
    assert "run record:" in err.decode()
    record = json.loads((tmp_path / "bench-run.json").read_text())
    assert record["status"].startswith("interrupted (SIGTERM)")
    assert vb.heater_currents_mA()[0, 0] == 0.0


def test_case3_an_interrupt_in_a_query_is_an_interrupt_not_a_fault():
    """Issue 21 case 3: Ctrl-C / SIGTERM inside a Qontrol query during the one-ring calibration. Before, the
    tuning curve's ``finally: chip.set_controls(zeros)`` talked to the instrument while the interrupt unwound
    and read the interrupted query's late reply: exit 4 "expected OK after a set command, got '0.0000'". Now
    the interrupt propagates, every link resynchronises first and the heaters reach zero."""
    from chil.control.model.build import build_model

    chip, vb = local_chip(paper_bench_dict())
    with pytest.raises(KeyboardInterrupt):
        with chip:
            adapter = chip.instruments["heaters"].adapter
            read, count = adapter._read, [0]

            def interrupted_read(**kwargs):
                count[0] += 1
                if count[0] == 60:  # the reply stays pending, as when a signal cuts the read
                    raise KeyboardInterrupt
                return read(**kwargs)

            adapter._read = interrupted_read
            build_model(chip)
    assert count[0] >= 60
    np.testing.assert_allclose(vb.heater_currents_mA(), 0.0)
    assert vb.violations == []


def test_case3_a_late_reply_is_never_parsed_after_an_interrupted_exchange():
    """The driver level of case 3: a Qontrol query cut short leaves its reply pending; the next set
    resynchronises (``ID?``) and drops it instead of reading it as the set's answer."""
    chip, vb = local_chip(paper_bench_dict())
    with chip:
        q = chip.instruments["heaters"]
        q.write("I3?")  # the reply ('0.0000') is never read: an interrupted query
        q.mark_out_of_step()
        q.channel(3).current_mA = 1.0  # resynchronise, then I3=1.0 answered OK
        assert q.last_sync_dropped == 1
        assert vb.heater_currents_mA()[0, 3] == pytest.approx(1.0)


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize(
    "address, expect",
    [
        (lambda: f"TCPIP::127.0.0.1::{_free_port()}::SOCKET", "connection refused"),
        (lambda: "ASRL/dev/ttyNOPE::INSTR", "serial port cannot be opened"),
    ],
    ids=["closed-port", "no-serial-port"],
)
def test_case7_an_unreachable_instrument_is_named_exit_4(tmp_path, monkeypatch, address, expect):
    """Issue 21 case 7: a closed port said "[Errno 111] Connection refused" (no instrument, no address); a
    nonexistent serial port was a traceback, exit 1. Now both name the instrument, its address and its
    bench-file table, exit 4."""
    monkeypatch.chdir(tmp_path)
    addr = address()
    bench = tmp_path / "bench.toml"
    bench.write_text(TWO_SOURCES.replace("TCPIP::192.0.2.51::INSTR", addr))
    r = CliRunner().invoke(cli, ["bench-check", "--bench", str(bench), "--no-map"])
    assert r.exit_code == 4, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)
    assert "smu1" in r.output and addr in r.output and "[instruments.smu1]" in r.output and expect in r.output


@pytest.mark.parametrize("address", ["foo", "TCPIP::192.0.2.5::5025::INSTRX", "GPIB0::INTFC"])
def test_case7_a_malformed_resource_string_is_a_bad_file_exit_2(tmp_path, address):
    """A malformed resource string said "'read_termination' is not a valid attribute for type Resource" when
    opened; now the bench file is refused when loaded (exit 2), naming the table and field."""
    bench = tmp_path / "bench.toml"
    bench.write_text(TWO_SOURCES.replace("TCPIP::192.0.2.51::INSTR", address))
    r = CliRunner().invoke(cli, ["bench-check", "--bench", str(bench), "--no-map"])
    assert r.exit_code == 2, r.output
    assert "[instruments.smu1] address" in r.output and repr(address) in r.output


def test_case7_a_limit_above_the_source_range_names_the_ring_and_the_range():
    """``i_max_mA`` above a Q8iv's range got the generic "values must lie in [0.0, 24.0]"; now the message
    docs/bench.md shows."""
    d = paper_bench_dict()
    d["heaters"]["i_max_mA"] = 30.0
    with pytest.raises(ValueError, match=r"i_max_mA: ring \(0, 0\): 30.0 mA exceeds the range of heaters:0"):
        parse_bench(d, source="b.toml")
