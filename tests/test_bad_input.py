"""Bad input: every case gives a message that names what was wrong, where, and what is allowed."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from chil.cli.main import cli
from chil.records import RunRecord


def _chil(*args):
    return CliRunner().invoke(cli, list(args))


# Bad targets and options given to the Python API: tests/control/test_program.py.


# ---------------------------------------------------------------------- files through the CLI
def test_target_file_wrong_shape(tmp_path):
    f = tmp_path / "t.npy"
    np.save(f, np.full((2, 2), 0.5))
    r = _chil("program", "--target", str(f))
    assert r.exit_code == 2
    assert f"target file {f}: shape (2, 2) does not match the bank (4, 4)" in r.output


def test_target_file_nan_and_range(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("\n".join(",".join(["0.5"] * 4) for _ in range(3)) + "\n0.5,nan,0.5,0.5\n")
    r = _chil("program", "--target", str(f))
    assert r.exit_code == 2 and f"target file {f}: contains NaN or inf" in r.output
    g = tmp_path / "t.json"
    g.write_text(json.dumps([[0.5, 0.5, 0.5, 1.5]] * 4))
    r = _chil("program", "--target", str(g))
    assert r.exit_code == 2 and "weights must lie in [0, 1], got [0.5, 1.5]" in r.output


def test_target_file_malformed(tmp_path):
    g = tmp_path / "t.json"
    g.write_text("[[0.5, 0.5], [0.5]]")
    r = _chil("program", "--target", str(g))
    assert r.exit_code == 2 and f"target file {g}: not a numeric (rows, cols) array" in r.output
    assert "expected a 4 x 4 array of weights in [0, 1]" in r.output
    h = tmp_path / "t.txt"
    h.write_text("0.5")
    r = _chil("program", "--target", str(h))
    assert r.exit_code == 2 and "unsupported extension '.txt'; use .npy, .csv or .json" in r.output


def test_model_file_malformed(tmp_path):
    f = tmp_path / "m.json"
    f.write_text("{not json")
    r = _chil("program", "--model", str(f))
    assert r.exit_code == 2 and f"{f}: not valid JSON" in r.output
    f.write_text(json.dumps({"schema": "something-else"}))
    r = _chil("program", "--model", str(f))
    assert r.exit_code == 2 and '"schema": "chil.one-ring-model/1"' in r.output
    f.write_text(json.dumps({"schema": "chil.one-ring-model/1", "gamma_nm_per_mA2": 0.02}))
    r = _chil("program", "--model", str(f))
    assert r.exit_code == 2 and "missing field(s) g_min_per_mA2, g_max_per_mA2" in r.output
    f.write_text(
        json.dumps(
            {"schema": "chil.one-ring-model/1", "gamma_nm_per_mA2": -1, "g_min_per_mA2": 0.02, "g_max_per_mA2": 0.2}
        )
    )
    r = _chil("program", "--model", str(f))
    assert r.exit_code == 2 and "gamma_nm_per_mA2 must be a positive finite number, got -1" in r.output
    f.write_text(
        json.dumps(
            {
                "schema": "chil.one-ring-model/1",
                "gamma_nm_per_mA2": 0.02,
                "g_min_per_mA2": 0.02,
                "g_max_per_mA2": 0.2,
                "ring": "0,3",
            }
        )
    )
    r = _chil("program", "--model", str(f))
    assert r.exit_code == 2 and "model field ring must be [row, col] (two integers >= 0), got '0,3'" in r.output
    r = _chil("program", "--model", str(tmp_path / "missing.json"))
    assert r.exit_code == 2 and "does not exist; create one with `chil calibrate" in r.output


def test_unknown_preset():
    r = _chil("params", "--preset", "paper-4x5")
    assert r.exit_code == 2 and "unknown preset 'paper-4x5'; allowed: paper-4x4" in r.output
    assert "Did you mean paper-4x4" in r.output


@pytest.mark.parametrize(
    "param, expected",
    [
        ("q_loaded", "expected NAME=VALUE, e.g. --param crosstalk_scale=1.5"),
        ("q_loadd=1e4", "unknown parameter 'q_loadd'. Did you mean q_loaded"),
        ("q_loaded=big", "q_loaded expects float in no unit, got 'big'"),
        ("q_loaded=-5", "parameter q_loaded = -5.0  is outside the allowed range [100.0, 1000000.0]"),
        ("i_max_mA=nan", "parameter i_max_mA must be finite"),
        ("rows=2.5", "rows expects int"),
        ("wavelengths_nm=1542,1543", "wavelengths_nm has 2 entries but cols = 4; give one per column"),
    ],
)
def test_nonsensical_param(param, expected):
    r = _chil("params", "--param", param)
    assert r.exit_code == 2, r.output
    assert expected in r.output


def test_resume_bad_records(tmp_path):
    r = _chil("resume", str(tmp_path))
    assert r.exit_code == 2 and "no run record here" in r.output
    (tmp_path / "run.json").write_text("{]")
    r = _chil("resume", str(tmp_path))
    assert r.exit_code == 2 and f"{tmp_path / 'run.json'}: not valid JSON" in r.output
    RunRecord.create(tmp_path, command="demo", config={})
    r = _chil("resume", str(tmp_path))
    assert r.exit_code == 2 and "field 'command' is 'demo', which cannot be resumed; resumable commands:" in r.output
    RunRecord.create(tmp_path, command="program", config={})
    r = _chil("resume", str(tmp_path))
    assert r.exit_code == 2 and "field 'config' has no 'cli' options to run 'program' again" in r.output
    (tmp_path / "run.json").write_text(json.dumps({"schema": "chil.run/1", "command": "faults"}))
    r = _chil("resume", str(tmp_path))
    assert r.exit_code == 2 and "field 'config' is missing or not a dict" in r.output
