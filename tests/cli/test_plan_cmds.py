"""``chil plan`` on the twin and on a (dry-run) bench: the plan file, the planned bench file, exit codes."""

import json
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from chil.cli.main import cli
from chil.control.bringup.plan.make_plan import ChannelPlan

SPREAD = ["--param", "fab_resonance_sigma_nm=0.5", "--param", "spectrum_rows_per_sweep=4", "--seed", "2"]
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "paper-bench.toml"


def test_plan_on_the_twin_writes_a_plan_that_loads(tmp_path):
    out = tmp_path / "plan.json"
    r = CliRunner().invoke(cli, ["plan", *SPREAD, "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "every ring reaches" in r.output and "lasers tuned" in r.output
    plan = ChannelPlan.load(out)
    assert plan.feasible and plan.shape == (4, 4)
    r = CliRunner().invoke(cli, ["plan", *SPREAD, "--fixed-lasers", "--json", "--out", str(tmp_path / "f.json")])
    assert r.exit_code == 3  # with the lasers where they are, some rings cannot reach their targets
    d = json.loads(r.output)
    assert d["feasible"] is False and d["tuned"] is False and d["unreachable"]
    assert {"ring", "reason", "weight_range"} <= set(d["unreachable"][0])


def test_plan_exits_3_and_names_the_rings_when_no_plan_exists(tmp_path):
    r = CliRunner().invoke(cli, ["plan", *SPREAD, "--param", "i_max_mA=5", "--out", str(tmp_path / "p.json")])
    assert r.exit_code == 3
    assert "cannot reach" in r.output and "UNREACHABLE" in r.output and "heater gives" in r.output
    assert not ChannelPlan.load(tmp_path / "p.json").feasible


def test_plan_with_a_bench_file_writes_the_bench_file_with_the_lasers_set(tmp_path, monkeypatch):
    from chil.bench import load_bench

    monkeypatch.chdir(tmp_path)  # the bench file's run record (`[safety] record`) is written where chil runs

    planned = tmp_path / "planned.toml"
    r = CliRunner().invoke(
        cli,
        [
            "plan",
            "--bench",
            str(EXAMPLE),
            "--dry-run",
            "--out",
            str(tmp_path / "p.json"),
            "--write-bench",
            str(planned),
        ],
    )
    assert r.exit_code in (0, 3), r.output
    assert (tmp_path / "bench-run.json").is_file()  # the bench's run record, next to where chil ran
    plan = ChannelPlan.load(tmp_path / "p.json")
    config = load_bench(planned)
    assert abs(config.wavelengths_nm - plan.wavelengths_nm).max() < 1e-6


def test_plan_refuses_bad_input(tmp_path):
    r = CliRunner().invoke(cli, ["plan", "--target-range", "0.9", "--out", str(tmp_path / "p.json")])
    assert r.exit_code == 2 and "LOW,HIGH" in r.output
    r = CliRunner().invoke(cli, ["plan", "--model", str(tmp_path / "missing.json"), "--out", str(tmp_path / "p.json")])
    assert r.exit_code == 2 and "does not exist" in r.output


def test_program_with_plan_auto_brings_up_and_reports_the_plan():
    r = CliRunner().invoke(cli, ["program", *SPREAD, "--plan", "auto", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["reached"] and d["true_bits"] >= 9
    assert d["plan"]["feasible"] and d["plan"]["tuned"] and d["plan"]["unreachable"] == []
    plain = json.loads(CliRunner().invoke(cli, ["program", *SPREAD, "--plan", "none", "--json"]).output)
    assert plain["plan"] is None and plain["true_bits"] < 6  # the same chip without bring-up
    assert plain["preparation"] == "fast" and any(f["level"] == "problem" for f in plain["findings"])
    default = json.loads(CliRunner().invoke(cli, ["program", *SPREAD, "--json"]).output)
    assert default["preparation"] == "check: bring-up auto" and default["true_bits"] >= 9  # the default decides


def test_program_with_a_plan_file_applies_it(tmp_path):
    out = tmp_path / "plan.json"
    assert CliRunner().invoke(cli, ["plan", *SPREAD, "--out", str(out)]).exit_code == 0
    r = CliRunner().invoke(cli, ["program", *SPREAD, "--plan", str(out), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["true_bits"] >= 9
    assert np.allclose(d["plan"]["wavelengths_nm"], ChannelPlan.load(out).wavelengths_nm)


def test_program_names_the_rings_the_plan_ruled_out_and_exits_3():
    r = CliRunner().invoke(cli, ["program", *SPREAD, "--param", "i_max_mA=5", "--plan", "auto", "--json"])
    assert r.exit_code == 3, r.output  # not a hardware fault: the plan said these rings cannot respond
    d = json.loads(r.output)
    assert d["outcome"] == "INFEASIBLE" and not d["plan"]["feasible"]
    ruled_out = {tuple(x["ring"]) for x in d["plan"]["unreachable"]}
    assert ruled_out and all(f"({i},{j})" in d["message"] for i, j in ruled_out)


def test_program_plan_errors_are_clear(tmp_path):
    r = CliRunner().invoke(cli, ["program", "--plan", str(tmp_path / "nope.json")])
    assert r.exit_code == 2 and "does not exist" in r.output and "chil plan" in r.output
    out = tmp_path / "plan.json"
    assert CliRunner().invoke(cli, ["plan", *SPREAD, "--out", str(out)]).exit_code == 0
    r = CliRunner().invoke(cli, ["program", "--preset", "generated", "--rows", "8", "--cols", "8", "--plan", str(out)])
    assert r.exit_code == 2 and "4 x 4 bank" in r.output and "8 x 8" in r.output
