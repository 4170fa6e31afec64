"""Bench CLI: dry runs print SCPI; `chil virtual-bench` serves a bench that other commands use; `chil bench-check`
maps the wiring and reports a miswired channel."""

import json
import signal
import subprocess
import sys
import time

from benchfiles import EXAMPLE, EXAMPLES
from click.testing import CliRunner

from chil.cli.bench_cmds import rewrite_addresses
from chil.cli.main import cli


def test_rewrite_addresses_touches_only_named_tables():
    text = EXAMPLE.read_text()
    new = rewrite_addresses(text, {"meter": "TCPIP::127.0.0.1::5001::SOCKET"})
    assert 'address = "TCPIP::127.0.0.1::5001::SOCKET"' in new
    assert new.count("127.0.0.1") == 1 and len(new.splitlines()) == len(text.splitlines())


def test_program_dry_run_prints_scpi_and_programs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the run record goes to ./bench-run.json
    r = CliRunner().invoke(cli, ["program", "--bench", str(EXAMPLE), "--dry-run", "--json"])
    assert r.exit_code == 0, r.output[-2000:]
    assert "heaters> I15=" in r.output  # Qontrol channel 15: ring (3, 3)
    assert "meter> :SENS1:FUNC:RES?" in r.output and "meter> :READ:POW:ALL?" in r.output
    result = json.loads(r.output[r.output.index("{\n") :])
    assert result["bits"] >= 9.0
    assert json.loads((tmp_path / "bench-run.json").read_text())["status"] == "ok"


def test_bad_bench_file_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace("ramp_step_mA = 1.0", "ramp_step_mA = -1.0"))
    r = CliRunner().invoke(cli, ["bench-check", "--bench", str(bad)])
    assert r.exit_code == 2 and "[heaters] ramp_step_mA" in r.output


def test_bench_check_maps_the_wiring(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["bench-check", "--bench", str(EXAMPLES / "keithley-8164-bench.toml"), "--dry-run"])
    assert r.exit_code == 0, r.output[-3000:]
    assert "wiring: every heater heats its ring and every meter channel sees its row (4 rings)" in r.output


def test_bench_check_reports_a_miswired_heater_and_meter(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (EXAMPLES / "keithley-8164-bench.toml").read_text()
    bench = tmp_path / "swapped.toml"
    bench.write_text(
        text.replace("seed = 3", 'seed = 3\nfaults = ["swap:smu:1a,smu:1b", "swap:mainframe:1.1,mainframe:1.2"]')
    )
    r = CliRunner().invoke(cli, ["bench-check", "--bench", str(bench), "--dry-run"])
    assert r.exit_code == 4, r.output[-3000:]
    assert "miswired: meter channel mainframe:1.1 (row 0) sees the light of row 1" in r.output
    assert "miswired: heater channel smu:1a (ring (0, 0)) heats ring (1, 1)" in r.output
    record = json.loads((tmp_path / "bench-run.json").read_text())
    assert record["wiring"]["ok"] is False and record["heater_currents_mA"] == [[0.0, 0.0], [0.0, 0.0]]


def test_virtual_bench_command_serves_a_usable_bench(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    written = tmp_path / "vb.toml"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "chil.cli.main",
            "virtual-bench",
            "--config",
            str(EXAMPLE),
            "--duration",
            "60",
            "--write-bench",
            str(written),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 30
        while not written.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert written.exists(), proc.stdout.read().decode() if proc.poll() is not None else "server did not start"
        r = CliRunner().invoke(cli, ["bench-check", "--bench", str(written), "--no-map"])
        assert r.exit_code == 0, r.output
        assert "N7744C,VIRTUAL" in r.output and "Q8iv" in r.output and "no instrument errors" in r.output
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert b"limit violations: 0" in out


def test_calibrate_on_the_bench_saves_the_preparation_and_a_model(tmp_path, monkeypatch):
    from chil.control import OneRingModel

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(
        cli, ["calibrate", "--bench", str(EXAMPLE), "--dry-run", "--out", "prep.json", "--model-out", "model.json"]
    )
    assert r.exit_code == 0, r.output[-2000:]
    prep = json.loads((tmp_path / "prep.json").read_text())
    assert prep["identity"]["bench"] == str(EXAMPLE) and prep["check"]["temperature_offset_K"] is None  # no sensor
    model = OneRingModel.load(tmp_path / "model.json")
    assert model.ring[1] == 3 and 0.015 < model.gamma_nm_per_mA2 < 0.035  # a last-column ring
    assert "laser1> sour0:wav:swe 1" in r.output
