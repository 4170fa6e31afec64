"""One code path on twin and bench: a heater fault on the bench exits 4 with a message, not a traceback."""

import json

from click.testing import CliRunner

from chil.cli.chips import REPORT_KEYS
from chil.cli.main import cli
from tests.bench.benchfiles import EXAMPLE


def test_a_heater_fault_on_the_bench_exits_4_with_a_message(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = EXAMPLE.read_text().replace("[virtual]", '[virtual]\nfaults = ["open-heater:heaters:5"]')
    bench = tmp_path / "open-heater.toml"
    bench.write_text(text)
    r = CliRunner().invoke(cli, ["program", "--bench", str(bench), "--dry-run", "--json"])
    assert r.exit_code == 4, r.output[-2000:]
    assert "error: hardware" in r.output and "Traceback" not in r.output


def test_bench_and_twin_give_the_same_json_keys(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["program", "--bench", str(EXAMPLE), "--dry-run", "--json"])
    assert r.exit_code == 0, r.output[-2000:]
    bench = json.loads(r.output[r.output.index("{\n") :])
    twin = json.loads(CliRunner().invoke(cli, ["program", "--json"]).output)
    assert tuple(bench) == tuple(twin) == REPORT_KEYS
    assert bench["true_bits"] is None and twin["scpi_round_trips"] is None
    assert bench["reached"] and twin["reached"]


def test_record_is_written_on_the_bench_too(tmp_path, monkeypatch):
    from chil.records import load_program

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["program", "--bench", str(EXAMPLE), "--dry-run", "--record", "rec", "--json"])
    assert r.exit_code == 0, r.output[-2000:]
    assert load_program(tmp_path / "rec").method == "chil-fast"


def test_a_miswired_bench_stops_before_programming(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = EXAMPLE.read_text().replace("[virtual]", '[virtual]\nfaults = ["swap:heaters:1,heaters:2"]')
    bench = tmp_path / "swapped.toml"
    bench.write_text(text)
    r = CliRunner().invoke(cli, ["program", "--bench", str(bench), "--dry-run", "--check-wiring", "--json"])
    assert r.exit_code == 4 and "miswired:" in r.output, r.output[-2000:]
    assert '"method"' not in r.output  # nothing was programmed
