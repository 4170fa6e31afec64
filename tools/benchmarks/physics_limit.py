"""The physics-limit column of the yield table: per chip of a ``chil sweep`` record, whether channels exist under
the twin's full physics with the true rings (:func:`chil.experiments.physics_limit.physics_limit`), next to what
the preparation that record ran (the default, ``--plan check``) gave the same chip.

The chips are rebuilt from the sweep record's own rows (bank, swept value, seed: the same fabrication), so the
limit and the yield are of the same chips. ``--effort full`` is the search of
:data:`chil.experiments.physics_limit.EFFORTS`; ``quick`` a smaller one (a weaker certificate: fewer candidates
tried, no branch enumeration) for large banks, where the full search takes minutes per chip. The record (schema
``chil.physics-limit/1``) is rewritten after every chip, so a stopped run keeps what it measured
(``complete``: false; the chips are taken chip index by chip index, every value alike). ``--reuse RECORD``
takes the limit of every chip an earlier record (of the same effort) measured and searches only the others: the
default's columns always come from ``--sweep`` (the limit depends on the fabricated chip only). docs/bring-up.md's
table is written from it by ``python -m tools.pages.write_tables``.

    python -m tools.benchmarks.physics_limit --sweep docs/data/sweep-bringup-4x4-check --values 0.3,0.5,0.8 \\
        --chips 40 --out docs/data/physics-limit/physics-limit-4x4.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

from chil.control.bringup.plan.channel_plan import TARGET_RANGE
from chil.control.bringup.plan.joint_search import Effort
from chil.experiments.physics_limit import EFFORTS, physics_limit, true_chip
from chil.experiments.sweeps import chip_params
from chil.files import atomic_write_text
from chil.twin import make_twin

SCHEMA = "chil.physics-limit/1"
#: Search efforts by name (``quick``: one small search, no branch enumeration).
SEARCHES = {
    "full": EFFORTS,
    "quick": (Effort(beam=100, per_column=30, checked=20, starts=1, rounds=2, exhaustive=False),),
}


def _fixed(text) -> dict:
    """The sweep row's fixed parameters ("name=value;...") as a dict of floats."""
    if not isinstance(text, str) or not text:
        return {}
    return {k: float(v) for k, v in (kv.split("=", 1) for kv in text.split(";"))}


#: The fields of a chip's record that depend on the fabricated chip only (the limit and its search).
LIMIT_FIELDS = ("limit", "upper", "in_band", "candidates", "cpu_s")


def one_chip(row: dict, effort: str, known: dict | None = None) -> dict:
    """The physics limit of the sweep row's chip (``known``: an earlier record's, reused), with what the sweep
    measured on it."""
    task = {
        "name": row["name"],
        "value": float(row["value"]),
        "rows": int(row["rows"]),
        "cols": int(row["cols"]),
        "seed": int(row["seed"]),
        "fixed": _fixed(row.get("fixed")),
    }
    if known is None:
        chip = make_twin(chip_params(task), seed=task["seed"])
        t0 = time.process_time()
        res = physics_limit(true_chip(chip), TARGET_RANGE, efforts=SEARCHES[effort])
        known = {
            "limit": bool(res.feasible),
            "upper": bool(res.upper),
            "in_band": bool(res.in_band),
            "candidates": int(res.candidates),
            "cpu_s": round(time.process_time() - t0, 2),
        }
    true_bits = float(row["true_bits"]) if pd.notna(row["true_bits"]) else float("nan")
    return {
        "bank": f"{task['rows']}x{task['cols']}",
        "sigma_nm": task["value"],
        "chip": int(row["chip"]),
        "seed": task["seed"],
        **{k: known[k] for k in LIMIT_FIELDS},
        "default_true_bits": true_bits,
        "default_yields": bool(true_bits >= 9.0),
        "default_brought_up": bool(pd.notna(row.get("plan_feasible"))),
        "default_spectra": int(row["calibration_spectra"]),
        "plan_rules_oracle": None if pd.isna(row.get("oracle_feasible")) else bool(row["oracle_feasible"]),
    }


