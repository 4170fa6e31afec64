"""The stop rule's defaults, measured: precision, iterations and programming lab time over many seeds.

Run:  python -m tools.benchmarks.stop_rule --seeds 20 --out docs/data/stop-rule/stop-rule.json

For every seed, a chip is fabricated and prepared as ``chil program --seed S`` prepares it (the paper's
4x4 twin by default; ``--chip independent`` for the independent chip model of the tests) and programmed
to the same random target as ``chil program --seed S``, once per variant: the default method and the
paper's rule, each with its default stop rule and with ``--target-bits 9``, and the variants of the
default method's stop rule and averaging that the defaults were chosen among. One record row per
(variant, seed): measured and true bits, outcome, stop reason, iterations, programming lab time and
readings. docs/cli.md's stop-rule table is written from the record by ``tools/pages/write_tables.py``.
"""

import argparse
import json
import sys
import time

import numpy as np

import chil
from chil.cli.common import load_target
from chil.metrics import bit_precision
from chil.records import atomic_write_json
from chil.twin import make_twin, paper_4x4
from tools.benchmarks import command_line

#: (name, method, program options) of every variant measured; the first four are what users get.
VARIANTS: tuple[tuple[str, str, dict], ...] = (
    ("chil-fast, default", "chil-fast", {}),
    ("chil-fast, --target-bits 9", "chil-fast", {"target_bits": 9.0}),
    ("chil, default", "chil", {}),
    ("chil, --target-bits 9", "chil", {"target_bits": 9.0}),
    ("chil-fast, patience 4 after the target", "chil-fast", {"patience_at_target": None}),
    ("chil-fast, patience 2 after the target", "chil-fast", {"patience_at_target": 2}),
    ("chil-fast, averaging from the first step", "chil-fast", {"average_from_bits": 0.0}),
    ("chil-fast, --target-bits 9, no margin", "chil-fast", {"target_bits": 9.0, "margin_bits": 0.0}),
    ("chil-fast, --target-bits 9, margin 1 bit", "chil-fast", {"target_bits": 9.0, "margin_bits": 1.0}),
)


def _chip(kind: str, seed: int):
    if kind == "paper":
        return make_twin(paper_4x4(), seed=seed)
    from tests.independent_chip import make_independent

    return make_independent(4, 4, seed=seed)


def run(kind: str, seeds: int, variants=VARIANTS) -> list:
    """One row per (variant, seed), each variant on a freshly fabricated and prepared chip of that seed."""
    rows = []
    for seed in range(seeds):
        for name, method, options in variants:
            chip = _chip(kind, seed)
            session = chil.prepare(chip)
            target = load_target("random", (chip.rows, chip.cols), np.random.default_rng(seed + 1))
            res = session.program(target, method=method, **options)
            rows.append(
                {
                    "variant": name,
                    "method": method,
                    "options": options,
                    "seed": seed,
                    "bits": res.bits,
                    "true_bits": float(bit_precision(chip.true_weights(res.p_mA2), target, axis=None)),
                    "outcome": res.outcome.name,
                    "stop_reason": res.stop_reason.name,
                    "iterations": int(np.max(res.iterations)),
                    "programming_lab_time_s": res.counters.lab_time_s,
                    "programming_readings": res.counters.readings,
                    "programming_raw_readings": res.counters.raw_readings,
                }
            )
        print(f"seed {seed} done", file=sys.stderr, flush=True)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--chip", choices=("paper", "independent"), default="paper")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    t0 = time.process_time()
    rows = run(a.chip, a.seeds)
    atomic_write_json(
        a.out,
        {
            "schema": "chil.stop-rule/1",
            "command": command_line("tools.benchmarks.stop_rule"),
            "chip": a.chip,
            "cpu_s": time.process_time() - t0,
            "rows": rows,
        },
    )
    print(json.dumps({"rows": len(rows)}))
