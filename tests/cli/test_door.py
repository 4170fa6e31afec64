"""Every value checked at the door: each bad value of issue 24's list exits 2 with a message naming the option (or
the file and field), the value and what is allowed -- before any lab time, and without a traceback or a folder."""

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from chil.cli.main import cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from benchfiles import EXAMPLE  # noqa: E402

SWEEP = ["sweep", "--param", "fab_resonance_sigma_nm", "--chips", "1", "--trials", "1", "--scheduler", "serial"]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def refused(r, *words):
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit)
    for w in words:
        assert w in r.output, r.output


@pytest.mark.parametrize(
    "values, words",
    [
        ("", ["--values", "expected at least 1"]),
        ("nan", ["--values", "'nan'", "finite"]),
        ("-1", ["--values", "fab_resonance_sigma_nm = -1 is outside the allowed range [0, 2] (nm)"]),
        ("0.1,inf", ["--values", "'inf'"]),
        ("1+2j", ["--values", "complex"]),
    ],
)
def test_sweep_values_outside_physics(tmp_path, values, words):
    out = tmp_path / "sweep"
    refused(invoke(*SWEEP, "--values", values, "--out", out), *words)
    assert not out.exists()  # no folder with a new CSV beside an old figure


def test_sweep_scheduler_that_does_not_answer(tmp_path):
    t0 = time.monotonic()
    r = invoke(
        *SWEEP,
        "--values",
        "0.1",
        "--scheduler",
        "tcp://127.0.0.1:1",
        "--scheduler-timeout",
        "2",
        "--out",
        tmp_path / "s",
    )
    refused(r, "--scheduler", "no Dask scheduler answers at tcp://127.0.0.1:1", "--scheduler local")
    assert time.monotonic() - t0 < 30  # it was 33 s and a traceback
    refused(invoke(*SWEEP, "--values", "0.1", "--scheduler", "somewhere", "--out", tmp_path / "s"), "tcp://HOST:PORT")


def test_sweep_table_refuses_nan_and_a_corrupt_sweep_csv(tmp_path):
    refused(invoke("sweep-table", "--records", f"a={tmp_path}", "--yield-bits", "nan"), "--yield-bits", "finite")
    (tmp_path / "sweep.csv").write_bytes(b'\x00\xff garbage,\n1,2,3\n"unterminated')
    refused(invoke("sweep-table", "--records", f"a={tmp_path}"), f"{tmp_path / 'sweep.csv'}")
    (tmp_path / "sweep.csv").write_text("name,value,chip\nx,1,0\n")
    refused(invoke("sweep-table", "--records", f"a={tmp_path}"), "column(s) rows, cols, true_bits missing")
    (tmp_path / "sweep.csv").write_text("name,value,chip,rows,cols,true_bits\nx,abc,0,4,4,9.5\n")
    refused(invoke("sweep-table", "--records", f"a={tmp_path}"), "column 'value' must hold numbers")


