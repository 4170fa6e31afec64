"""The page writers: tables between markers come from their records, whole pages from their writers."""

import json

from tools.pages import write_computing, write_performance, write_results, write_tables
from tools.pages.pagekit import table


def test_a_marker_is_filled_from_the_record_it_names(tmp_path, monkeypatch):
    record = {
        "schema": "chil.stop-rule/1",
        "command": "python -m tools.benchmarks.stop_rule --seeds 1 --out r.json",
        "rows": [
            {
                "variant": "v",
                "outcome": "REACHED",
                "bits": 10.0,
                "true_bits": 10.5,
                "iterations": 3,
                "programming_lab_time_s": 0.25,
                "programming_raw_readings": 64,
            },
        ],
    }
    (tmp_path / "r.json").write_text(json.dumps(record))
    page = tmp_path / "p.md"
    page.write_text("before\n<!-- table: r.json -->\nold text\n<!-- /table -->\nafter\n")
    monkeypatch.setattr(write_tables, "ROOT", tmp_path)
    old, new = write_tables.rewrite(page)
    assert "old text" not in new and "| v | 1 | 1 / 1 | 10.00 | 10.50 | 3 | 0.25 s | 64 |" in new
    assert new.startswith("before\n<!-- table: r.json -->\n`python -m tools.benchmarks.stop_rule") and new.endswith(
        "after\n"
    )


def test_the_whole_pages_are_what_their_writers_write_from_the_records():
    """docs/performance.md, computing.md and results.md are never edited by hand: each equals its writer's output."""
    for writer in (write_performance, write_computing, write_results):
        assert writer.main(["--check"]) == 0, writer.__name__


def test_markdown_tables():
    assert table(("a", "b"), [(1, 2)]) == "| a | b |\n|---|---|\n| 1 | 2 |"
