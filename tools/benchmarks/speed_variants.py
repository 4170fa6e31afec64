"""Iterations to 9 bits, side by side, on the project's twin and on other physics: nothing tuned to one twin.

Run:  python -m tools.benchmarks.speed_variants --out docs/data/variants/variants.json
      (--sizes 16,64,1024 --variants twin,xt-shape,xt-2x,noise-2x,independent --trials 8 are the defaults)

Methods: the paper's rule (``chil``), the line-shape method that was the default before the crosstalk
Jacobian (``chil-lineshape``) and the default (``chil-fast``), on the same chip, targets and noise seed.
Chips: the bank of ``chil compare`` at each size (16 = paper-4x4, 64 = ``generated_bank(8, 8)``,
1 024 = ``generated_bank(64, 16, **LARGE_DIE)``), prepared as ``chil program`` prepares a cold chip
(:func:`chil.prepare`), and the same bank with other physics:

* ``xt-shape``: another crosstalk kernel (a stronger, longer short-range term and a weaker floor):
  ``crosstalk_short_fraction=0.045, crosstalk_short_length_um=45, crosstalk_floor_fraction=0.003,
  crosstalk_floor_length_um=400``;
* ``xt-2x``: twice the crosstalk (``crosstalk_scale=2``);
* ``noise-2x``: twice the reading and spectrum noise (``relative_power_noise``, ``detector_noise_mW``,
  ``osa_noise``);
* ``independent``: tests/independent_chip.py (a periodic Lorentzian in frequency, heater nonlinearity,
  a 1/d^2 crosstalk kernel, shot-like noise, per-row offsets), prepared the same way.

Each record: median iterations to 9 measured bits over the trials that reach it, the fraction that
does, measured and true bits (pooled), readings, the median bits per iteration, and the
initialisation's precision at W = 0 with the rings it flagged (a failed initialisation shows there,
not as the methods' fault; the independent chip's dips are 13-23 dB deep, so its W = 0 precision
stays near 5 bits even when every ring is aligned).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from chil import prepare
from chil.experiments.compare import SIZES, compare_params
from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.records import atomic_write_json
from chil.twin import make_twin
from tools.benchmarks import command_line

METHODS = ("chil", "chil-lineshape", "chil-fast")
VARIANTS = {
    "twin": {},
    "xt-shape": {
        "crosstalk_short_fraction": 0.045,
        "crosstalk_short_length_um": 45.0,
        "crosstalk_floor_fraction": 0.003,
        "crosstalk_floor_length_um": 400.0,
    },
    "xt-2x": {"crosstalk_scale": 2.0},
    "noise-2x": {"relative_power_noise": 0.0036, "detector_noise_mW": 4e-8, "osa_noise": 2e-3},
    "independent": None,
}


def _summary(res, tb) -> dict:
    it = np.atleast_1d(res.iterations_to(9.0))
    return {
        "median_iterations_to_9bit": float(np.median(it[it >= 0])) if np.any(it >= 0) else None,
        "reached_9bit": float(np.mean(it >= 0)),
        "bits": res.bits,
        "true_bits": float(tb),
        "readings": int(res.counters.readings),
        "bits_per_iteration": [round(float(b), 3) for b in np.median(res.history.bits, axis=-1)],
    }


def twin_runs(rows, cols, overrides, trials, seed, preparation="fast") -> tuple[float, int, dict]:
    chip = make_twin(compare_params(rows, cols).with_overrides(**overrides), seed=seed)
    prep = prepare(chip, preparation=preparation)  # default: as `chil program` prepares a cold chip
    init = prep.init
    targets = random_targets(np.random.default_rng([seed, 1]), (trials, rows, cols))
    out = {}
    for m in METHODS:
        res, tc = run_trials(prep, targets, method=m, seed=seed + 1, target_bits=9.0)
        out[m] = _summary(res, true_bits(tc, res))
    return init.bits, len(init.flagged_rings), out


def independent_runs(rows, cols, trials, seed, preparation="fast") -> tuple[float, int, dict]:
    from tests.independent_chip import make_independent

    chip = make_independent(rows, cols, seed=seed)
    prep = prepare(chip, preparation=preparation)
    init = prep.init
    targets = random_targets(np.random.default_rng([seed, 2]), (trials, rows, cols))
    out = {}
    for m in METHODS:
        trial = chip.for_trials(trials, seed=seed + 1)
        res = prep.on(trial).program(targets, method=m, target_bits=9.0)
        out[m] = _summary(res, bit_precision(trial.true_weights(res.p_mA2), targets, axis=None))
    return init.bits, len(init.flagged_rings), out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="16,64,1024")
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preparation", default="fast", help="fast (what chil program runs) or paper")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    records = []
    for n in (int(v) for v in args.sizes.split(",")):
        rows, cols = SIZES[n]
        trials = args.trials if n <= 64 else max(2, args.trials // 2)
        for v in args.variants.split(","):
            if v not in VARIANTS:
                raise SystemExit(f"unknown variant {v!r}; allowed: {', '.join(VARIANTS)}")
            t0 = time.process_time()
            if VARIANTS[v] is None:
                init_bits, flagged, runs = independent_runs(rows, cols, trials, args.seed, args.preparation)
            else:
                init_bits, flagged, runs = twin_runs(rows, cols, VARIANTS[v], trials, args.seed, args.preparation)
            rec = {
                "rings": n,
                "rows": rows,
                "cols": cols,
                "variant": v,
                "trials": trials,
                "init_bits": init_bits,
                "init_flagged_rings": flagged,
                "cpu_s": time.process_time() - t0,
                "methods": runs,
            }
            print(
                json.dumps(
                    {k: rec[k] for k in ("rings", "variant", "init_bits")}
                    | {m: r["median_iterations_to_9bit"] for m, r in runs.items()}
                ),
                flush=True,
            )
            records.append(rec)
            if args.out:
                atomic_write_json(
                    args.out,
                    {
                        "schema": "chil.speed-variants/1",
                        "preparation": args.preparation,
                        "command": command_line("tools.benchmarks.speed_variants"),
                        "methods": list(METHODS),
                        "variants": {k: v for k, v in VARIANTS.items()},
                        "records": records,
                    },
                )
