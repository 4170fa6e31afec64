"""Yield sweeps: same seeds give the same table serially, on an embedded cluster and on a real one."""

import os
import shutil
import signal
import socket
import subprocess
import time

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from chil.experiments.sweeps import comparison_table, plot_yield, run_sweep, run_task, sweep_tasks, yield_table

pytest.importorskip("dask.distributed")

COLS = [
    "name",
    "value",
    "chip",
    "seed",
    "plan",
    "method",
    "bits",
    "true_bits",
    "iterations",
    "plan_feasible",
    "unreachable",
]


def _tasks(**kw):
    return sweep_tasks(
        name="fab_resonance_sigma_nm", values=[0.05, 0.3], chips=2, seed=3, rows=2, cols=1, trials=3, **kw
    )


def test_serial_and_dask_give_identical_tables(tmp_path):
    seen = []
    serial = run_sweep(_tasks(), scheduler=None, progress=lambda d, t: seen.append((d, t)))
    dist = run_sweep(_tasks(), scheduler="local", n_workers=1, processes=False)
    assert seen[-1] == (4, 4)
    pd.testing.assert_frame_equal(serial[COLS], dist[COLS])
    assert set(serial["method"]) == {"chil-fast"}
    t = yield_table(serial)
    assert list(t["value"]) == [0.05, 0.3] and set(t["chips"]) == {2}
    assert t["yield_fraction"].between(0, 1).all()
    plot_yield(serial, tmp_path / "y.png")
    assert (tmp_path / "y.png").stat().st_size > 0


def test_planned_chip_records_its_plan_and_names_the_rings_physics_rules_out():
    task = sweep_tasks(name="fab_resonance_sigma_nm", values=[0.5], chips=3, rows=4, cols=4, trials=4, plan="auto")[2]
    row = run_task(task)
    assert row["plan"] == "auto" and row["plan_feasible"] is True and row["true_bits"] >= 9
    assert len(row["channels_nm"].split()) == 4
    weak = dict(task, fixed={"i_max_mA": 5.0})
    bad = run_task(weak)
    assert bad["plan_feasible"] is False and bad["unreachable"].count("(") >= 2 and bad["true_bits"] < 9


def test_sweep_rejects_bad_input():
    with pytest.raises(ValueError, match="cannot sweep"):
        sweep_tasks(name="radius_um", values=[1], chips=1)
    with pytest.raises(ValueError, match="unknown plan mode"):
        sweep_tasks(name="crosstalk_scale", values=[1], chips=1, plan="magic")
    with pytest.raises(ValueError, match="unknown parameter"):
        sweep_tasks(name="crosstalk_scale", values=[1], chips=1, fixed={"i_max": 3.0})


