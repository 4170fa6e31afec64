"""What bring-up costs in spectra (issue 23 item 6: <= 2 x the no-plan preparation, <= 16 on 4 x 4 and <= 32 on
8 x 8), and what each variant then yields, on the yield sweeps' chips (``chil sweep``'s banks and seeds).

Variants, every one on the same fabricated chips:

* ``none``: the preparation without a plan (the reference of the goal);
* ``check``: the default, ``chil.prepare(chip)``;
* ``auto``: always brought up, binary codes (2 B + 1 identification sweeps), as on main;
* ``auto levels``: always brought up with the level codes (1 + P sweeps,
  :mod:`chil.control.bringup.identify.levels`) and ``economy`` (one cold sweep for the model, the identification
  and the verification; one spectral correction of the initialisation, no drift check).

Each chip is then programmed with the default method on ``--trials`` random targets (as ``chil sweep`` does); it
yields at 9 true bits. Also in the record: the identification sweeps per row that each code needs at larger
banks (from the codes themselves, :func:`column_codes`, :func:`level_codes`), the per-row part of the goal at
65 536 rings. Schema ``chil.bringup-spectra/1``; docs/bring-up.md's table is written from it by
``python -m tools.pages.write_tables``.

    python -m tools.benchmarks.bringup_spectra --chips 8 --values 0.3,0.5,0.8 \\
        --out docs/data/bringup-spectra/bringup-spectra.json
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np
import pandas as pd

from chil.control.bringup.identify.binary_codes import column_codes
from chil.control.bringup.identify.levels import level_codes
from chil.experiments.sweeps import chip_params, task_trials
from chil.files import atomic_write_json
from chil.metrics import bit_precision
from chil.session import Session, prepare
from chil.twin import make_twin

SCHEMA = "chil.bringup-spectra/1"
#: variant -> (bring-up, options of the bring-up)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "none": ("none", {}),
    "check": ("check", {}),
    "auto": ("auto", {}),
    "auto levels": ("auto", {"code": "levels", "economy": True}),
}
#: The goal of issue 23 item 6 per bank (spectra of the whole bring-up).
GOALS = {"4x4": 16, "8x8": 32}


def prepared(chip, variant: str) -> Session:
    """``chip`` prepared by :func:`chil.prepare` with the variant's bring-up and options."""
    bringup, options = VARIANTS[variant]
    return prepare(chip, bringup=bringup, **options)


def one_chip(n: int, sigma: float, seed: int, variant: str, trials: int) -> dict:
    """One sweep chip (bank n x n, spread ``sigma``, ``seed``) prepared in ``variant`` and programmed."""
    task = {"name": "fab_resonance_sigma_nm", "value": sigma, "rows": n, "cols": n, "seed": seed, "trials": trials}
    chip = make_twin(chip_params(task), seed=seed)
    session = prepared(chip, variant)
    trial, targets, p0 = task_trials(task, chip, session.init)
    res = session.on(trial).program(targets, p0_mA2=p0, target_bits=9.0)
    cal = session.calibration
    wrong = None
    if session.plan is not None:
        truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
        err = (session.plan.ring_map.lambda0_nm - truth + fsr / 2) % fsr - fsr / 2
        wrong = int(np.sum(~(np.abs(err) < 0.05)))
    return {
        "bank": f"{n}x{n}",
        "sigma_nm": sigma,
        "seed": seed,
        "variant": variant,
        "preparation": session.preparation,
        "spectra": int(cal.spectra),
        "rows": n,
        "lab_time_s": float(cal.lab_time_s),
        "plan_feasible": None if session.plan is None else bool(session.plan.feasible),
        "rings_misplaced": wrong,
        "true_bits": float(bit_precision(trial.true_weights(res.p_mA2), targets, axis=None)),
    }


def summarise(chips: list) -> list:
    """Per bank, spread and variant: medians and fractions."""
    df = pd.DataFrame(chips)
    out = []
    for (bank, sigma, variant), g in df.groupby(["bank", "sigma_nm", "variant"], sort=False):
        planned = g[g.plan_feasible.notna()]
        out.append(
            {
                "bank": bank,
                "sigma_nm": float(sigma),
                "variant": variant,
                "chips": int(len(g)),
                "median_spectra": float(np.median(g.spectra)),
                "median_spectra_per_row": float(np.median(g.spectra / g.rows)),
                "goal_spectra": GOALS.get(bank),
                "median_lab_time_s": float(np.median(g.lab_time_s)),
                "plan_feasible": float(np.mean(planned.plan_feasible.astype(bool))) if len(planned) else None,
                "rings_misplaced": float(planned.rings_misplaced.sum() / (len(planned) * g.rows.iloc[0] ** 2))
                if len(planned)
                else None,
                "yield": float(np.mean(g.true_bits.fillna(0) >= 9.0)),
            }
        )
    return out


def main(argv=None) -> int:
    """Run every variant on the chips and write the record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chips", type=int, default=8, help="chips per bank and spread")
    ap.add_argument("--trials", type=int, default=8, help="random targets per chip")
    ap.add_argument("--values", default="0.3,0.5,0.8", help="spreads (nm)")
    ap.add_argument("--banks", default="4,8", help="square banks (rings per side)")
    ap.add_argument("--out", default="docs/data/bringup-spectra/bringup-spectra.json")
    args = ap.parse_args(argv)
    if args.chips < 1 or args.trials < 1:
        ap.error(f"--chips and --trials must be >= 1, got {args.chips} and {args.trials}")
    try:
        values = [float(v) for v in args.values.split(",")]
        banks = [int(v) for v in args.banks.split(",")]
    except ValueError:
        ap.error("--values and --banks: numbers separated by commas")
    chips = []
    for n in banks:
        for sigma in values:
            for seed in range(args.chips):
                for variant in VARIANTS:
                    chips.append(one_chip(n, sigma, seed, variant, args.trials))
            print(f"{n}x{n} {sigma} nm: done", flush=True)
    cmd = (
        f"python -m tools.benchmarks.bringup_spectra --chips {args.chips} --trials {args.trials} "
        f"--values {args.values} --banks {args.banks} --out {args.out}"
    )
    per_row = {
        str(cols): {"binary": 2 * int(column_codes(cols).shape[0]) + 1, "levels": 1 + int(level_codes(cols).shape[0])}
        for cols in (4, 8, 16, 64, 256)
    }
    record = {
        "schema": SCHEMA,
        "command": cmd,
        "identification_sweeps_per_row": per_row,
        "summary": summarise(chips),
        "chips": chips,
    }
    atomic_write_json(args.out, record)  # the folder is made where it is missing
    return 0


if __name__ == "__main__":
    sys.exit(main())
