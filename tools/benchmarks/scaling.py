"""CPU time and peak memory of every stage of the twin and of bring-up against ring count, one core.

Run:  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
      python -m tools.benchmarks.scaling --stages twin --out docs/data/benchmarks/scaling.json
      OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
      python -m tools.benchmarks.scaling --stages bring-up --max-rings 4096 \
          --out docs/data/benchmarks/scaling.json --update

Banks: 16, 64, 256 rings square (4 x 4 = the paper chip, 8 x 8, 16 x 16), from 1 024 rings on
rows x 16 (``--rings``), each ``chil.experiments.compare.compare_params`` (the scale study's banks:
``LARGE_DIE`` from 256 rings on), fabricated with seed 0. Every (bank, stage) runs in its own
process (one thread: the BLAS/OpenMP variables are set to 1 for it), so its peak resident memory
is its own. Stages, each through the public functions only:

* ``fabrication``: ``chil.twin.make_twin`` (fabrication sample, crosstalk operator, bench);
* ``reading``: one ``chip.measure`` of every row with one channel lit, controls applied;
* ``spectra``: one spectrum sweep of every row, ``chip.read_spectra`` on the bring-up's scan grid
  (``chil.control.model.lineshape.scan_grid``: 1.5 nm blue of the first channel to 0.8 nm red of the
  last in 2 pm steps);
* ``iteration (twin)`` and ``iteration (controller)``: one programming iteration of the default
  method (``chil.experiments.scale.iteration_cost``: apply the controls and ``cols`` readings; the health
  monitor and one step), median of 3 after two warm-up iterations;
* ``model``: ``chil.control.model.build.build_model`` on a cold chip;
* ``preparation``: ``chil.prepare(chip, bringup="none")`` (model and initialisation, no plan);
* ``bring-up``: ``chil.control.bringup.bring_up.bring_up`` (model, ring identification, channel plan
  with the lasers tuned, initialisation: ``chil program --plan auto``).

CPU = process time of the stage (``reading``, ``fabrication``: median of ``--repeats``), memory = the
``tracemalloc`` peak of one more run of the stage (twin stages; the iteration: of one more iteration)
and, for every stage, how far the stage raised the process's peak resident set (``ru_maxrss``).
``--update`` merges into an existing record (entries of the same stage and bank are replaced); the
figure (``--figure``, default docs/figures/scaling.png) is drawn from the whole record, and again without
measuring anything by ``python -m tools.benchmarks.scaling --redraw --out docs/data/benchmarks/scaling.json --before
docs/data/benchmarks/scaling_before.json`` (``--before``: the twin stages of older code, dashed).
docs/performance.md is written from the record by tools/pages/write_performance.py.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
THREADS = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
TWIN_STAGES = ("fabrication", "reading", "spectra", "iteration")
BRING_UP_STAGES = ("model", "preparation", "bring-up")
GROUPS = {"twin": TWIN_STAGES, "bring-up": BRING_UP_STAGES, "all": TWIN_STAGES + BRING_UP_STAGES}
DEFAULT_RINGS = "16,64,256,1024,4096,16384,65536"


def bank_shape(rings: int) -> tuple[int, int]:
    """(rows, cols): square up to 256 rings, then rows x 16."""
    if rings < 1024:
        side = int(round(rings**0.5))
        if side * side != rings:
            raise SystemExit(f"--rings: {rings} below 1024 must be a square (16, 64, 256)")
        return side, side
    if rings % 16:
        raise SystemExit(f"--rings: {rings} from 1024 on must be a multiple of 16 (rows x 16)")
    return rings // 16, 16


def _rss_MB() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _timed(fn, repeats: int = 1, budget_s: float = 2.0) -> tuple[float, float, object]:
    """(median CPU s, median wall s, last result) of up to ``repeats`` calls of ``fn``: more calls while the
    CPU spent so far is below ``budget_s`` (a shared machine: one call of a cheap stage says little)."""
    cpu: list[float] = []
    wall: list[float] = []
    out = None
    while len(cpu) < max(1, repeats) and (not cpu or sum(cpu) < budget_s):
        c0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return float(np.median(cpu)), float(np.median(wall)), out


def _traced_MB(fn) -> float:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()


def _model(chip):
    from chil.control.model.build import build_model

    return build_model(chip)


def _preparation(chip):
    from chil import prepare

    return prepare(chip, bringup="none")  # the preparation without a plan


def _bring_up(chip):
    from chil.control.bringup.bring_up import bring_up

    return bring_up(chip)


def worker(stage: str, rows: int, cols: int, repeats: int) -> list[dict]:
    """Measure one stage on one bank in this process; one record per stage (two for the iteration)."""
    from chil.experiments.compare import LARGE_DIE, compare_params
    from chil.twin import make_twin
    from chil.twin.phase import rotated

    params = compare_params(rows, cols)
    base: dict = {"rings": rows * cols, "rows": rows, "cols": cols}
    if stage == "iteration":
        from chil.control import DEFAULT_METHOD
        from chil.experiments.scale import iteration_cost

        rss0 = _rss_MB()
        extra: dict = LARGE_DIE if rows * cols >= 256 else {}
        info = iteration_cost(rows, cols, repeats=3, method=DEFAULT_METHOD, **extra)
        rss = max(0.0, _rss_MB() - rss0)
        return [
            {**base, "stage": "iteration (twin)", "cpu_s": info["twin_cpu_s"], "traced_MB": None, "rss_MB": rss},
            # the tracemalloc peak of one whole iteration (twin and controller) is given with the controller
            {
                **base,
                "stage": "iteration (controller)",
                "cpu_s": info["controller_cpu_s"],
                "traced_MB": info["iteration_peak_MB"],  # the whole iteration's
                "rss_MB": rss,
                "method": info["method"],
            },
        ]
    fn: Callable[[], object]
    if stage == "fabrication":
        fn, reps, trace = (lambda: make_twin(params, seed=0)), repeats, True
    else:
        chip = make_twin(params, seed=0)
        if stage == "reading":
            p = chip.limits.clip(np.random.default_rng(1).uniform(5.0, 25.0, chip.control_shape))
            chip.set_controls(p)
            x = np.eye(cols)[cols - 1]
            chip.measure(x)  # the crosstalk heating of these controls, once (as after set_controls)
            fn, reps, trace = (lambda: chip.measure(x)), repeats, True
            # two floors of a reading: every ring's phase turned by the temperature's (the heater's phase is
            # shared by the readings of a setting; 10 mK of wander), and the reading's noise draws
            bank = chip.bank
            theta, cos_h, sin_h = bank.heater_phase(bank.crosstalk_heat(p))
            by = 2.0 * np.pi * bank.dlambda_dT_nm_per_K / bank.fsr_nm * 0.01
            base["phase_cpu_s"] = _timed(
                lambda: rotated(cos_rad=cos_h, sin_rad=sin_h, by_rad=by, theta_rad=theta), repeats
            )[0]
            noise = np.random.default_rng(2)
            base["noise_cpu_s"] = _timed(lambda: [noise.standard_normal(s) for s in (p.shape, rows)], repeats)[0]
        elif stage == "spectra":
            from chil.control.model.lineshape import scan_grid

            chip.set_controls(np.zeros(chip.control_shape))
            grid = scan_grid(chip.channel_wavelengths_nm)
            base["grid_points"] = int(grid.size)
            fn, reps, trace = (lambda: chip.read_spectra(grid)), repeats, True
        elif stage in BRING_UP_STAGES:
            run = {"model": _model, "preparation": _preparation, "bring-up": _bring_up}[stage]
            fn, reps, trace = (lambda: run(chip)), 1, False
        else:
            raise SystemExit(f"unknown stage {stage!r}; allowed: {', '.join(GROUPS['all'])}")
    if stage in BRING_UP_STAGES:  # warm-up on the paper chip: the modules a stage imports on first use
        warm = make_twin(compare_params(4, 4), seed=0)
        {"model": _model, "preparation": _preparation, "bring-up": _bring_up}[stage](warm)
    rss0 = _rss_MB()
    cpu, wall, _ = _timed(fn, reps)
    rec = {**base, "stage": stage, "cpu_s": cpu, "wall_s": wall, "rss_MB": max(0.0, _rss_MB() - rss0)}
    rec["traced_MB"] = _traced_MB(fn) if trace else None
    if stage in ("preparation", "bring-up"):
        rec["counters"] = chip.counters.as_dict()
    return [rec]


def run_one(stage: str, rings: int, repeats: int) -> list[dict]:
    """``worker`` in a fresh one-thread process."""
    rows, cols = bank_shape(rings)
    cmd = [sys.executable, __file__, "--worker", stage, str(rows), str(cols), "--repeats", str(repeats)]
    env = {**os.environ, **THREADS}
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{stage} at {rings} rings failed:\n{out.stderr}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def figure(records: list[dict], path: Path, before: list[dict] | None = None, before_label: str = "") -> None:
    """Log-log panels: CPU per ring and memory of every stage against ring count (``before``: dashed, same colours)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = list(dict.fromkeys(r["stage"] for r in records))
    fig, (ax_cpu, ax_mem) = plt.subplots(1, 2, figsize=(11, 4.6))
    for i, s in enumerate(stages):
        rs = sorted((r for r in records if r["stage"] == s), key=lambda r: r["rings"])
        n = np.array([r["rings"] for r in rs], float)
        ax_cpu.loglog(n, [r["cpu_s"] / r["rings"] * 1e6 for r in rs], "o-", color=f"C{i}", label=s)
        old = sorted((r for r in before or () if r["stage"] == s), key=lambda r: r["rings"])
        if old:
            nb = [r["rings"] for r in old]
            ax_cpu.loglog(nb, [r["cpu_s"] / r["rings"] * 1e6 for r in old], "--", color=f"C{i}", alpha=0.6)
        mem = [r["traced_MB"] if r.get("traced_MB") is not None else r["rss_MB"] for r in rs]
        ok = np.array(mem, float) > 0
        if ok.any():
            ax_mem.loglog(n[ok], np.array(mem, float)[ok], "o-", color=f"C{i}", label=s)
    n_all = np.array(sorted({r["rings"] for r in records}), float)
    ax_mem.loglog(n_all, n_all * 1e-3, "k:", label="1 kB per ring (O(N))")
    title = "CPU per ring" + (f" (dashed: {before_label})" if before else "")
    ax_cpu.set(xlabel="rings", ylabel="CPU per ring (us, one core)", title=title)
    ax_mem.set(xlabel="rings", ylabel="peak memory (MB)", title="memory (tracemalloc peak, else RSS growth)")
    for ax in (ax_cpu, ax_mem):
        ax.grid(True, which="both", alpha=0.3)
    ax_cpu.legend(fontsize=7)
    ax_mem.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _pruned(commands: list, records: list) -> dict:
    """The record: only the commands some entry was measured with (entries renumbered)."""
    used = sorted({r["command"] for r in records})
    index = {old: new for new, old in enumerate(used)}
    renumbered = [{**r, "command": index[r["command"]]} for r in records]
    return {"commands": [commands[i] for i in used], "records": renumbered}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stages", default="twin", help=f"twin, bring-up, all, or stage names: {', '.join(GROUPS['all'])}")
    ap.add_argument("--rings", default=DEFAULT_RINGS, help="ring counts (16, 64, 256 square; then multiples of 16)")
    ap.add_argument("--max-rings", type=int, default=None, help="skip banks larger than this")
    ap.add_argument("--repeats", type=int, default=5, help="repeats of the cheap stages (median)")
    ap.add_argument("--out", default=None, help="JSON record")
    ap.add_argument("--update", action="store_true", help="merge into the record at --out")
    ap.add_argument(
        "--figure",
        nargs="?",
        const="",
        default=str(ROOT / "docs" / "figures" / "scaling.png"),
        help="the figure to draw (default docs/figures/scaling.png); --figure alone or '': none",
    )
    ap.add_argument("--before", default=None, help="a record of older code, drawn dashed in the figure")
    ap.add_argument(
        "--measured-code",
        default=None,
        metavar="COMMIT",
        help="the commit whose src/ is first on PYTHONPATH, when it is not this checkout's (recorded)",
    )
    ap.add_argument("--redraw", action="store_true", help="measure nothing: draw the figure from the record at --out")
    ap.add_argument("--worker", nargs=3, metavar=("STAGE", "ROWS", "COLS"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        stage, rows, cols = args.worker
        for rec in worker(stage, int(rows), int(cols), args.repeats):
            print(json.dumps(rec), flush=True)
        return
    from chil.records import atomic_write_json

    if args.redraw:
        if not (args.out and Path(args.out).is_file()):
            raise SystemExit("--redraw needs --out RECORD, an existing record")
        before = json.loads(Path(args.before).read_text()) if args.before else {}
        records = json.loads(Path(args.out).read_text())["records"]
        figure(records, Path(args.figure), before.get("records"), before.get("measured_code", "older code"))
        return
    stages = [s for part in args.stages.split(",") for s in GROUPS.get(part, (part,))]
    bad = [s for s in stages if s not in GROUPS["all"]]
    if bad:
        allowed = ", ".join(("twin", "bring-up", "all", *GROUPS["all"]))
        raise SystemExit(f"--stages: unknown {', '.join(bad)}; allowed: {allowed}")
    rings = [int(v) for v in args.rings.split(",") if args.max_rings is None or int(v) <= args.max_rings]
    argv = shlex.join(sys.argv[1:])
    command = " ".join(f"{k}=1" for k in THREADS) + " python -m tools.benchmarks.scaling " + argv
    if args.measured_code:
        command = f"PYTHONPATH=<a checkout of {args.measured_code}>/src " + command
    old = json.loads(Path(args.out).read_text()) if args.update and args.out and Path(args.out).is_file() else {}
    records, commands = list(old.get("records", [])), list(old.get("commands", []))
    commands.append(command)
    for stage in stages:
        for n in rings:
            new = run_one(stage, n, args.repeats)
            for rec in new:
                rec["command"] = len(commands) - 1
                print(json.dumps(rec), flush=True)
            keys = {(r["stage"], r["rings"]) for r in new}
            records = [r for r in records if (r["stage"], r["rings"]) not in keys] + new
            if args.out:
                meta = {"measured_code": args.measured_code} if args.measured_code else {}
                atomic_write_json(args.out, {**meta, **_pruned(commands, records)})
    if args.figure:
        before = json.loads(Path(args.before).read_text()) if args.before else {}
        figure(records, Path(args.figure), before.get("records"), before.get("measured_code", "older code"))


if __name__ == "__main__":
    main()
