"""A preparation that is reused: `chil calibrate` saves it whole, `chil program --prep FILE` starts from it with a
few readings that check the chip, re-aligns only the rings that moved, and `--targets FILE` programs many matrices
against one preparation, one record each."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from chil.cli.main import cli
from chil.records import load_program


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def prep(tmp_path_factory):
    path = tmp_path_factory.mktemp("prep") / "prep.json"
    r = invoke("calibrate", "--out", path)
    assert r.exit_code == 0, r.output
    return path


def _program(*args):
    r = invoke("program", "--json", *args)
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_a_chip_still_where_the_file_says_costs_a_few_readings(prep):
    fresh = _program()
    out = _program("--prep", prep)
    check = out["check"]
    assert check["moved"] == [] and not check["realigned"]
    assert check["counters"]["spectra"] == 0 and check["counters"]["readings"] == 4  # one reading per column
    (res,) = out["targets"]
    assert res["reached"] and res["calibration"]["readings"] == 4 and res["calibration"]["spectra"] == 0
    assert res["calibration"]["lab_time_s"] < fresh["calibration"]["lab_time_s"] / 10  # the point of saving it


def test_a_chip_that_moved_is_realigned(prep):
    out = _program("--prep", prep, "--param", "ambient_offset_K=1.0")
    check = out["check"]
    assert check["realigned"] and len(check["moved"]) == 16 and check["largest_change"] > 0.1
    assert check["still_off"] == [] and out["targets"][0]["reached"]
    assert check["counters"]["spectra"] == 4  # one spectrum per row: the drift compensation's one round
    assert "--param differs" in check["notes"][0]


def test_the_preparation_of_another_chip_is_refused(prep):
    r = invoke("program", "--prep", prep, "--seed", "3")
    assert r.exit_code == 2 and "saved on another twin (seed 0); this one has seed 3" in r.output
    r = invoke("program", "--prep", prep, "--plan", "auto")
    assert r.exit_code == 2 and "--prep holds the model and the plan" in r.output


def test_many_targets_against_one_preparation_one_record_each(tmp_path, prep):
    targets = np.random.default_rng(4).uniform(0.1, 0.85, (3, 4, 4))
    f = tmp_path / "targets.npy"
    np.save(f, targets)
    rec = tmp_path / "rec"
    out = _program("--prep", prep, "--targets", f, "--record", rec)
    assert len(out["targets"]) == 3 and all(t["reached"] for t in out["targets"])
    for k in range(3):
        res = load_program(rec / f"target-00{k}")
        assert np.allclose(res.target, targets[k]) and res.reached
    assert json.loads((rec / "run.json").read_text())["status"] == "REACHED"
    r = invoke("program", "--prep", prep, "--targets", f)  # a line per target for people
    assert r.exit_code == 0 and sum(line.startswith("target ") for line in r.output.splitlines()) == 3
