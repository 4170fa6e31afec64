"""docs/performance.md, scale: precision and cost against ring count, with and without a plan, one iteration, the
preparation's profile."""

from __future__ import annotations

from tools.pages.pagekit import f, table
from tools.pages.pagekit import load as _load
from tools.pages.performance_methods import METHODS


def load(rel: str) -> dict:
    """A record of docs/performance.md (see tools/pages/write_performance.py for the commands)."""
    return _load(rel, writer="tools/pages/write_performance.py")


def it(v, reached=None):
    """Iterations as the tables print them, with the share of trials that reached 9 bit where not all did."""
    s = "-" if v is None else f"{v:g}"
    return s if reached is None or reached == 1.0 else f"{s} ({reached:.0%})"


def scale_section() -> str:
    d = load("docs/data/benchmarks/scale_precision.json")
    rows = []
    for r in d["records"]:
        row = [
            f"{r['rings']:,}",
            f"{r['rows']} x {r['cols']}",
            f"{r['calibration_spectra']} / {r['calibration_readings']}",
            f"{r['calibration_lab_time_s']:.0f}",
            _prepare_cpu(r),
            r["init_flagged_rings"],
        ]
        for m in METHODS:
            x = r[m]
            row += [
                f"{x['bits']:.2f} / {x['true_bits']:.2f}",
                it(x["median_iterations_to_9bit"], x["reached_9bit"]),
                f"{x['true_bits_usable_rings']:.2f}",
            ]
        rows.append(row)
    hdr = [
        "rings",
        "bank",
        "calibration spectra / readings",
        "calibration bench s",
        "preparation: CPU s (model + init)",
        "rings flagged at init",
    ]
    for m in METHODS:
        hdr += [f"{m} bits / true", f"{m} it. to 9 bit", f"{m} true bits, usable rings"]
    big = d["records"][-1]
    return f"""## Precision against size, up to {big["rings"]:,} rings

    {d["command"]}

Generated banks (`compare_params`; `LARGE_DIE` from 256 rings on), prepared from a cold chip as `chil program`
prepares it (`chil.prepare`: the one-ring model and the initialisation, and a bring-up where its checks call for
one); bits pooled over all rings and trials (measured /
true); "usable rings" = true bits over the rings the initialisation could align (those it flagged,
fabrication outliers pushed past their laser at P = 0, left out as a bench would map them out).

{table(hdr, rows)}

{_outliers(d["records"])}

At {big["rings"]:,} rings chil-fast reaches the pooled 9 measured bits in a median of
**{f(big["chil-fast"]["median_iterations_to_9bit"], "g")}** iterations ({big["chil-fast"]["reached_9bit"]:.0%} of
trials; goal <= 4), the line-shape method in {f(big["chil-lineshape"]["median_iterations_to_9bit"], "g")} and the
paper's rule in {f(big["chil"]["median_iterations_to_9bit"], "g")} ({big["chil"]["reached_9bit"]:.0%} of trials)."""


def _prepare_cpu(r: dict) -> str:
    """How the bank was prepared and its CPU: model + initialisation apart where there was no bring-up."""
    if r.get("model_cpu_s") is None:
        return f"{r['preparation']}: {r['prepare_cpu_s']:.1f}"
    return f"{r.get('preparation', 'fast')}: {r['model_cpu_s']:.1f} + {r['init_cpu_s']:.1f}"


def _outliers(records) -> str:
    notes = []
    for r in records:
        if r["init_flagged_rings"]:
            x = r["chil-fast"]
            notes.append(
                f"at {r['rings']:,} rings {r['init_flagged_rings']} ring(s) that the initialisation flagged "
                f"(fabrication outliers pushed past their laser at P = 0) cap the pooled precision of every "
                f"method (chil-fast {x['bits']:.2f} measured, "
                f"{x['true_bits_usable_rings']:.2f} true bits over the usable rings)"
            )
    if not notes:
        return ""
    return (
        "Flagged rings: " + "; ".join(notes) + ". The stop rule leaves a ring held at a heater limit for 4 "
        "iterations out of the precision it checks, so its iterations to 9 bits can be reached while the "
        "pooled precision of all rings stays below."
    )


