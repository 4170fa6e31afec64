"""What limits the Fig. 4 eigenvalue error on the twin: the same 4 x 4 run with one thing changed at a time.

Every variant decomposes the same ``n_matrices`` random symmetric 4 x 4 matrices (entries in [0, 1])
on the same fabricated bank (:func:`chil.experiments.figures.fig4.solve_size`), and records the three paper
errors, the part of the first eigenvalue's error that the bank's true state explains at the start of
the Rayleigh product (``eigval_error_bank_part_mean``, twin-only ground truth) and the cost. Variants:

* the scaling (fit, the default, against the paper's A / max|A|) and the power iteration's averaging
  (adaptive against fixed), i.e. what each costs in readings averaged and lab time;
* for the paper's scaling: the ChiL correction steps before the Rayleigh product (0, 3, 6, 10), the
  readings averaged (30, 100, 300), and no temperature wander
  (``ambient_wander_K_per_sqrt_s = 0``).
"""

from __future__ import annotations

from pathlib import Path

from chil.apps.mvm import measure_range
from chil.experiments.figures.fig4 import PAPER, solve_size
from chil.experiments.pipeline import trial_chip
from chil.records import atomic_write_json
from chil.session import prepare
from chil.twin import make_twin

__all__ = ["VARIANTS", "run_fig4_limits"]

#: name -> (solve_size options, twin parameter overrides)
VARIANTS: dict[str, tuple[dict, dict]] = {
    "fit, adaptive (default)": ({}, {}),
    "fit, fixed averaging": ({"averaging": "fixed"}, {}),
    "paper, adaptive": ({"scaling": "paper"}, {}),
    "paper, fixed averaging": ({"scaling": "paper", "averaging": "fixed"}, {}),
    "paper, 0 correction steps": ({"scaling": "paper", "correct_steps": 0}, {}),
    "paper, 6 correction steps": ({"scaling": "paper", "correct_steps": 6}, {}),
    "paper, 10 correction steps": ({"scaling": "paper", "correct_steps": 10}, {}),
    "paper, 30 readings averaged": ({"scaling": "paper", "n_average": 30}, {}),
    "paper, 300 readings averaged": ({"scaling": "paper", "n_average": 300}, {}),
    "paper, no temperature wander": ({"scaling": "paper"}, {"ambient_wander_K_per_sqrt_s": 0.0}),
    "fit, no temperature wander": ({}, {"ambient_wander_K_per_sqrt_s": 0.0}),
}

KEYS = (
    "eigvec_error_mean",
    "eigval_error_mean",
    "decomposition_error_mean",
    "eigval_error_bank_part_mean",
    "eigval_error_mean_exact_rayleigh",
    "averaged_readings_per_pair",
    "power_iterations_mean_per_pair",
    "scaling",
    "averaging",
    "correct_steps",
    "cost",
    "cpu_time_s",
)


def run_fig4_limits(
    *,
    out: Path,
    n_matrices: int = 100,
    seed: int = 0,
    n_average: int = 100,
    method: str = "chil",
    variants: dict | None = None,
    command: str | None = None,
) -> dict:
    """Run every variant, write ``fig4_limits.json`` into ``out`` and return the record."""
    from chil.twin import paper_4x4

    variants = VARIANTS if variants is None else variants
    preps: dict = {}
    rows = {}
    for name, (options, overrides) in variants.items():
        key = tuple(sorted(overrides.items()))
        if key not in preps:
            prep = prepare(make_twin(paper_4x4(**overrides), seed=seed), bringup="none", preparation="paper")
            t_range = measure_range(
                trial_chip(prep, 1, seed=seed + 1),
                prep.model,
                p0_mA2=prep.init.p_mA2,
                n_average=n_average,
                method=method,
            )
            preps[key] = (prep, t_range)
        prep, t_range = preps[key]
        opts: dict = {"n_average": n_average, "correct_steps": 3, "scaling": "fit", "averaging": "adaptive"}
        opts |= options
        r = solve_size(
            prep,
            t_range,
            n=4,
            n_matrices=n_matrices,
            seed=seed,
            low=0.0,
            high=1.0,
            tolerance=1e-7,
            max_iterations=300,
            method=method,
            **opts,
        )
        rows[name] = {k: r[k] for k in KEYS} | {
            "n_average": opts["n_average"],
            "twin_overrides": overrides,
            "paper_reached": {k: r[k] <= v for k, v in PAPER.items()},
        }
    record = {
        "figure": "fig4-limits",
        "command": command or f"chil reproduce fig4-limits --out {out}",
        "n_matrices": n_matrices,
        "seed": seed,
        "method": method,
        "matrices": "random symmetric 4 x 4, [0, 1]",
        "paper": PAPER,
        "variants": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "fig4_limits.json", record)
    return record
