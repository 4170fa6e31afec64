"""How the default preparation decides (``chil.prepare(chip)``, ``--plan check``): how often it brings a chip up,
what that costs in spectra and lab time, and the yield it gives, next to never (``none``) and always (``auto``).

Two sources, one record (schema ``chil.default-bringup/1``):

* chil's twin: the sweep records of ``chil sweep --plan none|auto|check`` (paper-like 4 x 4 and generated 8 x 8
  banks, the same chips, seeds and targets in every mode), read here;
* the independent chip model (``tests/independent_chip.py``, every row of a spectrum in one sweep, lasers
  tunable): ``--chips`` chips per spread run here, each in the three modes, ``--trials`` random targets each
  (the default method on a batched copy, as ``chil sweep`` does).

A chip yields when its pooled true precision reaches 9 bits. docs/bring-up.md's table is written from the record by
``python -m tools.pages.write_tables``.

    python -m tools.benchmarks.default_bringup --chips 16 --out docs/data/default-bringup/default-bringup.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from tests.independent_chip import make_independent

from chil import prepare
from chil.experiments.targets import random_targets
from chil.files import atomic_write_json
from chil.metrics import bit_precision

ROOT = Path(__file__).resolve().parents[2]

SCHEMA = "chil.default-bringup/1"
MODES = ("none", "check", "auto")
#: The twin's sweep records: (bank, mode) -> folder under docs/data.
TWIN = {(bank, mode): f"docs/data/sweep-bringup-{bank}-{mode}" for bank in ("4x4", "8x8") for mode in MODES}


def independent_chip(seed: int, sigma_nm: float, mode: str, trials: int) -> dict:
    """One independent chip prepared in ``mode`` and programmed with ``trials`` random targets."""
    chip = make_independent(4, 4, seed=seed, sigma_nm=sigma_nm, tunable=True)
    session = prepare(chip, bringup=mode)
    targets = random_targets(np.random.default_rng([seed, 2]), (trials, chip.rows, chip.cols))
    trial = chip.for_trials(trials, seed=seed + 1)
    res = session.on(trial).program(targets, target_bits=9.0)
    cal = session.calibration
    return {
        "bank": "independent 4x4",
        "mode": mode,
        "sigma_nm": sigma_nm,
        "seed": seed,
        "brought_up": session.plan is not None,
        "preparation": session.preparation,
        "spectra": cal.spectra,
        "readings": cal.readings,
        "lab_time_s": cal.lab_time_s,
        "true_bits": float(bit_precision(trial.true_weights(res.p_mA2), targets, axis=None)),
        "outcome": res.outcome.name,
    }


def twin_rows() -> list:
    """The twin's chips from the sweep records (only the records that exist)."""
    out = []
    for (bank, mode), folder in TWIN.items():
        csv = ROOT / folder / "sweep.csv"
        if not csv.is_file():
            continue
        df = pd.read_csv(csv)
        for r in df.itertuples():
            out.append(
                {
                    "bank": f"twin {bank}",
                    "mode": mode,
                    "sigma_nm": float(r.value),
                    "seed": int(r.seed),
                    "brought_up": mode == "auto" or (mode == "check" and bool(pd.notna(r.plan_feasible))),
                    "preparation": mode,
                    "spectra": int(r.calibration_spectra),
                    "readings": int(r.calibration_measurements - r.calibration_spectra),
                    "lab_time_s": float("nan"),
                    "true_bits": float(r.true_bits),
                    "outcome": "",
                }
            )
    return out


def summarise(rows: list) -> list:
    """Per bank, spread and mode: chips, yield, share brought up, median spectra (all chips, and those brought up)."""
    df = pd.DataFrame(rows)
    out = []
    for (bank, sigma, mode), g in df.groupby(["bank", "sigma_nm", "mode"], sort=True):
        up = g[g.brought_up]
        out.append(
            {
                "bank": bank,
                "sigma_nm": float(sigma),
                "mode": mode,
                "chips": int(len(g)),
                "yield": float(np.mean(g.true_bits.fillna(0) >= 9.0)),
                "brought_up": float(np.mean(g.brought_up)),
                "median_spectra": float(np.median(g.spectra)),
                "median_spectra_brought_up": float(np.median(up.spectra)) if len(up) else None,
                "median_true_bits": float(np.median(g.true_bits.fillna(0))),
            }
        )
    return out


def main(argv=None) -> int:
    """Run the independent chips, read the twin's records, write the record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chips", type=int, default=16, help="independent chips per spread")
    ap.add_argument("--trials", type=int, default=8, help="random targets per chip")
    ap.add_argument("--values", default="0.05,0.1,0.2,0.3,0.4,0.5,0.6,0.8", help="spreads of the independent chips")
    ap.add_argument("--out", default="docs/data/default-bringup/default-bringup.json")
    ap.add_argument(
        "--reuse-independent",
        action="store_true",
        help="keep the independent chips of the record at --out (same --chips, --trials, --values) and read the "
        "twin's records again",
    )
    args = ap.parse_args(argv)
    if args.chips < 1 or args.trials < 1:
        ap.error(f"--chips and --trials must be >= 1, got {args.chips} and {args.trials}")
    rows: list = _kept(args, ap) if args.reuse_independent else []
    for sigma in [] if args.reuse_independent else (float(v) for v in args.values.split(",")):
        for seed in range(args.chips):
            for mode in MODES:
                rows.append(independent_chip(seed, sigma, mode, args.trials))
        print(f"independent, {sigma} nm: done", flush=True)
    rows = twin_rows() + rows  # read last: the twin's records may be written while the independent chips run
    cmd = (
        f"python -m tools.benchmarks.default_bringup --chips {args.chips} --trials {args.trials} "
        f"--values {args.values} --out {args.out}"
    )
    record = {
        "schema": SCHEMA,
        "command": cmd,
        "twin_records": {f"{b} {m}": f for (b, m), f in TWIN.items() if (ROOT / f / "sweep.csv").is_file()},
        "summary": summarise(rows),
        "chips": rows,
    }
    atomic_write_json(args.out, record)  # the folder is made where it is missing
    return 0


def _kept(args, ap) -> list:
    """The independent chips of the record at ``--out``, which must have been made with the same options."""
    import json

    try:
        old = json.loads(Path(args.out).read_text())
    except (OSError, ValueError) as e:
        ap.error(f"--reuse-independent: cannot read the record {args.out} ({e})")
    want = f"--chips {args.chips} --trials {args.trials} --values {args.values} "
    if old.get("schema") != SCHEMA or want not in old.get("command", ""):
        ap.error(f"--reuse-independent: {args.out} was not made with {want.strip()}")
    return [r for r in old.get("chips", []) if r.get("bank") == "independent 4x4"]


if __name__ == "__main__":
    sys.exit(main())
