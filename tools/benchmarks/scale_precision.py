"""Precision and iterations of the paper's rule, the line-shape method and the default method against bank size,
from a cold chip, with the preparation's cost (model and initialisation apart).

Run:  python -m tools.benchmarks.scale_precision --rings 16,1024,8192,65536 --trials 4 \
          --out docs/data/benchmarks/scale_precision.json
      python -m tools.benchmarks.scale_precision --plan auto --rings 8192 --trials 4 \
          --out docs/data/benchmarks/scale_precision_plan.json

With ``--plan auto`` the bank is brought up as ``chil program --plan auto`` does (identification,
channel plan, lasers set; ``chil.experiments.scale.scale_precision_planned``) and programmed with the
default method; the record gives per trial the pooled true precision over every ring and over the
rings the plan kept, and the number of rings the plan ruled out, with why.

One JSON line per bank (banks from chil.experiments.scale.SCALE_BANKS, generator overrides
chil.experiments.compare.LARGE_DIE from 256 rings on; ``chil.experiments.scale.scale_precision``).
The 65 536-ring run takes several minutes of CPU (most of it the preparation).
"""

import argparse
import json

from chil.experiments.scale import SCALE_BANKS, scale_precision, scale_precision_planned
from chil.records import atomic_write_json
from tools.benchmarks import command_line

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", default="16,1024,8192,65536")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--plan", choices=("none", "auto"), default="none")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = []
    for n in (int(v) for v in args.rings.split(",")):
        r, c = SCALE_BANKS[n]
        run = scale_precision_planned if args.plan == "auto" else scale_precision
        rec = run(r, c, trials=args.trials)
        print(json.dumps(rec), flush=True)
        rows.append(rec)
        if args.out:
            atomic_write_json(args.out, {"command": command_line("tools.benchmarks.scale_precision"), "records": rows})
