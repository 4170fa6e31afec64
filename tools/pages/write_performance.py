"""Write docs/performance.md from the records of the comparison, scale and calibration benchmarks.

Every number on the page is read from one of these files; the command that wrote each file is
printed next to its table (and stored in the file):

    docs/data/compare/small/compare.json       chil compare --out docs/data/compare/small --sizes 2,16,64 --trials 10
    docs/data/compare/1024/compare.json  chil compare --out docs/data/compare/1024 --sizes 1024 --trials 3 \
                                             --temperatures ""
    docs/data/variants/variants.json      python -m tools.benchmarks.speed_variants --out docs/data/variants/variants.json
    docs/data/variants/variants-paper-preparation.json   ... --sizes 16,64 --variants independent --preparation paper
    docs/data/benchmarks/scale_precision.json      python -m tools.benchmarks.scale_precision --rings 16,1024,8192 --trials 4 ...
    docs/data/benchmarks/scale_precision_plan.json python -m tools.benchmarks.scale_precision --plan auto --rings 8192,65536 ...
    docs/data/benchmarks/iteration_cost.json       OMP_NUM_THREADS=1 ... python -m tools.benchmarks.iteration_cost --out ...
    docs/data/benchmarks/scaling.json              OMP_NUM_THREADS=1 ... python -m tools.benchmarks.scaling ... (tools/pages/performance_scaling.py)
    docs/data/benchmarks/prepare_profile.json      OMP_NUM_THREADS=1 python -m tools.benchmarks.prepare_profile --rings 1024,65536 ...
    docs/data/benchmarks/calibration_budget.json   python -m tools.benchmarks.calibration_budget --targets 8 --seeds 0,1,2 --out ...
    docs/data/benchmarks/sweep_time.json           python -m tools.benchmarks.sweep_time --out ... (tools/pages/performance_sweeps.py)

The sections of docs/performance.md that other commands own (``### Large dies: the physics, and
the generator defaults`` and ``## Yield against fabrication spread (Dask)``) are copied through
unchanged. Usage: python -m tools.pages.write_performance
"""

from __future__ import annotations

from tools.pages.pagekit import ROOT, write_page
from tools.pages.performance_budget import budget_section, notes_section
from tools.pages.performance_methods import compare_section, methods_section, variants_section
from tools.pages.performance_scale import (
    iteration_section,
    profile_section,
    scale_plan_section,
    scale_section,
)
from tools.pages.performance_scaling import scaling_section
from tools.pages.performance_sweeps import sweeps_section

DOC = ROOT / "docs" / "performance.md"
KEPT = ("### Large dies: the physics, and the generator defaults", "## Yield against fabrication spread (Dask)")


def kept_sections() -> str:
    text = DOC.read_text() if DOC.is_file() else ""
    starts = sorted(i for i in (text.find(h) for h in KEPT) if i >= 0)
    return text[starts[0] :].rstrip() + "\n" if starts else ""


def page() -> str:
    """docs/performance.md, written from its records."""
    kept = kept_sections()
    parts = [
        "# Performance: speed to precision, every method side by side, scale, calibration cost\n\n"
        "Written by `python -m tools.pages.write_performance` from the records named with each table (never by hand);\n"
        "each table prints the command that regenerates its record. Machine: 2 shared CPU cores; CPU times are\n"
        "process times of one core, wall times include waiting for the CPU.",
        methods_section(),
        variants_section(),
        compare_section(),
        scale_section(),
        scale_plan_section(),
        iteration_section(),
        scaling_section(),
        sweeps_section(),
        profile_section(),
        budget_section(),
        notes_section(),
        kept.strip(),
    ]
    return "\n\n".join(p for p in parts if p) + "\n"


def main(argv=None) -> int:
    """Write docs/performance.md (``--check``: only say whether it is out of date)."""
    return write_page(DOC, page(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
