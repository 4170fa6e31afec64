"""Wall time of the yield sweeps that decide bring-up changes, on this machine's embedded Dask cluster.

Run:  python -m tools.benchmarks.sweep_time --out docs/data/benchmarks/sweep_time.json

Each sweep is ``chil sweep`` as a user types it (the default bring-up, ``--plan check``; the local
cluster of 2 workers), run in its own process into a temporary folder: wall time from start to the
written record, CPU of the sweep's processes (the command and its Dask workers, counted when they
end), the chips swept and the yield per value (share of chips at >= 9 true bits, from its sweep.csv).
The record (rewritten after every sweep) names the benchmark's command and each sweep's;
docs/performance.md's table is written from it by ``python -m tools.pages.write_performance``.
"""

from __future__ import annotations

import argparse
import csv
import resource
import shlex
import subprocess
import tempfile
import time
from pathlib import Path

from chil.records import atomic_write_json
from tools.benchmarks import command_line

VALUES = "0.05,0.1,0.2,0.3,0.4,0.5,0.6,0.8,1.0"
SPREAD = f"--param fab_resonance_sigma_nm --values {VALUES} --plan check --trials 8"
#: (name, chil sweep arguments, goal in s) -- the goals of issue 22 (item 3).
SWEEPS = (
    ("4x4", f"{SPREAD} --chips 40 --rows 4 --cols 4", 120),
    ("8x8", f"{SPREAD} --chips 24 --rows 8 --cols 8", 360),
)


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _yields(csv_path: Path) -> tuple[int, dict[str, float]]:
    """(chips, share of chips at >= 9 true bits per swept value) of a sweep.csv."""
    chips: dict[str, list[bool]] = {}
    with csv_path.open() as f:
        for row in csv.DictReader(f):
            bits = float(row["true_bits"]) if row["true_bits"] else float("nan")
            chips.setdefault(row["value"], []).append(bits >= 9.0)
    return sum(len(ok) for ok in chips.values()), {value: sum(ok) / len(ok) for value, ok in chips.items()}


def time_sweep(name: str, args: str, goal_s: float) -> dict:
    """Run one sweep in a temporary folder; its wall time, CPU, chips and yields."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / name
        cmd = ["chil", "sweep", *shlex.split(args), "--out", str(out)]
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
        n_chips, yields = _yields(out / "sweep.csv")
    return {
        "name": name,
        "sweep_command": f"chil sweep {args} --out DIR",
        "wall_s": wall,
        "cpu_s": cpu,
        "goal_s": goal_s,
        "chips": n_chips,
        "yield": yields,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    ap.add_argument("--sweeps", default=",".join(s[0] for s in SWEEPS))
    opts = ap.parse_args()
    wanted = opts.sweeps.split(",")
    records = []
    for name, args, goal in SWEEPS:
        if name not in wanted:
            continue
        rec = time_sweep(name, args, goal)
        print(rec, flush=True)
        records.append(rec)
        if opts.out:
            atomic_write_json(opts.out, {"command": command_line("tools.benchmarks.sweep_time"), "records": records})
