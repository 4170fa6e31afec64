"""Precision and iterations of paper-ChiL and chil-shaped against bank size, from a cold chip.

Run:  /work/venv/bin/python benchmarks/scale_precision.py --rings 1024,8192,65536 --trials 4 \
          --out benchmarks/scale_precision.json

One JSON line per bank (banks from chil.experiments.scale.SCALE_BANKS, generator overrides
chil.experiments.benchmark.LARGE_DIE). The 65 536-ring run takes minutes of CPU.
"""

import argparse
import json

from chil.experiments.scale import SCALE_BANKS, scale_precision
from chil.records import atomic_write_json

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", default="1024,8192,65536")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    rows = []
    for n in (int(v) for v in args.rings.split(",")):
        r, c = SCALE_BANKS[n]
        rec = scale_precision(r, c, trials=args.trials)
        print(json.dumps(rec), flush=True)
        rows.append(rec)
        if args.out:
            atomic_write_json(args.out, {"records": rows})
