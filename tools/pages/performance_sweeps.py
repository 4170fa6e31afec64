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

{table(("bank", "chips", "wall s", "CPU s", "goal s", "yield per spread"), rows)}

{COST_OF_THE_JOINT_CHECK}"""


#: What the 4 x 4 sweep's time pays for (the numbers: docs/bring-up.md's records and the issue-23 notes).
COST_OF_THE_JOINT_CHECK = """The 4 x 4 sweep's goal was met (92 s) before the channel plan's joint check (docs/bring-up.md section 2): on
chips of 0.4 nm spread and more, where the spacing rules' channels miss a corner of the target range, the plan now
searches the channels over the FSR circle on the identified rings -- 5-13 CPU s per chip at 0.5-0.8 nm against
under 1 s (`bring_up(chip, joint_max_cols=4)` against `joint_max_cols=0`) -- in exchange for 6-26 points of yield
at 0.4-0.8 nm (the yields above against docs/bring-up.md's records before it). The search's effort
(`chil.control.bringup.plan.joint_plan.PLAN_EFFORT`, the physics limit's first search) has not been tuned down.
The 8 x 8 sweep takes no joint search (rows of eight); its wall time moved with the host's load."""
