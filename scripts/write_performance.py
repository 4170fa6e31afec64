"""Write docs/performance.md from the records of the comparison, scale and calibration benchmarks.

Every number on the page is read from one of these files; the command that wrote each file is
printed next to its table (and stored in the file):

    docs/data/compare/compare.json       chil compare --out docs/data/compare --sizes 2,16,64 --trials 10
    docs/data/compare/1024/compare.json  chil compare --out docs/data/compare/1024 --sizes 1024 --trials 3 \
                                             --temperatures ""
    docs/data/compare/variants.json      python benchmarks/speed_variants.py --out docs/data/compare/variants.json
    docs/data/compare/variants-paper-preparation.json   ... --sizes 16,64 --variants independent --preparation paper
    benchmarks/scale_precision.json      python benchmarks/scale_precision.py --rings 16,1024,8192,65536 --trials 4 ...
    benchmarks/scale_precision_plan.json python benchmarks/scale_precision.py --plan auto --rings 8192,65536 ...
    benchmarks/iteration_cost.json       OMP_NUM_THREADS=1 ... python benchmarks/iteration_cost.py --out ...
    benchmarks/scaling.json              OMP_NUM_THREADS=1 ... python benchmarks/scaling.py ... (scripts/performance_scaling.py)
    benchmarks/prepare_profile.json      OMP_NUM_THREADS=1 python benchmarks/prepare_profile.py --rings 1024,65536 ...
    benchmarks/calibration_budget.json   python benchmarks/calibration_budget.py --targets 8 --seeds 0,1,2 --out ...

The sections of docs/performance.md that other commands own (``### Large dies: the physics, and
the generator defaults`` and ``## Yield against fabrication spread (Dask)``) are copied through
unchanged. Usage: python scripts/write_performance.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from performance_scaling import scaling_section

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "performance.md"
KEPT = ("### Large dies: the physics, and the generator defaults", "## Yield against fabrication spread (Dask)")
METHODS = ("chil", "chil-lineshape", "chil-fast")


def load(rel: str) -> dict:
    path = ROOT / rel
    if not path.is_file():
        raise SystemExit(f"{rel} is missing: run the command listed in scripts/write_performance.py first")
    return json.loads(path.read_text())


def f(v, fmt=".2f", none="-"):
    return none if v is None else format(v, fmt)


def it(v, reached=None):
    s = "-" if v is None else f"{v:g}"
    return s if reached is None or reached == 1.0 else f"{s} ({reached:.0%})"


def table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def kept_sections() -> str:
    text = DOC.read_text() if DOC.is_file() else ""
    starts = sorted(i for i in (text.find(h) for h in KEPT) if i >= 0)
    return text[starts[0] :].rstrip() + "\n" if starts else ""


def methods_section() -> str:
    from chil.control import DEFAULT_METHOD
    from chil.control import METHODS as REG

    rows = [
        (
            f"`{s.name}`" + (" (default)" if s.name == DEFAULT_METHOD else ""),
            s.summary,
            s.source,
            "one shot"
            if s.calibrate is not None and not s.options
            else f"patience {s.stop.patience}, at most {s.stop.max_iterations}",
        )
        for s in REG.values()
    ]
    return "## Methods\n\n`chil program --method NAME` (the registry, `chil.control.registry`):\n\n" + table(
        ("method", "what it does", "source", "default stop"), rows
    )


def _aligned(r: dict) -> bool:
    """Did the initialisation align the bank? W = 0 reached to 8 bits on the twin; on the independent chip, whose
    dips are 13-23 dB deep (a W = 0 floor of 0.005-0.045), to 4.5 bits."""
    return r["init_bits"] >= (4.5 if r["variant"] == "independent" else 8.0)


def variants_section() -> str:
    d = load("docs/data/compare/variants.json")
    rows, fast = [], []
    for r in d["records"]:
        m = r["methods"]
        rows.append(
            [f"{r['rings']:,}", r["variant"], f"{r['init_bits']:.2f} ({r['init_flagged_rings']})"]
            + [it(m[k]["median_iterations_to_9bit"], m[k]["reached_9bit"]) for k in METHODS]
            + [f"{m[k]['true_bits']:.2f}" for k in METHODS]
            + [str(m["chil-fast"]["readings"])]
        )
        if _aligned(r):
            fast.append((r["rings"], r["variant"], m["chil-fast"]["median_iterations_to_9bit"]))
    worst = max((x[2] for x in fast if x[2] is not None), default=None)
    failed = [
        f"{r['rings']:,} rings {r['variant']} (W = 0 at {r['init_bits']:.2f} bits, {r['init_flagged_rings']} "
        f"ring(s) flagged)"
        for r in d["records"]
        if not _aligned(r)
    ]
    hdr = (
        ["rings", "physics", "init bits at W = 0 (flagged)"]
        + [f"{k} it. to 9 bit" for k in METHODS]
        + [f"{k} true bits" for k in METHODS]
        + ["chil-fast readings"]
    )
    return f"""## Speed to precision: iterations to 9 measured bits, on the twin and on other physics

    {d["command"]}

