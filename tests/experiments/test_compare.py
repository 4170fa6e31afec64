"""chil compare (experiments/compare.py, cli/perf_cmds.py): every method side by side, ratios to the paper's rule."""

import json

import pytest
from click.testing import CliRunner

from chil.cli.main import cli
from chil.experiments.compare import RATIO_KEYS, compare_size


def test_records_report_readings_with_and_without_calibration_and_ratios_to_chil():
    records = compare_size(2, 1, trials=3, methods=("chil", "chil-fast", "lut"), temperature_offsets_K=())
    by = {r["method"]: r for r in records}
    for r in records:
        assert r["readings_with_calibration"] >= r["readings"] >= 1
        assert r["lab_time_s"] == pytest.approx(r["calibration_lab_time_s"] + r["programming_lab_time_s"])
        assert r["cpu_time_s"] == pytest.approx(r["cpu_calibration_s"] + r["cpu_programming_s"])
        assert set(r["ratio_to_chil"]) == set(RATIO_KEYS)
    assert by["chil"]["ratio_to_chil"]["readings"] == 1.0
    fast = by["chil-fast"]
    assert fast["ratio_to_chil"]["readings"] == pytest.approx(fast["readings"] / by["chil"]["readings"])
    assert fast["iterations_to_9bit"] < by["chil"]["iterations_to_9bit"]
    assert by["lut"]["iterations_to_9bit"] is None and by["lut"]["ratio_to_chil"]["iterations_to_9bit"] is None
    # model-based methods share the model and initialisation as their calibration; the LUT has its own tables
    assert fast["calibration_lab_time_s"] == by["chil"]["calibration_lab_time_s"]
    assert by["lut"]["calibration_lab_time_s"] != fast["calibration_lab_time_s"]


def test_without_the_papers_rule_there_are_no_ratios():
    records = compare_size(2, 1, trials=2, methods=("chil-fast",), temperature_offsets_K=())
    assert records[0]["ratio_to_chil"] is None


def test_compare_command_writes_the_record_with_its_command(tmp_path):
    r = CliRunner().invoke(
        cli,
        [
            "compare",
            "--out",
            str(tmp_path),
            "--sizes",
            "2",
            "--trials",
            "2",
            "--temperatures",
            "",
            "--methods",
            "chil,chil-fast",
        ],
        catch_exceptions=False,
    )
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "compare.json").read_text())
    assert data["schema"] == "chil.compare/2" and data["sizes"] == [2] and data["methods"] == ["chil", "chil-fast"]
    assert [x["method"] for x in data["records"]] == ["chil", "chil-fast"]


def test_compare_command_rejects_unknown_sizes_and_methods(tmp_path):
    r = CliRunner().invoke(cli, ["compare", "--out", str(tmp_path), "--sizes", "7"])
    assert r.exit_code == 2 and "no bank defined for [7]" in r.output
    r = CliRunner().invoke(cli, ["compare", "--out", str(tmp_path), "--methods", "newton"])
    assert r.exit_code == 2 and "unknown ['newton']" in r.output