@pytest.mark.parametrize(
    "args, words",
    [
        (["compare", "--out", "{tmp}/c", "--temperatures=-100"], ["--temperatures", "[-30, 30] K"]),
        (["compare", "--out", "{tmp}/c", "--temperatures", "nan"], ["--temperatures", "finite"]),
        (["track", "--threshold-bits", "nan", "--out", "{tmp}/t"], ["--threshold-bits", "finite"]),
        (["track", "--stop-bits", "inf", "--out", "{tmp}/t"], ["--stop-bits", "inf"]),
        (["track", "--duration", "nan", "--out", "{tmp}/t"], ["--duration", "finite"]),
        (["track", "--profile", "ramp:nan/min", "--out", "{tmp}/t"], ["the ramp rate must be a finite number"]),
        (["track", "--profile", "constant:-500", "--out", "{tmp}/t"], ["[-50, 50] K"]),
        (["study", "fig2i-causes", "--set", "variants=nosuch", "--out", "{tmp}"], ["variants 'nosuch' is not one of"]),
        (["study", "peer-tuning", "--set", "targets=-3", "--out", "{tmp}"], ["targets must be a finite number"]),
        (["study", "monitor-on-off", "--set", "methods=nosuch", "--out", "{tmp}"], ["methods 'nosuch'"]),
        (["reproduce", "figs3", "--out", "{tmp}/f", "--delta-T", "nan"], ["--delta-T", "finite"]),
        (["reproduce", "figs3", "--out", "{tmp}/f", "--target", "1.5"], ["--target"]),
        (["reproduce", "fig4", "--out", "{tmp}/f", "--entries", "1,nan"], ["--entries", "LOW < HIGH"]),
        (["reproduce", "fig4", "--out", "{tmp}/f", "--sizes", "0"], ["--sizes"]),
        (["reproduce", "fig5", "--out", "{tmp}/f", "--ramp", "inf"], ["--ramp", "K/s"]),
        (["reproduce", "fig2", "--out", "{tmp}/f", "--seed", "-1"], ["--seed"]),
        (["plan", "--target-range", "0.9,0.1"], ["--target-range", "LOW < HIGH"]),
        (["plan", "--target-range", "nan,1"], ["--target-range"]),
        (["program", "--target-bits", "nan"], ["--target-bits", "finite"]),
        (["calibrate", "--ring", "-1,3", "--out", "{tmp}/p.json"], ["--ring", "not on this 4 x 4 bank"]),
        (["program", "--max-lab-time", "inf"], ["--max-lab-time"]),
        (["virtual-bench", "--config", str(EXAMPLE), "--duration", "nan"], ["--duration"]),
        (["virtual-bench", "--config", str(EXAMPLE), "--fault", "open-heater:nosuch:3"], ["'nosuch'", "[instruments]"]),
        (["-v", "--log-file", "{tmp}/nofolder/x.log", "params"], ["--log-file", "cannot be written"]),
    ],
)
def test_options_outside_physics(tmp_path, args, words):
    refused(invoke(*[a.format(tmp=tmp_path) for a in args]), *words)
    assert not [p for p in tmp_path.rglob("*") if p.name not in ("nofolder",)]  # nothing written


def test_complex_targets_are_refused(tmp_path):
    f = tmp_path / "t.npy"
    np.save(f, np.full((4, 4), 0.5 + 0.1j))
    refused(invoke("program", "--target", f), f"target file {f}: complex weights are refused")
    refused(invoke("program", "--targets", f), f"targets file {f}: complex weights are refused")


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    r = invoke("plan", "--out", out)
    assert r.exit_code == 0, r.output
    return out


def test_a_plan_wavelength_outside_the_lasers_range_exits_2_naming_file_and_field(tmp_path, plan_file, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a bench run would write its run log here
    d = json.loads(plan_file.read_text())
    d["wavelengths_nm"][0] = 1400.0  # the twin's lasers tune over 1480-1640 nm, the bench file's less
    bad = tmp_path / "bad-plan.json"
    bad.write_text(json.dumps(d))
    r = invoke("program", "--plan", bad)
    refused(r, f"{bad}: wavelengths_nm[0] = 1400.0000 nm is outside laser 0's tuning range")
    r = invoke("program", "--bench", EXAMPLE, "--dry-run", "--plan", bad)
    refused(r, f"{bad}: wavelengths_nm[0]", "[1541.5000, 1542.6000] nm")  # the bench file's range (was exit 4)
    assert not list(tmp_path.glob("bench-run*.json"))  # refused before anything was connected


def test_an_instrument_that_does_not_answer_is_named_with_its_address(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the bench's run log of the failed connection goes here
    text = EXAMPLE.read_text().replace(
        'address = "TCPIP::192.168.1.20::INSTR"', 'address = "TCPIP::127.0.0.1::1::SOCKET"'
    )
    bench = tmp_path / "bench.toml"
    bench.write_text(text)
    r = invoke("program", "--bench", bench, "--json")
    assert r.exit_code == 4, r.output
    assert "meter" in r.output and "127.0.0.1" in r.output and "Traceback" not in r.output