Same chip, targets and noise seed for the three methods of each row; `chil` = the paper's rule,
`chil-lineshape` = the default before this release's crosstalk Jacobian, `chil-fast` = the default.
Iterations = median control updates to the first iterate at 9 measured bits (in brackets the
fraction of trials that got there when not all did); true bits pooled over all trials at the
final controls. Physics: `xt-shape` another crosstalk kernel, `xt-2x` twice the crosstalk,
`noise-2x` twice the reading and spectrum noise, `independent` the chip model of
tests/independent_chip.py (see the benchmark's docstring for the parameters).

{table(hdr, rows)}

Where the initialisation aligned every ring, chil-fast needed at most **{f(worst, "g")}** iterations
(median) at every size and on every physics variant. Rows whose initialisation failed (the
initialisation is not the programming method's, and all three methods start from it) are not a
programming result: {"; ".join(failed) if failed else "none"}. The initialisation flags rings of the
independent chip because W = 0 is below their dip's floor, not because they are misaligned."""


def compare_section() -> str:
    out = []
    for rel in ("docs/data/compare/compare.json", "docs/data/compare/1024/compare.json"):
        d = load(rel)
        rows = []
        for r in d["records"]:
            q = r["ratio_to_chil"] or {}
            dt = (
                "not tested"
                if not d["temperature_offsets_K"]
                else ("N/A" if r["delta_T_C"] is None else f"{r['delta_T_C']:g}")
            )
            rows.append(
                [
                    f"{r['rows'] * r['cols']:,}",
                    r["method"],
                    f"{r['bits']:.2f}",
                    f"{r['true_bits']:.2f}",
                    f"{r['reached_9bit']:.0%}",
                    it(r["iterations_to_9bit"]),
                    r["readings"],
                    r["readings_with_calibration"],
                    f"{r['lab_time_s']:.1f}",
                    f"{r['programming_lab_time_s']:.2f}",
                    f"{r['cpu_time_s']:.2f}",
                    f(q.get("iterations_to_9bit")),
                    f(q.get("readings")),
                    f(q.get("readings_with_calibration")),
                    f(q.get("lab_time_s")),
                    f(q.get("cpu_time_s")),
                    dt,
                ]
            )
        out.append(
            f"    {d['command']}\n\n"
            + table(
                (
                    "rings",
                    "method",
                    "bits",
                    "true bits",
                    "reached 9 bit",
                    "it. to 9 bit",
                    "readings",
                    "readings with calib.",
                    "bench s",
                    "programming bench s",
                    "CPU s",
                    "it. / chil",
                    "readings / chil",
                    "readings w. calib. / chil",
                    "lab time / chil",
                    "CPU / chil",
                    "delta T C",
                ),
                rows,
            )
        )
    return """## Every method side by side: `chil compare`

One fabricated chip per size, characterised and initialised once the way `chil program` prepares a
cold chip (`chil.prepare`: the fast preparation on paper-4x4 and on its 2-ring
cut, the tracked initialisation on generated banks: 64 = `generated_bank(8, 8)`, 1 024 = `generated_bank(64, 16, **LARGE_DIE)`); every
registered method then programs the same random targets from it and stops at 9 measured bits
(or by its own patience). "readings" = power-meter readings of the programming run; "with calib."
adds the model, the initialisation or the lookup tables; lab time = the twin's clock, calibration
included (programming alone in its own column); CPU = process time of calibration + programming;
"/ chil" = ratio to the paper's rule in the same run; delta T = the largest tested chip-temperature
offset (0.5, 1, 2, 4 K) at which 9 bits are still reached with the calibration taken at 0 K.
Trials run in lock-step on a batched twin, so a batched reading counts once.

""" + "\n\n".join(out)


def scale_section() -> str:
    d = load("benchmarks/scale_precision.json")
    rows = []
    for r in d["records"]:
        row = [
            f"{r['rings']:,}",
            f"{r['rows']} x {r['cols']}",
            f"{r['calibration_spectra']} / {r['calibration_readings']}",
            f"{r['calibration_lab_time_s']:.0f}",
            f"{r['model_cpu_s']:.1f} + {r['init_cpu_s']:.1f}",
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
        "prepare CPU s (model + init)",
        "rings flagged at init",
    ]
    for m in METHODS:
        hdr += [f"{m} bits / true", f"{m} it. to 9 bit", f"{m} true bits, usable rings"]
    big = d["records"][-1]
    return f"""## Precision against size, up to 65 536 rings

    {d["command"]}

Generated banks (`compare_params`; `LARGE_DIE` from 256 rings on), the default model procedure and
the tracked initialisation, from a cold chip; bits pooled over all rings and trials (measured /
true); "usable rings" = true bits over the rings the initialisation could align (those it flagged,
fabrication outliers pushed past their laser at P = 0, left out as a bench would map them out).

{table(hdr, rows)}

{_outliers(d["records"])}

At {big["rings"]:,} rings chil-fast reaches the pooled 9 measured bits in a median of
**{f(big["chil-fast"]["median_iterations_to_9bit"], "g")}** iterations ({big["chil-fast"]["reached_9bit"]:.0%} of
trials; goal <= 4), the line-shape method in {f(big["chil-lineshape"]["median_iterations_to_9bit"], "g")} and the
paper's rule in {f(big["chil"]["median_iterations_to_9bit"], "g")} ({big["chil"]["reached_9bit"]:.0%} of trials)."""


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
    d = load("benchmarks/scale_precision_plan.json")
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
                ", ".join(sorted(set(r["status"]))),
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
        "status",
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
    plain = {r["rings"]: r for r in load("benchmarks/scale_precision.json")["records"]}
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
    d = load("benchmarks/iteration_cost.json")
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
    d = load("benchmarks/prepare_profile.json")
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
`prototype` = benchmarks/calibration_budget.py's initialisation on a twin that reads every row per
sweep. CPU of the parts is cumulative (cProfile, process time; a reading inside the alignment counts
in both).

{
        table(
            ["rings", "pipeline", "model CPU s", "init CPU s", "spectra", "readings", "bench s", "init bits", "flagged"]
            + [f"{p} CPU s" for p in parts],
            rows,
        )
    }"""


def budget_section() -> str:
    d = load("benchmarks/calibration_budget.json")
    groups: dict = {}
    for r in d["records"]:
        groups.setdefault((r["chip"], r["pipeline"]), []).append(r)
    rows = []
    for (chip, pipe), rs in groups.items():

        def med(key, sub=None, rs=rs):
            return float(np.median([(x[sub][key] if sub else x[key]) for x in rs]))

        rows.append(
            [
                chip,
                pipe,
                f"{med('spectra', 'model'):g} / {med('readings', 'model'):g}",
                f"{med('lab_time_s', 'model'):.2f}",
                f"{med('spectra', 'init'):g} / {med('readings', 'init'):g}",
                f"{med('lab_time_s', 'init'):.2f}",
                f"{med('median_iterations_to_9bit'):g}",
                f"{med('median_lab_time_s'):.2f}",
                f"{med('true_bits'):.2f}",
                f"**{med('total_lab_time_s'):.2f}**",
            ]
        )
    return f"""## Calibration that costs spectra, not time: lab time to 9 bits on paper-4x4

    {d["command"]}

Model + initialisation + programming one target to 9 measured bits (its verification reading
included), medians over {len({r["seed"] for r in d["records"]})} chips and {d["targets"]} targets each, on the
bench clock with the documented instrument times (`chil params`: 0.5 s per spectrum sweep, 10 ms settle per
heater update, 1 ms per reading; the independent chip 1 s, 20 ms, 2 ms). Pipelines and the prototype
initialisation: benchmarks/calibration_budget.py.

{
        table(
            (
                "chip",
                "pipeline",
                "model spectra / readings",
                "model bench s",
                "init spectra / readings",
                "init bench s",
                "programming it. to 9 bit",
                "programming bench s",
                "true bits",
                "total bench s",
            ),
            rows,
        )
    }"""


def _budget(chip_prefix: str, pipeline: str, key: str, sub: str | None = None) -> float:
    rs = [
        r
        for r in load("benchmarks/calibration_budget.json")["records"]
        if r["chip"].startswith(chip_prefix) and r["pipeline"] == pipeline
    ]
    return float(np.median([(r[sub][key] if sub else r[key]) for r in rs]))


def notes_section() -> str:
    osa, multi = "twin paper-4x4, 1 row", "twin paper-4x4, every row"
    prof = {(r["rings"], r["pipeline"]): r for r in load("benchmarks/prepare_profile.json")["records"]}
    big = max(n for n, _ in prof if all((n, k) in prof for k in ("before", "today", "prototype")))
    before, today, proto = prof[(big, "before")], prof[(big, "today")], prof[(big, "prototype")]
    b = {
        "i_osa_today": _budget(osa, "readings-model", "lab_time_s", "init"),
        "i_osa_proto": _budget(osa, "prototype", "lab_time_s", "init"),
        "s_osa_today": _budget(osa, "readings-model", "spectra", "init"),
        "s_osa_proto": _budget(osa, "prototype", "spectra", "init"),
        "i_multi_today": _budget(multi, "readings-model", "lab_time_s", "init"),
        "i_multi_proto": _budget(multi, "prototype", "lab_time_s", "init"),
        "t_before": _budget(osa, "before", "total_lab_time_s"),
        "t_readings": _budget(osa, "readings-model", "total_lab_time_s"),
        "t_osa_proto": _budget(osa, "prototype", "total_lab_time_s"),
        "t_multi_proto": _budget(multi, "prototype", "total_lab_time_s"),
        "it_proto": _budget(osa, "prototype", "median_iterations_to_9bit"),
        "it_coupling": _budget(osa, "prototype+coupling", "median_iterations_to_9bit"),
        "t_osa_default": _budget(osa, "default", "total_lab_time_s"),
        "s_osa_default": _budget(osa, "default", "spectra", "model") + _budget(osa, "default", "spectra", "init"),
        "t_multi_default": _budget(multi, "default", "total_lab_time_s"),
        "t_vb_default": _budget("virtual bench", "default", "total_lab_time_s"),
    }
    for n in (16, 64):
        rec = next(
            r
            for r in load("docs/data/compare/variants.json")["records"]
            if r["rings"] == n and r["variant"] == "independent"
        )
        b[f"it_indep{n}"] = rec["methods"]["chil-fast"]["median_iterations_to_9bit"]
    paper_prep = load("docs/data/compare/variants-paper-preparation.json")
    b["cmd_paper"] = paper_prep["command"]
    for r in paper_prep["records"]:
        b[f"it_indep{r['rings']}_paper"] = r["methods"]["chil-fast"]["median_iterations_to_9bit"]
    variants = load("docs/data/compare/variants.json")["records"]
    first = [r["methods"]["chil-fast"]["bits_per_iteration"][1] for r in variants if _aligned(r)]
    v = {"lo": min(first), "hi": max(first)}
    twin_sweeps = proto["parts_cpu_s"].get("twin spectra (multi-row)", 0)
    b["proto_rest"] = proto["model_cpu_s"] + proto["init_cpu_s"] - twin_sweeps
    return f"""## How chil-fast reaches 9 bits in three iterations

`chil-fast` (`control/methods/chil_fast/chil_fast.py`, with `control/methods/chil_fast/coupling.py` and `control/methods/chil_fast/rowshape.py`) keeps ChiL's
principle, one shared one-ring model and every ring updated at once from the identity readings, and
uses more of what each reading says:

* **the one-ring model's inverse, row by row**: each reading is divided by the model's Lorentzian tails
  of the row's other rings at their current detunings (channel wavelengths from the model's record),
  then mapped to the ring's own detuning, which is linear in P; a ring that starts at the bottom of
  its dip (the initialisation's W = 0 alignment) shows its own dip depth there;
* **the crosstalk a step caused, learned from the readings**: every step moved every ring's detuning by
  its own heater and its neighbours'. The controller fits one translation-invariant operator for the
  die, a near-neighbour table (4 symmetric offsets) plus one coefficient per shell of Chebyshev distance
  (1, 2], (2, 4], (4, 8], ... (two coefficients on banks of fewer than about 60 rings), and every
  ring's efficiency, by weighted least squares over all rings of all steps so far (N equations per step
  for about 2 log2(size) unknowns; a Gaussian prior keeps it physical when the steps say little). It
  never reads the twin's kernel;
* **a Newton step on the coupled bank**: gains (I + K) dP = d - d_target is solved by conjugate gradients
  with K applied by FFT (O(N log N)); rings the heater limits stop, and rings whose step would need
  P < 0 (they switch to the right branch in that step, Supplementary 7 predicted rather than observed),
  are corrected to first order in K;
* **the branch plan**: of the four sign combinations of a ring's last two readings, the one that best
  matches the step's plan is taken when it beats the assumed one clearly, so a ring that started red
  of its laser is recognised after one step;
* **averaged readings** from the first step on (16 per measurement, 16 ms per column on the twin's
  clock: the reading noise of one step is the error of the next).

The first step still pays for the crosstalk nobody has measured yet ({v["lo"]:.1f}-{v["hi"]:.1f} measured
bits after it on the aligned rows of the physics table); the second learns it from that step.

Under faults the same controller stays robust (docs/reliability.md): a ring whose channel another ring's
dip shadows is held and left out of the stop rule (`Ask.held`), and a step in which a ring did not respond
to its own heater, or whose moves the fit mispredicts by far more than the others', is left out of the
crosstalk fit.

## The preparation `chil program` runs, and the 5 s goal

`chil program`, `chil demo`, `chil track`, the bench path and the Python API prepare a cold chip with
`chil.prepare` (the `default` pipeline of the calibration table); the paper's
figures keep the paper's preparation. What it does, from the measurements of the prototype pipelines:

1. **The model's cold sweep is the initialisation's**: one spectrum per row, taken once.
2. **Readings before spectra**: before each spectral correction one reading of every ring; when every
   weight is below `ALIGNED_WEIGHT` (each ring within about 1.5 line widths of its laser) the W = 0
   alignment by readings (the paper's rule) takes over and no correction sweep is taken. On the paper
   chip no correction sweep is needed; on generated banks the heaters' common-mode crosstalk leaves the
   rings far off and the rounds run (banks above 64 rings use the tracked initialisation).
3. **No aligned-spectra sweep** at the end (a diagnostic the figures take, programming does not need).

The trade: on the independent chip model the fast preparation leaves the rings less well centred (its
dips are deep and noisy), and chil-fast needs {b["it_indep16"]:g} (16 rings) and {b["it_indep64"]:g} (64 rings)
iterations to 9 bits in the physics table above, and {b["it_indep16_paper"]:g} / {
        b["it_indep64_paper"]:g} with the paper's
preparation (`{b["cmd_paper"]}`); the first spectral correction is kept because skipping it too cost that
model a further iteration.

The prototype's coupled spectral correction and its measured crosstalk handed to `chil-fast`
(`StartHint.coupling`, {b["it_proto"]:g} -> {b["it_coupling"]:g} iterations) stay in the benchmark: the reading check
made the correction sweep unnecessary on the 4 x 4 chips, and the prior is not wired into `chil program`.

Total lab time to 9 bits on paper-4x4 (median): {b["t_before"]:.2f} s on main before this release,
{b["t_readings"]:.2f} s with the readings model alone, **{b["t_osa_default"]:.2f} s** with the default preparation
(one row per sweep, the twin's default ASE + OSA; {b["s_osa_default"]:g} spectra) and **{b["t_multi_default"]:.2f} s**
with every row in one sweep; the issue's goal is <= 5 s ({"met" if b["t_osa_default"] <= 5 else "**not met**"} with
the twin's default instrument times); on the virtual bench of examples/paper-bench.toml:
{b["t_vb_default"]:.2f} s (wall time in interface calls).

**The twin's default for the bench chil drives** should be `spectrum_rows_per_sweep` >= rows (every row in
one sweep): chil's bench (examples/paper-bench.toml) sweeps one N7776C laser and logs every output row on
the N7744C's ports from the laser's trigger, which the Keysight N774xC multiport power meter's logging
application does on all ports at once ("often used together with single-measurement input triggering
for synchronized measurement ... especially for spectral measurements with a tunable laser", Keysight
N774xC/N7744A user's guide; the laser's wavelength log: N777xC programming guide, `:WAVelength:SWEep:LLOGging`).
The paper's ASE + OSA (Supplementary 4) reads one row per sweep; keep it as the `paper` option.

Preparation CPU at {big:,} rings: {before["model_cpu_s"] + before["init_cpu_s"]:.0f} s before this release
(model {before["model_cpu_s"]:.0f} s, initialisation {before["init_cpu_s"]:.0f} s), {
        today["model_cpu_s"] + today["init_cpu_s"]:.0f} s today, {
        proto["model_cpu_s"] + proto["init_cpu_s"]:.0f} s with the prototype on a
twin that reads every row per sweep (goal of the issue: <= 60 s: **not reached**). Of today's,
{today["parts_cpu_s"].get("twin spectra (multi-row)", 0):.0f} s are the twin simulating its spectra (a
one-row-per-sweep twin evaluates the whole bank once per row, {today["spectra"]:,} times) and
{today["parts_cpu_s"].get("dip finding", 0):.0f} s the per-row dip finding. Of the prototype's,
{proto["parts_cpu_s"].get("twin spectra (multi-row)", 0):.0f} s are the twin simulating its two sweeps
(every row's transmission on the 2 pm scan grid: {proto["rings"]:,} rings x the grid's points) and
{proto["parts_cpu_s"].get("dip finding", 0):.0f} s the dip finding: what the controller itself spends
is the remaining {b["proto_rest"]:.0f} s; on a bench the sweeps are the instruments' time, not the computer's."""


def main() -> None:
    kept = kept_sections()
    parts = [
        "# Performance: speed to precision, every method side by side, scale, calibration cost\n\n"
        "Written by `python scripts/write_performance.py` from the records named with each table (never by hand);\n"
        "each table prints the command that regenerates its record. Machine: 2 shared CPU cores; CPU times are\n"
        "process times of one core, wall times include waiting for the CPU.",
        methods_section(),
        variants_section(),
        compare_section(),
        scale_section(),
        scale_plan_section(),
        iteration_section(),
        scaling_section(),
        profile_section(),
        budget_section(),
        notes_section(),
        kept.strip(),
    ]
    DOC.write_text("\n\n".join(p for p in parts if p) + "\n")
    print(DOC)


if __name__ == "__main__":
    main()