def test_sweep_and_sweep_table_commands_write_records_and_the_side_by_side_table(tmp_path):
    from chil.cli.main import cli

    outs = {}
    for plan in ("none", "auto"):
        out = tmp_path / plan
        r = CliRunner().invoke(
            cli,
            [
                "sweep",
                "--param",
                "fab_resonance_sigma_nm",
                "--values",
                "0.5",
                "--chips",
                "2",
                "--trials",
                "2",
                "--rows",
                "4",
                "--cols",
                "4",
                "--plan",
                plan,
                "--scheduler",
                "serial",
                "--out",
                str(out),
            ],
        )
        assert r.exit_code == 0, r.output
        df = pd.read_csv(out / "sweep.csv")
        assert list(df["plan"]) == [plan, plan] and {"bits", "true_bits", "seed", "method", "unreachable"} <= set(df)
        assert (out / "yield.png").stat().st_size > 0
        outs[plan] = out
    md, png = tmp_path / "t.md", tmp_path / "t.png"
    r = CliRunner().invoke(
        cli,
        [
            "sweep-table",
            "--records",
            f"fixed lasers={outs['none']}",
            "--records",
            f"plan={outs['auto']}",
            "--markdown",
            str(md),
            "--figure",
            str(png),
        ],
    )
    assert r.exit_code == 0, r.output
    text = md.read_text()
    assert (
        "| value | chips fixed lasers | yield fixed lasers | chips plan | yield plan | plan finds every ring plan "
        "| a plan exists plan | failures named plan | rings misplaced plan |"
    ) in text
    assert png.stat().st_size > 0
    page = tmp_path / "page.md"
    page.write_text("intro\n<!-- sweep-table demo -->\nold\n<!-- /sweep-table demo -->\nend\n")
    r = CliRunner().invoke(cli, ["sweep-table", "--records", f"plan={outs['auto']}", "--into", f"{page}:demo"])
    assert r.exit_code == 0, r.output
    body = page.read_text()
    assert "old" not in body and "| value | chips plan | yield plan |" in body and body.endswith("end\n")
    r = CliRunner().invoke(cli, ["sweep-table", "--records", f"plan={outs['auto']}", "--into", f"{page}:other"])
    assert r.exit_code == 2 and "markers" in r.output
    frames = {k: pd.read_csv(v / "sweep.csv") for k, v in outs.items()}
    table = comparison_table(frames)
    assert list(table["chips none"]) == [2]
    bad = CliRunner().invoke(cli, ["sweep", "--param", "radius_um", "--values", "1", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "cannot sweep" in bad.output
    bad = CliRunner().invoke(cli, ["sweep-table", "--records", f"x={tmp_path / 'nothing'}"])
    assert bad.exit_code == 2 and "does not exist" in bad.output


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(shutil.which("dask") is None, reason="needs the dask command line")
def test_a_real_cluster_of_separate_processes_gives_the_same_table(tmp_path):
    """A `dask scheduler` and two `dask worker` processes on 127.0.0.1, driven by `chil sweep --scheduler`."""
    from dask.distributed import Client

    from chil.cli.main import cli

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    common = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=tmp_path, start_new_session=True)
    procs = [
        subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], **common)
    ]
    try:
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        "dask",
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                        "--local-directory",
                        str(tmp_path),
                    ],
                    **common,
                )
            )
        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout=5) as client:
                    client.wait_for_workers(2, timeout=max(1.0, deadline - time.monotonic()))
                    assert len(client.scheduler_info()["workers"]) == 2
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        args = [
            "sweep",
            "--param",
            "fab_resonance_sigma_nm",
            "--values",
            "0.05,0.3",
            "--chips",
            "2",
            "--trials",
            "3",
            "--rows",
            "2",
            "--cols",
            "1",
            "--seed",
            "3",
        ]
        remote = CliRunner().invoke(cli, args + ["--scheduler", address, "--out", str(tmp_path / "remote")])
        assert remote.exit_code == 0, remote.output
        local = CliRunner().invoke(cli, args + ["--scheduler", "local", "--workers", "1", "--out", str(tmp_path / "l")])
        assert local.exit_code == 0, local.output
        a, b = pd.read_csv(tmp_path / "remote" / "sweep.csv"), pd.read_csv(tmp_path / "l" / "sweep.csv")
        pd.testing.assert_frame_equal(a[COLS], b[COLS])
        assert remote.output.strip().splitlines()[-2:] == local.output.strip().splitlines()[-2:]  # same table
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
    assert np.all([p.returncode is not None for p in procs])


def test_failures_named_counts_failing_chips_whose_plan_named_rings():
    df = pd.DataFrame(
        {
            "name": "s",
            "value": [0.5] * 4 + [0.1],
            "chip": range(5),
            "plan": "auto",
            "true_bits": [10.0, 3.0, 4.0, 8.9, 11.0],
            "plan_feasible": [True, False, True, False, True],
            "oracle_feasible": [True] * 5,
        }
    )
    table = comparison_table({"plan": df})
    assert list(table["failures named plan"]) == ["0 / 0", "2 / 3"]


def test_the_embedded_cluster_keeps_the_thread_limits_but_not_the_malloc_trim():
    from chil.experiments.sweeps import _worker_environ

    env = _worker_environ()
    assert "MALLOC_TRIM_THRESHOLD_" not in env
    assert str(env.get("OMP_NUM_THREADS")) == "1"
