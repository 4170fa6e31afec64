"""CLI smoke tests (click's runner): JSON is parsed and checked, errors have messages and codes."""

import json

import numpy as np
from click.testing import CliRunner

from chil.cli.main import cli


def run(*args):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_program_json_has_the_documented_fields():
    r = run("program", "--seed", "2", "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    from chil.cli.chips import REPORT_KEYS
    from chil.control import DEFAULT_METHOD

    assert tuple(out) == REPORT_KEYS
    assert out["method"] == DEFAULT_METHOD and out["bits"] > 9 and out["reached"] and out["outcome"] == "REACHED"
    prog, cal = out["programming"], out["calibration"]  # programming and calibration apart, raw readings apart
    assert prog["readings"] > 10 and prog["raw_readings"] >= prog["readings"] and cal["spectra"] > 0
    assert out["lab_time_s"] == prog["lab_time_s"] + cal["lab_time_s"]


def test_program_lut_json():
    r = run("program", "--method", "lut", "--seed", "2", "--json")
    out = json.loads(r.output)
    assert out["method"] == "lut" and out["bits"] < 4 and not out["reached"] and r.exit_code == 3


def test_program_with_target_file_and_param(tmp_path):
    t = tmp_path / "t.json"
    t.write_text(json.dumps(np.full((2, 2), 0.4).tolist()))
    r = run(
        "program", "--rows", "2", "--cols", "2", "--target", str(t), "--param", "relative_power_noise=0.001", "--json"
    )
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)["bits"] > 9


def test_bad_input_exits_2_with_a_message(tmp_path):
    r = run("program", "--param", "nonsense=3")
    assert r.exit_code == 2 and "unknown parameter 'nonsense'" in r.output
    t = tmp_path / "t.json"
    t.write_text("[[0.5, 0.5]]")
    r = run("program", "--target", str(t))
    assert r.exit_code == 2 and "does not match the bank (4, 4)" in r.output


def test_params_lists_units_and_sources():
    r = run("params")
    assert r.exit_code == 0
    assert "gamma_nm_per_mA2" in r.output and "nm/mA^2" in r.output and "[paper]" in r.output


def test_calibrate_writes_the_preparation_and_a_model(tmp_path):
    out, model = tmp_path / "prep.json", tmp_path / "m.json"
    r = run("calibrate", "--out", str(out), "--model-out", str(model))
    assert r.exit_code == 0, r.output
    prep = json.loads(out.read_text())
    assert prep["schema"] == "chil.session/1" and json.loads(model.read_text())["schema"] == "chil.one-ring-model/1"
    assert prep["model"] == json.loads(model.read_text())  # the same model, in the preparation and alone
    assert prep["identity"]["twin"]["seed"] == 0 and prep["created_utc"]  # which chip, and when
    assert abs(prep["check"]["temperature_offset_K"]) < 0.01 and len(prep["check"]["weights"]) == 4  # K: wander only


def test_demo_writes_figure_and_record(tmp_path):
    r = run("demo", "--out", str(tmp_path))
    assert r.exit_code == 0, r.output
    rec = json.loads((tmp_path / "demo.json").read_text())
    fast, chil, lut = rec["records"]
    assert [fast["method"], chil["method"], lut["method"]] == ["chil-fast", "chil", "lut"]
    assert fast["bits"] > 9 and chil["bits"] > 8.5 > 3 > lut["bits"]
    assert fast["iterations_to_9bit"] < chil["iterations_to_9bit"]
    assert (tmp_path / "demo.png").stat().st_size > 10_000


def test_calibrate_brings_up_a_chip_whose_model_ring_cannot_be_characterised(tmp_path):
    """On this chip the default ring's resonance never reaches its laser (`chil calibrate` raised): the preparation
    brings the chip up and saves the whole preparation, and with --model-out the model it trusts."""
    from chil import Session
    from chil.twin import make_twin, paper_4x4

    prep, model = tmp_path / "prep.json", tmp_path / "m.json"
    args = ("--param", "fab_resonance_sigma_nm=0.6", "--seed", "7")
    r = run("calibrate", *args, "--out", str(prep), "--model-out", str(model))
    assert r.exit_code == 0, r.output
    assert "check: bring-up auto" in r.output and "did not reach its laser" in r.output
    loaded = Session.load(prep, make_twin(paper_4x4(fab_resonance_sigma_nm=0.6), seed=7))
    assert loaded.plan is not None and loaded.findings and loaded.model.to_json() == model.read_text()
