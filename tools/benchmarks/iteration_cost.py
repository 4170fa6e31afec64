"""CPU time and memory of one programming iteration against ring count, on one core: twin and controller apart.

Run:  OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
      python -m tools.benchmarks.iteration_cost --out docs/data/benchmarks/iteration_cost.json

One JSON line per bank (16, 1 024, 8 192, 65 536 rings) and method (default: the default method and
the paper's rule; ``chil.experiments.scale.iteration_cost``): the twin's share (apply the controls,
``cols`` noisy readings of the whole bank) and the controller's (health monitor + one step of the
method), median of ``--repeats`` iterations after two warm-up ones, and the peak memory of one
more. docs/performance.md is written from the JSON by tools/pages/write_performance.py.
"""

import argparse
import json

from chil.control import DEFAULT_METHOD
from chil.experiments.scale import SCALE_BANKS, iteration_cost
from chil.records import atomic_write_json
from tools.benchmarks import command_line

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--methods", default=f"{DEFAULT_METHOD},chil")
    args = ap.parse_args()
    rows = []
    for r, c in SCALE_BANKS.values():
        for method in args.methods.split(","):
            info = iteration_cost(r, c, repeats=args.repeats, method=method)
            print(json.dumps(info), flush=True)
            rows.append(info)
            if args.out:
                atomic_write_json(
                    args.out,
                    {
                        "command": command_line(
                            "tools.benchmarks.iteration_cost",
                            env="OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1",
                        ),
                        "records": rows,
                    },
                )
