"""Outputs for people: progress on long work (a bar with an ETA on a terminal, a log line per step elsewhere),
-v / -q / --log-file, reports rounded with units (heater currents in mA beside P), `chil compare`'s table,
Markdown and figure, `chil plot RECORD`, and `--dry-run` keeping stdout clean."""

import io
import json
import logging
import sys
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from chil import progress
from chil.cli.console import RichProgress
from chil.cli.main import cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from benchfiles import EXAMPLE  # noqa: E402

TINY = ["--rows", "1", "--cols", "2"]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_the_terminal_reporter_draws_a_bar_with_an_eta():
    from rich.console import Console

    buf = io.StringIO()
    reporter = RichProgress(console=Console(file=buf, force_terminal=True, width=120), keep_after_s=0.0)
    with progress.use(reporter), progress.task("sweep: chips", total=4) as t:
        t.advance(note="chip 0: 10.5 true bits")
        reporter._progress.refresh()
        drawn = buf.getvalue()
    assert "sweep: chips" in drawn and "1/4" in drawn and "ETA" in drawn and "chip 0" in drawn
    assert "sweep: chips: done in" in buf.getvalue()  # the line kept when it ends
    assert reporter._progress is None  # nothing left drawing


def test_logs_get_one_line_per_step_with_v_and_in_the_log_file(tmp_path):
    log = tmp_path / "run.log"
    out = tmp_path / "cmp"
    r = invoke(
        "-v",
        "--log-file",
        log,
        "compare",
        "--out",
        out,
        "--sizes",
        "2",
        "--methods",
        "lut,chil",
        "--trials",
        "1",
        "--temperatures",
        "",
    )
    assert r.exit_code == 0, r.output
    assert "chil.progress: compare 2 x 1: 1/2" in r.output  # stderr, not a terminal: log lines with -v
    text = log.read_text()
    assert "INFO    chil.progress: compare 2 x 1: 2/2 (chil:" in text and "Z INFO" in text  # UTC timestamps
    r = invoke(
        "--quiet",
        "compare",
        "--out",
        tmp_path / "q",
        "--sizes",
        "2",
        "--methods",
        "lut",
        "--trials",
        "1",
        "--temperatures",
        "",
    )
    assert r.exit_code == 0 and "chil.progress" not in r.output
    assert logging.getLogger("chil").handlers == []  # the command's handlers went with it


def test_compare_prints_its_table_and_writes_markdown_and_a_figure(tmp_path):
    out = tmp_path / "cmp"
    r = invoke("compare", "--out", out, "--sizes", "2", "--methods", "lut,chil", "--trials", "1", "--temperatures", "")
    assert r.exit_code == 0, r.output
    head = next(line for line in r.output.splitlines() if line.startswith("rings"))
    assert "true bits" in head and "programming (s)" in head and "lab time (s)" in head
    rec = json.loads((out / "compare.json").read_text())["records"]
    chil_row = next(line for line in r.output.splitlines() if line.split()[1:2] == ["chil"])
    assert f"{rec[1]['bits']:.2f}" in chil_row  # rounded from the record
    md = (out / "compare.md").read_text()
    assert md.count("\n| 2 |") == 2 and "| rings | method | bits |" in md
    assert (out / "compare.png").stat().st_size > 10_000


def test_program_reports_heater_currents_in_mA_beside_P():
    r = invoke("program", *TINY)
    assert r.exit_code == 0, r.output
    line = next(x for x in r.output.splitlines() if x.startswith("heaters"))
    p, i = line.split("row 0:")[1].split("=")[0:2]
    assert abs(float(p.split()[0]) ** 0.5 - float(i.split()[0])) < 2e-3 and "mA^2" in line and " mA" in line
    assert "lab time     " in r.output and "s in all" in r.output


def test_plot_draws_a_programming_record_its_preparation_and_a_plan(tmp_path):
    rec = tmp_path / "rec"
    assert invoke("program", *TINY, "--record", rec).exit_code == 0
    r = invoke("plot", rec)
    assert r.exit_code == 0, r.output
    for name in ("program.png", "preparation.png"):
        assert (rec / "plots" / name).stat().st_size > 10_000
    plan = tmp_path / "plan.json"
    assert invoke("plan", *TINY, "--out", plan).exit_code == 0
    r = invoke("plot", plan, "--out", tmp_path / "figs")
    assert r.exit_code == 0 and (tmp_path / "figs" / "plan.png").stat().st_size > 10_000
    junk = tmp_path / "junk.json"
    junk.write_text("[1, 2]")
    r = invoke("plot", junk)
    assert r.exit_code == 2 and "chil plot draws" in r.output
    assert invoke("plot", tmp_path / "nothing").exit_code == 2


