"""docs/performance.md's section on the wall time of the yield sweeps (tools/benchmarks/sweep_time.py's record)."""

from __future__ import annotations

from tools.pages.pagekit import ROOT, load, table

RECORD = "docs/data/benchmarks/sweep_time.json"


def sweeps_section() -> str:
    """Wall time and CPU of the 4 x 4 and 8 x 8 yield sweeps against the issue's goals, and their yields."""
    if not (ROOT / RECORD).is_file():
        return ""
    d = load(RECORD)
    rows = []
    for r in d["records"]:
        verdict = "met" if r["wall_s"] <= r["goal_s"] else "**not met**"
        rows.append(
            [
                r["name"],
                r["chips"],
                f"{r['wall_s']:.0f}",
                f"{r['cpu_s']:.0f}",
                f"<= {r['goal_s']:.0f} ({verdict})",
                ", ".join(f"{v}: {y:.0%}" for v, y in r["yield"].items()),
            ]
        )
    commands = "\n".join(f"    {r['name']}: {r['sweep_command']}" for r in d["records"])
    return f"""## Yield sweeps in minutes

    {d["command"]}

Each sweep is `chil sweep` with the default bring-up (`--plan check`) on the embedded Dask cluster (2 workers,
2 shared cores), into a temporary folder; wall = start to written record; CPU = the sweep's processes (the
command and its workers, counted when they end); yield = chips at >= 9 true bits per fabrication spread (nm):

{commands}

{table(("bank", "chips", "wall s", "CPU s", "goal s", "yield per spread"), rows)}"""
