"""Run records: self-describing, atomic, flushed as they go; interrupted experiments resume."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from chil.cli.main import cli
from chil.control import program
from chil.experiments.pipeline import trial_chip
from chil.experiments.targets import random_targets
from chil.records import RUN_SCHEMA, RunRecord, load_program, program_callback, record_program
from chil.twin import faults as F


def _program(prep, n=3, fault=None, **kw):
    targets = random_targets(np.random.default_rng(2), (n, 4, 4))
    chip = trial_chip(prep, n, seed=2)
    if fault is not None:
        chip.faults.append(fault)
    return program(
        chip, targets, prep.model, method="chil", p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape), **kw
    )


def test_run_record_is_self_describing(tmp_path):
    rec = RunRecord.create(tmp_path / "r", command="faults", config={"seed": 3}, seed=3)
    meta = rec.meta
    assert meta["schema"] == RUN_SCHEMA and meta["command"] == "faults" and meta["seed"] == 3
    assert meta["versions"]["numpy"] == np.__version__ and meta["complete"] is False
    rec.save_arrays("a", x=np.arange(3))
    rec.finish(status="complete", note="done")
    again = RunRecord.open(tmp_path / "r" / "run.json")
    assert again.meta["complete"] and again.meta["note"] == "done"
    assert np.array_equal(again.load_arrays("a")["x"], np.arange(3))
    assert not [p for p in (tmp_path / "r").iterdir() if p.name.endswith(".tmp")]


def test_program_record_round_trip(tmp_path, paper_prepared):
    res = _program(paper_prepared, fault=F.OpenHeater([(3, 0)], shape=(4, 4)))
    record_program(tmp_path, res, config={"preset": "paper-4x4"}, seed=2, model=paper_prepared.model)
    back = load_program(tmp_path)
    assert back.outcome is res.outcome and back.trial_outcome == res.trial_outcome
    assert back.flagged_rings == res.flagged_rings and back.message == res.message
    for name in ("target", "p_mA2", "weights", "iterations", "healthy"):
        assert np.array_equal(getattr(back, name), getattr(res, name))
    for name in ("p_mA2", "weights", "rmse", "healthy", "usable"):
        assert np.array_equal(getattr(back.history, name), getattr(res.history, name))
    assert back.counters == res.counters
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["model"]["gamma_nm_per_mA2"] == paper_prepared.model.gamma_nm_per_mA2


def test_progress_is_flushed_while_running(tmp_path, paper_prepared):
    rec = RunRecord.create(tmp_path, command="program", config={})
    seen = []

    def stop_after_three(state):
        program_callback(rec)(state)
        seen.append(len(rec.load_arrays("progress")["rmse"]))
        return state.k >= 3

    _program(paper_prepared, callback=stop_after_three)
    assert seen == [1, 2, 3]
    assert rec.meta["iterations_recorded"] == 3


def test_interrupted_fig2_resumes_to_the_same_result(tmp_path):
    from chil.experiments.figures.fig2 import Fig2Config, run_fig2

    cfg = Fig2Config(seed=4, n_targets=3, repeats=1, grid=2, two_ring_repeats=1, k_lut=10, max_iterations=8)
    full = run_fig2(tmp_path / "full", config=cfg)

    def interrupt(key):
        if key == "size-4x2":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_fig2(tmp_path / "cut", config=cfg, progress=interrupt)
    assert json.loads((tmp_path / "cut" / "run.json").read_text())["complete"] is False
    assert not (tmp_path / "cut" / "blocks" / "size-4x2.json").exists()
    r = CliRunner().invoke(cli, ["resume", str(tmp_path / "cut")])
    assert r.exit_code == 0, r.output
    resumed = json.loads((tmp_path / "cut" / "fig2.json").read_text())
    assert resumed["records"] == json.loads(json.dumps(full["records"]))
    assert resumed["two_ring"] == json.loads(json.dumps(full["two_ring"]))


def test_interrupted_fault_matrix_resumes(tmp_path):
    from chil.experiments.fault_matrix import FaultMatrixConfig, run_fault_matrix

    cfg = FaultMatrixConfig(seed=1, n_targets=2, max_iterations=8)
    calls = []

    def interrupt(name):
        calls.append(name)
        if len(calls) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_fault_matrix(tmp_path, config=cfg, progress=interrupt)
    done = sorted(p.stem for p in (tmp_path / "blocks").glob("*.json"))
    assert len(done) == 2
    before = {k: (tmp_path / "blocks" / f"{k}.npz").stat().st_mtime_ns for k in done}
    r = CliRunner().invoke(cli, ["resume", str(tmp_path / "run.json")])
    assert r.exit_code == 0, r.output
    assert {k: (tmp_path / "blocks" / f"{k}.npz").stat().st_mtime_ns for k in done} == before  # not recomputed
    rows = json.loads((tmp_path / "fault_matrix.json").read_text())["scenarios"]
    assert rows[0]["scenario"] == "none" and len(rows) == len(list((tmp_path / "blocks").glob("*.json")))
    assert RunRecord.open(tmp_path).meta["complete"] is True


def test_chil_program_writes_a_record(tmp_path):
    r = CliRunner().invoke(cli, ["program", "--record", str(tmp_path / "rec"), "--seed", "2", "--json"])
    assert r.exit_code in (0, 3), r.output
    back = load_program(tmp_path / "rec")
    meta = RunRecord.open(tmp_path / "rec").meta
    assert meta["command"] == "program" and meta["seed"] == 2 and meta["config"]["preset"] == "paper-4x4"
    assert json.loads(r.output)["outcome"] == back.outcome.name
    assert len(back.history) == back.history.weights.shape[0] >= 2


def test_exit_code_for_fault_is_hardware(paper_prepared):
    from chil.cli.common import EXIT_HARDWARE, exit_code_for

    res = _program(paper_prepared, fault=F.OpenHeater([(3, 0)], shape=(4, 4)))
    assert res.outcome.name == "FAULT" and exit_code_for(res) == EXIT_HARDWARE
