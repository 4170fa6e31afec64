"""Records that cannot be lost (docs/cli.md, "Records"): a record path is checked before the run, an existing record
is never overwritten (--force replaces it), a failed run leaves nothing half-written, and every long command keeps
its partial record on an interrupt and continues it with `chil resume DIR`."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from chil.cli.main import cli
from chil.records import RunRecord, load_program
from chil.run_folder import RecordFolder

TINY = ["--rows", "1", "--cols", "2"]


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


# ------------------------------------------------------------------------------------------- the path, checked first
@pytest.mark.parametrize(
    "args",
    [
        ["program", *TINY, "--record", "{file}/rec"],
        ["plan", *TINY, "--out", "{file}/plan.json"],
        ["calibrate", *TINY, "--out", "{file}/prep.json"],
        ["track", *TINY, "--out", "{file}/track"],
        ["compare", "--out", "{file}/cmp", "--sizes", "2"],
        ["demo", "--out", "{file}/demo"],
        ["faults", "--out", "{file}/faults"],
        ["study", "monitor-cost", "--out", "{file}/studies"],
        ["reproduce", "fig2", "--out", "{file}/fig2"],
        ["sweep", "--param", "crosstalk_scale", "--values", "1", "--out", "{file}/sweep"],
    ],
)
def test_a_record_under_a_file_exits_2_before_any_lab_time(tmp_path, monkeypatch, args):
    """`--record`/`--out`/`plan --out` under a file: exit 2 naming the option and the path (it was a traceback);
    nothing is measured (a reading or a spectrum would raise here)."""
    from chil.twin.twin_chip import TwinChip

    def no_lab_time(*a, **k):
        raise AssertionError("the chip was measured before the record path was checked")

    for name in ("measure", "read_spectrum", "read_spectra"):
        monkeypatch.setattr(TwinChip, name, no_lab_time)
    f = tmp_path / "a-file"
    f.write_text("x")
    r = invoke(*[a.format(file=f) for a in args])
    assert r.exit_code == 2, r.output
    assert f"{f}" in r.output and "is a file" in r.output and "Traceback" not in r.output


def test_an_existing_record_is_never_overwritten_and_force_replaces_it(tmp_path):
    rec = tmp_path / "rec"
    assert invoke("program", *TINY, "--record", rec).exit_code == 0
    before = (rec / "run.json").read_text()
    r = invoke("program", *TINY, "--record", rec, "--seed", "1")
    assert r.exit_code == 2 and f"--record {rec}: already holds a record" in r.output and "--force" in r.output
    assert (rec / "run.json").read_text() == before  # untouched
    r = invoke("program", *TINY, "--record", rec, "--seed", "1", "--force")
    assert r.exit_code == 0, r.output
    assert RunRecord.open(rec).meta["seed"] == 1 and not list(tmp_path.glob(".rec.replaced-*"))


def test_a_file_record_is_never_overwritten(tmp_path):
    plan = tmp_path / "plan.json"
    plan.write_text("{}")
    r = invoke("plan", *TINY, "--out", plan)
    assert r.exit_code == 2 and "already exists and is never overwritten; --force replaces it" in r.output
    assert plan.read_text() == "{}"


def test_a_failed_run_leaves_no_folder_and_restores_a_forced_record(tmp_path):
    """A run that fails on bad input found during the run removes what it wrote; a record it was to replace
    (--force) is put back."""
    rec = tmp_path / "deep" / "rec"
    bad = tmp_path / "t.npy"
    np.save(bad, np.full((3, 3), 0.5))
    r = invoke("program", *TINY, "--record", rec, "--target", bad)
    assert r.exit_code == 2 and "does not match the bank" in r.output
    assert not rec.exists() and not (tmp_path / "deep").exists()  # the folders it created are gone too
    assert invoke("program", *TINY, "--record", rec).exit_code == 0
    kept = (rec / "run.json").read_text()
    r = invoke("program", *TINY, "--record", rec, "--target", bad, "--force")
    assert r.exit_code == 2 and (rec / "run.json").read_text() == kept


def test_record_folder_on_an_interrupt_keeps_the_partial_record_and_says_resume(tmp_path):
    folder = tmp_path / "r"
    with pytest.raises(KeyboardInterrupt) as e:
        with RecordFolder(folder) as f:
            RunRecord.create(f, command="sweep", config={})
            raise KeyboardInterrupt
    assert RunRecord.open(folder).meta["status"] == "interrupted"
    assert f"continue it with `chil resume {folder}`" in "".join(e.value.__notes__)


# ------------------------------------------------------------------------------------------- interrupt and resume
def _interrupt_after(monkeypatch, module, name, calls: int):
    """Replace ``module.name`` by a wrapper that raises KeyboardInterrupt (what SIGINT/SIGTERM become) on call
    number ``calls``; returns the list of calls made."""
    real, made = getattr(module, name), []

    def wrapper(*a, **k):
        made.append(1)
        if len(made) == calls:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(module, name, wrapper)
    return made


def _interrupted(r, folder):
    assert r.exit_code == 130, r.output
    assert f"continue it with `chil resume {folder}`" in r.output
    assert "heaters set to their safe state" not in r.output  # the twin has no heaters to make safe
    assert RunRecord.open(folder).meta["status"] == "interrupted"


def test_program_keeps_its_history_and_resumes_from_where_it_was(tmp_path, monkeypatch):
    import chil.records

    real = chil.records.program_callback

    def interrupting(record, every=1):
        keep = real(record, every=every)

        def cb(state):
            keep(state)
            if state.k == 2:
                raise KeyboardInterrupt
            return False

        return cb

    monkeypatch.setattr(chil.records, "program_callback", interrupting)
    rec = tmp_path / "rec"
    r = invoke("program", *TINY, "--record", rec, "--method", "chil")
    _interrupted(r, rec)
    assert len(np.load(rec / "progress.npz")["p_mA2"]) >= 2 and (rec / "prep.json").is_file()  # iterates kept
    monkeypatch.setattr(chil.records, "program_callback", real)
    r = invoke("resume", rec)
    assert r.exit_code in (0, 3), r.output
    res = load_program(rec)
    assert RunRecord.open(rec).meta["config"]["resumed_from_progress"]  # it went on from the controls it had
    assert res.method == "chil" and RunRecord.open(rec).meta["complete"]


def test_program_many_targets_resumes_the_targets_not_done(tmp_path, monkeypatch):
    import chil.session

    targets = tmp_path / "t.npy"
    np.save(targets, np.random.default_rng(0).uniform(0.2, 0.8, (3, 1, 2)))
    rec = tmp_path / "rec"
    made = _interrupt_after(monkeypatch, chil.session.Session, "program", 3)
    r = invoke("program", *TINY, "--targets", targets, "--record", rec)
    _interrupted(r, rec)
    assert [p.name for p in sorted(rec.glob("target-*"))] == ["target-000", "target-001", "target-002"]
    assert (
        RunRecord.open(rec / "target-001").meta["complete"] and not RunRecord.open(rec / "target-002").meta["complete"]
    )
    r = invoke("resume", rec)
    assert r.exit_code == 0, r.output
    assert len(made) == 4  # only the third target was programmed again
    assert all(load_program(rec / f"target-00{k}").reached for k in range(3))


def test_track_keeps_the_chips_done(tmp_path, monkeypatch):
    import chil.experiments.tracking_run as tr

    out = tmp_path / "track"
    made = _interrupt_after(monkeypatch, tr, "run_tracking", 2)
    r = invoke("track", *TINY, "--duration", "2", "--seeds", "2", "--out", out)
    _interrupted(r, out)
    assert (out / "blocks" / "seed-0.json").is_file()
    r = invoke("resume", out)
    assert r.exit_code == 0, r.output
    assert len(made) == 3 and len(json.loads((out / "tracking.json").read_text())["runs"]) == 2


def test_sweep_keeps_the_chips_done(tmp_path, monkeypatch):
    import chil.experiments.sweeps as sw

    out = tmp_path / "sweep"
    made = _interrupt_after(monkeypatch, sw, "run_task", 2)
    args = ["sweep", "--param", "crosstalk_scale", "--values", "0.5,1", "--chips", "1", "--trials", "1"]
    r = invoke(*args, *TINY, "--scheduler", "serial", "--out", out)
    _interrupted(r, out)
    assert len((out / "rows.jsonl").read_text().splitlines()) == 1 and not (out / "sweep.csv").exists()
    r = invoke("resume", out)
    assert r.exit_code == 0, r.output
    assert len(made) == 3 and (out / "sweep.csv").read_text().count("\n") == 3  # header + 2 chips


def test_compare_keeps_the_sizes_done(tmp_path, monkeypatch):
    import chil.experiments.compare as cmp

    out = tmp_path / "cmp"
    made = _interrupt_after(monkeypatch, cmp, "compare_size", 2)
    r = invoke("compare", "--out", out, "--sizes", "2,16", "--methods", "lut", "--trials", "1", "--temperatures", "")
    _interrupted(r, out)
    r = invoke("resume", out)
    assert r.exit_code == 0, r.output
    assert len(made) == 3 and {
        x["rows"] * x["cols"] for x in json.loads((out / "compare.json").read_text())["records"]
    } == {2, 16}


def test_study_keeps_a_partial_record_and_resumes(tmp_path, monkeypatch):
    import chil.experiments.studies as st

    made = _interrupt_after(monkeypatch, st, "_run", 1)
    r = invoke("study", "monitor-cost", "--set", "banks=2,2", "--set", "steps=2", "--out", tmp_path)
    _interrupted(r, tmp_path / "monitor-cost.partial")
    r = invoke("resume", tmp_path / "monitor-cost.partial")
    assert r.exit_code == 0, r.output
    assert len(made) == 2 and json.loads((tmp_path / "monitor-cost.json").read_text())["records"]
    assert not (tmp_path / "monitor-cost.partial").exists()


def test_faults_keeps_the_scenarios_done(tmp_path, monkeypatch):
    import chil.experiments.fault_matrix as fm

    def fake(prep, targets, name, cfg, stream):  # the record's mechanics, not the physics (tests/control)
        meta = {"scenario": name, "injected": "", "outcome": "REACHED", "trial_outcome": {}, "bits": 9.0}
        meta.update(bits_healthy=9.0, true_bits_healthy=9.0, flagged_rings={}, flag_reasons={}, common_mode_trials=0)
        return {"x": np.zeros(1)}, meta

    monkeypatch.setattr(fm, "_scenario", fake)
    out = tmp_path / "faults"
    made = _interrupt_after(monkeypatch, fm, "_scenario", 3)
    r = invoke("faults", "--out", out, "--targets", "1")
    _interrupted(r, out)
    r = invoke("resume", out)
    assert r.exit_code == 0, r.output
    assert len(made) == 3 + len(fm.SCENARIOS) - 2


def test_resume_of_a_truncated_block_exits_2_naming_it(tmp_path, monkeypatch):
    import chil.experiments.fault_matrix as fm

    out = tmp_path / "faults"
    _interrupt_after(monkeypatch, fm, "_scenario", 2)
    assert invoke("faults", "--out", out, "--targets", "1").exit_code == 130
    block = out / "blocks" / "none.npz"
    block.write_bytes(block.read_bytes()[:40])
    r = invoke("resume", out)
    assert r.exit_code == 2 and f"{block}: damaged or truncated array file" in r.output and "Traceback" not in r.output


def test_sigterm_keeps_the_partial_record_and_says_resume(tmp_path):
    """A real SIGTERM to a running `chil program --record`: exit 130, the partial record and the resume hint."""
    rec = tmp_path / "rec"
    args = ["program", "--method", "chil", "--patience", "1000", "--max-iterations", "10000", "--record", str(rec)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "chil.cli.main", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    try:
        deadline = time.monotonic() + 120
        while not (rec / "progress.npz").is_file() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, out.decode()[-2000:]
    assert f"continue it with `chil resume {rec}`".encode() in out
    assert RunRecord.open(rec).meta["status"] == "interrupted" and (rec / "progress.npz").is_file()


def test_study_defaults_outside_the_docs_and_never_overwrites_a_record(tmp_path):
    from chil.cli.harness_cmds import study_cmd

    default = next(p.default for p in study_cmd.params if p.name == "out_dir")
    assert default == "chil-studies"  # was docs/data/studies: a run from the checkout overwrote tracked records
    args = ["study", "monitor-cost", "--set", "banks=2,2", "--set", "steps=2", "--out", tmp_path]
    assert invoke(*args).exit_code == 0
    r = invoke(*args)
    assert r.exit_code == 2 and f"{tmp_path / 'monitor-cost.json'}: already exists" in r.output
    assert invoke(*args, "--force").exit_code == 0


def test_a_resumable_record_is_not_replaced_by_a_new_run(tmp_path):
    """`--out DIR` replaced a resumable `chil reproduce fig2` record, which `chil resume` then refused."""
    out = tmp_path / "fig2"
    out.mkdir()
    (out / "run.json").write_text(
        json.dumps({"schema": "chil.run/1", "command": "reproduce fig2", "config": {}, "complete": False})
    )
    r = invoke("reproduce", "fig2", "--quick", "--out", out)
    assert r.exit_code == 2 and f"`chil resume {out}` continues it" in r.output
    assert json.loads((out / "run.json").read_text())["complete"] is False and len(list(out.iterdir())) == 1


def test_an_interrupted_run_without_a_record_says_how_to_keep_one(monkeypatch):
    import chil.session

    _interrupt_after(monkeypatch, chil.session.Session, "program", 1)
    r = invoke("program", *TINY)
    assert r.exit_code == 130 and "nothing was recorded (give --record DIR" in r.output


def test_force_replaces_one_record_never_a_folder_of_records_or_the_working_folder(tmp_path, monkeypatch):
    """`--force` on a folder of several records (docs/figures holds one per figure) or on the working folder is
    refused before anything runs, and everything there is kept."""
    shared = tmp_path / "figures"
    (shared / "fig2").mkdir(parents=True)
    (shared / "fig2" / "fig2.json").write_text("{}")
    (shared / "notes.txt").write_text("mine")
    r = invoke("demo", "--out", shared, "--force")
    assert r.exit_code == 2 and "holds other folders (fig2)" in r.output
    assert (shared / "fig2" / "fig2.json").is_file() and (shared / "notes.txt").read_text() == "mine"
    monkeypatch.chdir(shared / "fig2")
    r = invoke("demo", "--out", ".", "--force")
    assert r.exit_code == 2 and "working folder" in r.output and (shared / "fig2" / "fig2.json").is_file()