def scale_plan_section() -> str:
    d = load("docs/data/benchmarks/scale_precision_plan.json")
    rows = []
    for r in d["records"]:
        per, kept = r["true_bits_per_trial"], r["true_bits_planned_per_trial"]
        reasons = "; ".join(f"{n} x {k}" for k, n in r["plan_unreachable_reasons"].items()) or "-"
        rows.append(
            [
                f"{r['rings']:,}",
                f"{r['rows']} x {r['cols']}",
                f"{r['prepare_cpu_s']:.0f}",
                f"{r['calibration_spectra']} / {r['calibration_lab_time_s']:.0f}",
                "yes" if r["plan_feasible"] else "no",
                f"{r['plan_unreachable_rings']} ({reasons})",
                r["init_flagged_rings"],
                f"{min(per):.2f} - {max(per):.2f}",
                f"{min(kept):.2f} - {max(kept):.2f}",
                f"{sum(b >= 9 for b in kept)} / {len(kept)}",
                f(r["median_iterations_to_9bit"], "g"),
                ", ".join(sorted(set(r["outcome"]))),
            ]
        )
    hdr = [
        "rings",
        "bank",
        "bring-up CPU s",
        "bring-up spectra / bench s",
        "plan finds every ring",
        "rings the plan ruled out",
        "rings flagged at init",
        "true bits per trial, every ring",
        "true bits per trial, rings the plan kept",
        "trials >= 9 bits (kept rings)",
        "it. to 9 bit",
        "outcome",
    ]
    return f"""### Large dies with a channel plan

    {d["command"]}

The same generated banks brought up as `chil program --plan auto` does (`chil.prepare(chip,
bringup="auto")`: one-ring model, ring identification a block of 512 rows at a time, channel plan, lasers
set, initialisation from the plan; see [bring-up.md](bring-up.md)), then the default method on 4
random targets. Precision is pooled over the rings of each trial (true weights); the rings the plan
ruled out are reported and left out of the stop rule, and "rings the plan kept" is the precision
over the others. The twin reads one row per sweep, so the identification's lab time is that of
2 B + 1 sweeps of every row.

{table(hdr, rows)}

{_plan_against_none(d["records"])}"""


def _plan_against_none(records) -> str:
    plain = {r["rings"]: r for r in load("docs/data/benchmarks/scale_precision.json")["records"]}
    parts = []
    for r in records:
        x = plain.get(r["rings"])
        if x is None:
            continue
        parts.append(
            f"at {r['rings']:,} rings {min(r['true_bits_planned_per_trial']):.2f}-"
            f"{max(r['true_bits_planned_per_trial']):.2f} true bits per trial with the plan against "
            f"{x['chil-fast']['true_bits']:.2f} pooled without it ({x['init_flagged_rings']} ring(s) "
            "the initialisation could not align at the design channels)"
        )
    return ("Against the same banks without a plan (the table above): " + "; ".join(parts) + ".") if parts else ""


def iteration_section() -> str:
    d = load("docs/data/benchmarks/iteration_cost.json")
    rows = [
        [
            f"{r['rings']:,}",
            f"{r['rows']} x {r['cols']}",
            r["method"],
            r["crosstalk"],
            f"{r['twin_cpu_s']:.4f}",
            f"{r['controller_cpu_s']:.4f}",
            f"{r['iteration_cpu_s']:.4f}",
            f"{r['iteration_wall_s']:.4f}",
            f"{r['iteration_peak_MB']:.2f}",
            f"{r['bank_MB']:.3f}",
        ]
        for r in d["records"]
    ]
    from chil.control.methods.chil_fast.chil_fast import MEMORY

    fast = [r for r in d["records"] if r["method"] == "chil-fast"][-1]
    return f"""## One iteration at scale: CPU and memory

    {d["command"]}

One iteration = apply the controls and read `cols` noisy readings of the whole twin (the twin's
share; on a bench the instruments do this), then the health monitor and one step of the method
(the controller's share); median of 3 after two warm-up iterations; peak = `tracemalloc` peak of
one more iteration; 2 shared CPU cores (other work ran beside it), process time of one core.

{
        table(
            (
                "rings",
                "bank",
                "method",
                "twin crosstalk",
                "twin CPU s",
                "controller CPU s",
                "total CPU s",
                "wall s",
                "peak MB",
                "bank arrays MB",
            ),
            rows,
        )
    }

At {fast["rings"]:,} rings the default method's controller step takes **{fast["controller_cpu_s"]:.3f} s** of CPU
(goal <= 0.2 s); the twin's readings add {fast["twin_cpu_s"]:.3f} s: every reading evaluates every ring at the
lit channel (the crosstalk heating once per control update), the twin's stages apart in the next
section. Memory is O(N): the controller keeps
{MEMORY} iterates of (controls, detuning, variance) per ring and a crosstalk operator of a few dozen
coefficients applied by FFT; no N x N array exists."""


def profile_section() -> str:
    d = load("docs/data/benchmarks/prepare_profile.json")
    parts = sorted({k for r in d["records"] for k in r["parts_cpu_s"]})
    rows = [
        [
            f"{r['rings']:,}",
            r["pipeline"],
            f"{r['model_cpu_s']:.1f}",
            f"{r['init_cpu_s']:.1f}",
            r["spectra"],
            r["readings"],
            f"{r['lab_time_s']:.0f}",
            f"{r['init_bits']:.2f}",
            r["init_flagged_rings"],
        ]
        + [f(r["parts_cpu_s"].get(p), ".1f") for p in parts]
        for r in d["records"]
    ]
    return f"""## Where preparation time goes

    {d["command"]}

`before` = main before this release (the paper's 16-spectrum model, the initialisation of `chil compare`),
`today` = the default model procedure (one cold sweep and readings) with the same initialisation,
`prototype` = tools/benchmarks/calibration_budget.py's initialisation on a twin that reads every row per
sweep. CPU of the parts is cumulative (cProfile, process time; a reading inside the alignment counts
in both).

{
        table(
            ["rings", "pipeline", "model CPU s", "init CPU s", "spectra", "readings", "bench s", "init bits", "flagged"]
            + [f"{p} CPU s" for p in parts],
            rows,
        )
    }"""
