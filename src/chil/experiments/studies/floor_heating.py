"""Long-range crosstalk floor on large dies: heating of each ring by all other heaters (uniform drive),
and the generator's channel plan (first radius, heater budget) of the banks used in docs/performance.md."""

from __future__ import annotations

from chil.experiments.compare import LARGE_DIE
from chil.experiments.studies import Study
from chil.physics.crosstalk_ops import GridCrosstalk, floor_heating_factor
from chil.twin import generated_bank

_PLANS: dict[str, dict] = {
    "generated_bank(rows=8, cols=8)": dict(rows=8, cols=8),
    "generated_bank(rows=64, cols=16)": dict(rows=64, cols=16),
    "generated_bank(rows=64, cols=16, **LARGE_DIE)": dict(rows=64, cols=16, **LARGE_DIE),
}


def run(*, banks: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    out = []
    for rows, cols in zip(banks[0::2], banks[1::2], strict=True):
        kernels: dict[str, dict] = {
            "default": {},
            "LARGE_DIE": {"crosstalk_floor_length_um": LARGE_DIE["crosstalk_floor_length_um"]},
        }
        for label, kw in kernels.items():
            f = floor_heating_factor(GridCrosstalk.from_params(generated_bank(rows=rows, cols=cols, **kw)))
            out.append({"bank": f"{rows} x {cols}", "kernel": label, **f})
    for label, kw in _PLANS.items():
        p = generated_bank(**kw)
        out.append(
            {"bank": label, "kernel": "plan", "radius0_um": p.radius_um[0], "budget_mW": p.total_power_budget_mW}
        )
    return out


STUDY = Study(
    "floor-heating",
    "heating of each ring by every other heater on generated dies (default and LARGE_DIE floor)",
    run,
    options={"banks": (4, 4, 8, 8, 64, 16, 512, 16, 4096, 16, 256, 256)},
    columns=(
        ("bank", "bank", ""),
        ("kernel", "kernel", ""),
        ("min", "min", ".3f"),
        ("mean", "mean", ".3f"),
        ("max", "max", ".3f"),
        ("radius0_um", "first radius (um)", ".2f"),
        ("budget_mW", "heater budget (mW)", ".0f"),
    ),
)