def summarise(chips: list) -> list:
    """Per bank and spread: chips, the limit (certified), the necessary condition, the default's yield on them."""
    if not chips:
        return []
    df = pd.DataFrame(chips)
    out = []
    for (bank, sigma), g in df.groupby(["bank", "sigma_nm"], sort=True):
        out.append(
            {
                "bank": bank,
                "sigma_nm": float(sigma),
                "chips": int(len(g)),
                "limit": float(np.mean(g.limit)),
                "upper": float(np.mean(g.upper)),
                "default_yield": float(np.mean(g.default_yields)),
                "default_yield_of_limit": float(np.mean(g.default_yields[g.limit])) if g.limit.any() else None,
                "median_default_spectra": float(np.median(g.default_spectra)),
                "median_cpu_s": float(np.median(g.cpu_s)),
            }
        )
    return out


def main(argv=None) -> int:
    """Measure the limit of the record's chips at the given spreads and write the record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", required=True, help="folder of a chil sweep record (sweep.csv)")
    ap.add_argument("--values", default="0.3,0.5,0.8", help="swept values to measure (comma-separated)")
    ap.add_argument("--chips", type=int, default=40, help="first chips of each value")
    ap.add_argument("--effort", choices=sorted(SEARCHES), default="full")
    ap.add_argument("--workers", type=int, default=1, help="processes")
    ap.add_argument("--reuse", default=None, help="an earlier record of this effort: its chips' limits are kept")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if args.chips < 1 or args.workers < 1:
        ap.error(f"--chips and --workers must be >= 1, got {args.chips} and {args.workers}")
    csv = Path(args.sweep) / "sweep.csv"
    if not csv.is_file():
        ap.error(f"--sweep {args.sweep}: no sweep.csv there (a folder written by chil sweep)")
    try:
        values = [float(v) for v in args.values.split(",")]
    except ValueError:
        ap.error(f"--values {args.values!r}: give numbers separated by commas")
    df = pd.read_csv(csv)
    rows = [
        r for r in df.to_dict("records") if any(np.isclose(r["value"], v) for v in values) and r["chip"] < args.chips
    ]
    rows.sort(key=lambda r: (r["chip"], r["value"]))  # chip by chip: a stopped run has as many chips per value
    known = _reused(args.reuse, args.effort, ap) if args.reuse else {}
    keys = [(f"{int(r['rows'])}x{int(r['cols'])}", round(float(r["value"]), 9), int(r["seed"])) for r in rows]
    cmd = (
        f"python -m tools.benchmarks.physics_limit --sweep {args.sweep} --values {args.values} --chips {args.chips} "
        f"--effort {args.effort} --out {args.out}"
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    chips: list = []

    def write(complete: bool) -> None:
        """The record of the chips measured so far, written atomically."""
        chips.sort(key=lambda c: (c["sigma_nm"], c["chip"]))
        record = {
            "schema": SCHEMA,
            "command": cmd,
            "sweep": args.sweep,
            "effort": args.effort,
            "target_range": list(TARGET_RANGE),
            "complete": complete,
            "summary": summarise(chips),
            "chips": chips,
        }
        atomic_write_text(out, json.dumps(record, indent=1, allow_nan=True) + "\n")

    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        reused = [known.get(k) for k in keys]
        for done, c in enumerate(pool.map(one_chip, rows, [args.effort] * len(rows), reused), start=1):
            chips.append(c)
            write(False)
            print(
                f"{done}/{len(rows)}: {c['bank']} {c['sigma_nm']} nm chip {c['chip']}: limit {c['limit']}", flush=True
            )
    write(True)
    return 0


def _reused(path: str, effort: str, ap) -> dict:
    """(bank, spread, seed) -> the limit fields of the chips of an earlier record of the same effort."""
    try:
        old = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        ap.error(f"--reuse {path}: cannot read it as a record ({e})")
    if old.get("schema") != SCHEMA or old.get("effort") != effort:
        ap.error(
            f"--reuse {path}: a {SCHEMA} record of effort {effort!r} is needed, got {old.get('schema')!r} "
            f"of effort {old.get('effort')!r}"
        )
    return {(c["bank"], round(float(c["sigma_nm"]), 9), int(c["seed"])): c for c in old.get("chips", [])}


if __name__ == "__main__":
    sys.exit(main())