def test_plot_draws_sweep_and_track_records(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["sweep", "--param", "crosstalk_scale", "--values", "1", "--chips", "1", "--trials", "1", "--scheduler"]
    assert invoke(*args, "serial", *TINY, "--out", sweep).exit_code == 0
    track = tmp_path / "track"
    assert invoke("track", *TINY, "--duration", "2", "--out", track).exit_code == 0
    for rec, png in ((sweep, "yield.png"), (track, "tracking.png")):
        r = invoke("plot", rec)
        assert r.exit_code == 0 and (rec / "plots" / png).stat().st_size > 10_000, r.output


def test_dry_run_json_is_clean_on_stdout_and_the_scpi_goes_to_stderr_or_a_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(cli, ["program", "--bench", str(EXAMPLE), "--dry-run", "--json"])
    assert r.exit_code == 0, r.output[-2000:]
    assert json.loads(r.stdout)["bits"] >= 9.0  # stdout is one JSON object
    assert "meter> :READ:POW:ALL?" in r.stderr and "meter>" not in r.stdout
    log = tmp_path / "scpi.log"
    r = CliRunner().invoke(cli, ["program", "--bench", str(EXAMPLE), "--dry-run", "--scpi-log", str(log), "--json"])
    assert r.exit_code == 0 and "meter>" not in r.stderr and "heaters> I15=" in log.read_text()


def test_bench_io_is_logged_at_debug_level(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log = tmp_path / "io.log"
    r = CliRunner().invoke(cli, ["-vv", "--log-file", str(log), "bench-check", "--bench", str(EXAMPLE), "--dry-run"])
    assert r.exit_code == 0, r.output[-2000:]
    text = log.read_text()
    assert "DEBUG   chil.bench.io: meter> *IDN?" in text and "chil.bench.io: meter< " in text
    assert np.sum(["chil.bench.io" in x for x in text.splitlines()]) > 100


def test_figs3_reports_its_outcome(tmp_path):
    """`chil reproduce figs3` printed a field the result no longer has (a KeyError: exit 1, found by the CLI
    property test)."""
    r = invoke("reproduce", "figs3", "--out", tmp_path / "s3", "--delta-T", "-1")
    assert r.exit_code == 0, r.output
    assert "outcome " in r.output and (tmp_path / "s3" / "figs3.json").is_file()


class _Seen(progress.Reporter):
    def __init__(self):
        self.started, self.steps = [], []

    def start(self, t):
        self.started.append(t.name)

    def update(self, t, note):
        self.steps.append((t.name, t.done, t.total, note))


def test_every_long_command_reports_its_progress(tmp_path, monkeypatch):
    """track, compare, sweep, study, faults and program report tasks with steps (a bar or a log line each);
    they printed nothing until the end."""
    import chil.experiments.fault_matrix as fm

    def fake(prep, targets, name, cfg, stream):  # the record's mechanics, not the physics (tests/control)
        meta = {"scenario": name, "injected": "", "outcome": "REACHED", "trial_outcome": {}, "bits": 9.0}
        meta.update(bits_healthy=9.0, true_bits_healthy=9.0, flagged_rings={}, flag_reasons={}, common_mode_trials=0)
        return {"x": np.zeros(1)}, meta

    monkeypatch.setattr(fm, "_scenario", fake)
    runs = {
        "tracking (seed 0): % of the lab time": ["track", *TINY, "--duration", "2", "--out", tmp_path / "t"],
        "compare 2 x 1": [
            "compare",
            "--out",
            tmp_path / "c",
            "--sizes",
            "2",
            "--methods",
            "lut",
            "--trials",
            "1",
            "--temperatures",
            "",
        ],
        "sweep: chips": [
            "sweep",
            "--param",
            "crosstalk_scale",
            "--values",
            "1",
            "--chips",
            "2",
            "--trials",
            "1",
            "--scheduler",
            "serial",
            *TINY,
            "--out",
            tmp_path / "s",
        ],
        "study monitor-cost": ["study", "monitor-cost", "--set", "banks=2,2", "--set", "steps=2", "--out", tmp_path],
        "fault matrix": ["faults", "--out", tmp_path / "f", "--targets", "1"],
        "programming: iterations": ["program", *TINY],
    }
    for name, args in runs.items():
        seen = _Seen()
        with progress.use(seen):
            r = invoke(*args)
        assert r.exit_code == 0, (name, r.output[-2000:])
        assert name in seen.started, (name, seen.started)
        assert any(s[0] == name and s[1] >= 1 for s in seen.steps), (name, seen.steps)


def test_fig2_reports_its_blocks(tmp_path, monkeypatch):
    """`reproduce fig2` showed only a spinner, on a terminal only: it now reports every block (the blocks' physics
    replaced by stand-ins here; tests/experiments/test_fig2.py runs the real ones)."""
    import chil.experiments.figures.fig2 as f2
    import chil.experiments.figures.fig2_plots as plots

    monkeypatch.setattr(f2, "_program_block", lambda cfg, bank, model, targets, stream: ({"x": np.zeros(1)}, {}))
    monkeypatch.setattr(f2, "_assemble", lambda cfg, model, blocks: {"blocks": sorted(blocks)})
    monkeypatch.setattr(plots, "write_panels", lambda out, blocks, result: [])
    seen = _Seen()
    with progress.use(seen):
        f2.run_fig2(tmp_path / "f2", config=f2.Fig2Config.quick())
    steps = [s for s in seen.steps if s[0] == "Fig. 2 blocks"]
    assert [s[3] for s in steps] == ["two-ring", "size-2x1", "size-2x2", "size-4x2", "size-4x4"]
    assert steps[-1][1:3] == (5, 5)
