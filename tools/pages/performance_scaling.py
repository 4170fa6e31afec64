"""The scaling section of docs/performance.md, written from docs/data/benchmarks/scaling.json (and the record of the code
before the twin's scaling work, docs/data/benchmarks/scaling_before.json, where it exists): see tools/benchmarks/scaling.py."""

from __future__ import annotations

import json

from tools.pages.pagekit import ROOT

RECORD, BEFORE = "docs/data/benchmarks/scaling.json", "docs/data/benchmarks/scaling_before.json"
FLAT_FROM = 1024  # the range for "cost per ring flat within 2x": 1 024 to 65 536 rings
ITERATION_GOAL_S = 0.1
PREPARATION_GOAL_S = 30.0  # issue 22: the preparation without a plan at 65 536 rings, one core
REDRAW = f"python -m tools.benchmarks.scaling --redraw --out {RECORD} --before {BEFORE}"


def _load(rel: str) -> dict | None:
    path = ROOT / rel
    return json.loads(path.read_text()) if path.is_file() else None


def _table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(out + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def _by(records) -> dict:
    return {(r["stage"], r["rings"]): r for r in records}


def _cpu(v: float) -> str:
    return f"{v:.3g}" if v < 100 else f"{v:.0f}"


def _spread(recs: dict, stage: str, sizes) -> str:
    """Largest over smallest CPU per ring from FLAT_FROM rings on (1.0: flat), and where the largest is."""
    per = {n: recs[(stage, n)]["cpu_s"] / n for n in sizes if n >= FLAT_FROM and (stage, n) in recs}
    if len(per) < 2:
        return "-"
    hi = max(per, key=lambda n: per[n])
    return f"{max(per.values()) / min(per.values()):.1f} (most at {hi:,})"


def _ratio(before: dict, now: dict) -> str:
    return f"{before['cpu_s'] / now['cpu_s']:.1f}"


def scaling_section() -> str:
    d = _load(RECORD)
    if d is None:
        raise SystemExit(f"{RECORD} is missing: run the commands in tools/benchmarks/scaling.py's docstring first")
    recs = _by(d["records"])
    before = _load(BEFORE)
    old = _by(before["records"]) if before else {}
    stages = list(dict.fromkeys(r["stage"] for r in d["records"]))
    sizes = sorted({r["rings"] for r in d["records"]})
    big = max(sizes)
    head = ["stage"] + [f"{n:,}" for n in sizes]
    cpu_rows = [[s] + [_cpu(recs[(s, n)]["cpu_s"]) if (s, n) in recs else "-" for n in sizes] for s in stages]

    def per_ring(s, n):
        return f"{recs[(s, n)]['cpu_s'] / n * 1e6:.3g}" if (s, n) in recs else "-"

    per_rows = [[s, *(per_ring(s, n) for n in sizes), _spread(recs, s, sizes)] for s in stages]
    per_head = head + [f"spread {FLAT_FROM:,}+"]
    then = [
        [s, f"{n:,}", _cpu(old[(s, n)]["cpu_s"]), _cpu(recs[(s, n)]["cpu_s"]), _ratio(old[(s, n)], recs[(s, n)])]
        for s in stages
        for n in sorted({4096, max(m for (t, m) in recs if t == s)})
        if (s, n) in old and (s, n) in recs
    ]
    then_table = (
        f"\n\nBefore (commit {(before or {}).get('measured_code')}) and now, CPU s:\n\n"
        + _table(("stage", "rings", "before", "now", "before / now"), then)
        if then
        else ""
    )

    def mem(r):
        traced = "-" if r.get("traced_MB") is None else f"{r['traced_MB']:.3g}"
        return f"{traced} / {r['rss_MB']:.3g}"

    mem_rows = [[s] + [mem(recs[(s, n)]) if (s, n) in recs else "-" for n in sizes] for s in stages]
    used = sorted({r["command"] for r in d["records"]})
    commands = "\n".join(f"    {d['commands'][i]}" for i in used)
    before_note = (
        f"\n\nBefore the twin's scaling work (commit {before['measured_code']}, the same benchmark, as it was run then"
        " from `benchmarks/`; today `python -m tools.benchmarks.scaling`, writing to `docs/data/benchmarks/`):\n\n"
        + "\n".join(f"    {before['commands'][i]}" for i in sorted({r["command"] for r in before["records"]}))
        if before
        else ""
    )
    return f"""## Cost against size: every stage of the twin and of bring-up

{commands}{before_note}

Banks of 16, 64 and 256 rings are square (the paper chip, 8 x 8, 16 x 16), larger ones rows x 16
(`compare_params`, the scale study's banks); every (bank, stage) runs in its own one-thread process.
`reading` = one reading of every row with one channel lit; `spectra` = one spectrum sweep of every row on
the bring-up's scan grid; `iteration` = one iteration of the default method, split into the twin's share
(apply the controls, `cols` readings) and the controller's; `model`, `preparation` (no plan) and `bring-up`
(identification, channel plan, initialisation) call `build_model`, `chil.prepare(chip, bringup="none")` and `bring_up` on a cold
chip. The stages are described in tools/benchmarks/scaling.py. 2 shared CPU cores, other work ran beside it: one
number can be off by up to 2x (the before record was measured in an earlier session, under its own load).

![CPU per ring and memory of every stage against ring count](figures/scaling.png)

*CPU per ring (left) and peak memory (right) of every stage against ring count, one core; dashed: the
same stages on the code before this work. Drawn by `{REDRAW}`.*

CPU seconds per stage:

{_table(head, cpu_rows)}

CPU per ring (us); "spread" = the largest over the smallest CPU per ring from {FLAT_FROM:,} rings on (1.0 is
flat; the issue asks for at most 2):

{_table(per_head, per_rows)}{then_table}

Memory (MB): `tracemalloc` peak of the stage (for the iteration: of the whole iteration) / how far the stage
raised the process's peak resident set ("-": not traced):

{_table(head, mem_rows)}

{_findings(recs, big)}{_eigen()}"""


EIGEN = ("docs/figures/fig4-64/fig4.json", "docs/figures/fig4-64-pairs10/fig4.json")
EIGEN_GOAL_S = 300.0


def _eigen() -> str:
    """The 64 x 64 eigen-solver's CPU (power iteration + deflation, every product on the twin) from its records."""
    rows = []
    for rel in EIGEN:
        d = _load(rel)
        if d is None or "64" not in d.get("sizes", {}):
            continue
        r = d["sizes"]["64"]
        verdict = (
            ""
            if r["n_pairs"] < 10
            else (" (goal <= 5 min: met)" if r["cpu_time_s"] <= EIGEN_GOAL_S else " (goal <= 5 min: **not met**)")
        )
        rows.append(
            f"* `{d['command']}`: {r['n_matrices']} matrices, their first {r['n_pairs']} pairs, "
            f"{r['cpu_time_s']:.0f} s of CPU for the decomposition{verdict}, "
            f"{r['cost']['readings']:,} readings per matrix"
        )
    if not rows:
        return ""
    return (
        "\n\nThe 64 x 64 eigen-solver (docs/computing.md; 256 tiles on the 4 x 4 bank; the passes of every product, "
        "all tiles, read with one `measure_sequence` call of the twin; each deflated matrix programmed tile by tile "
        "with the paper's rule):\n\n" + "\n".join(rows)
    )


def _findings(recs: dict, big: int) -> str:
    out = []
    twin, ctrl = recs.get(("iteration (twin)", big)), recs.get(("iteration (controller)", big))
    if twin and ctrl:
        total = twin["cpu_s"] + ctrl["cpu_s"]
        verdict = "met" if total <= ITERATION_GOAL_S else "**not met**"
        out.append(
            f"At {big:,} rings one iteration takes {total:.3f} s of CPU: the twin {twin['cpu_s']:.3f} s, the "
            f"controller {ctrl['cpu_s']:.3f} s (goal <= {ITERATION_GOAL_S} s: {verdict})."
        )
    reading = recs.get(("reading", big))
    if reading and "phase_cpu_s" in reading:
        out.append(
            f"A reading of the whole bank takes {reading['cpu_s'] * 1e3:.2f} ms, of which "
            f"{reading['phase_cpu_s'] * 1e3:.2f} ms turn every ring's round-trip phase by the temperature's (the "
            "heater's phase, and its cosine and sine, are computed once per setting and shared by its readings; "
            "the temperature wanders between readings; chil/twin/phase.py) and "
            f"{reading['noise_cpu_s'] * 1e3:.2f} ms are the reading's noise draws (one per ring, in the generator's "
            "order, lit channel or not, so that the same seed gives the same readings); the rest is the "
            "through-port formula at the lit channel, a dozen array operations over the rings."
        )
    spectra = recs.get(("spectra", big))
    if spectra and "grid_points" in spectra:
        out.append(
            f"A sweep of every row evaluates every ring at each of the grid's {spectra['grid_points']:,} points: "
            f"{spectra['cpu_s']:.1f} s at {big:,} rings, {spectra['cpu_s'] / big / spectra['grid_points'] * 1e9:.1f} "
            "ns per ring and point: on a uniform grid the phase is linear in the sample index, so every ring's "
            "denominator d - c cos phi over the grid is the product of a (sqrt L x 3) and a (3 x sqrt L) matrix of "
            "cosines and sines, themselves built by angle addition from a few dozen (chil/physics/grid_spectra.py; "
            "the same numbers as the formula sample by sample to ~1e-12, banks of 1 024 rings and more; smaller banks "
            "keep the formula itself); then the through transmission, the product over each row's rings, the noise "
            "draw of every point, and the dip finding of every row."
        )
    prep = recs.get(("preparation", big))
    if prep:
        verdict = "met" if prep["cpu_s"] <= PREPARATION_GOAL_S else "**not met**"
        spectra_per_row = prep["counters"]["spectra"] / prep["rows"] if "counters" in prep else float("nan")
        out.append(
            f'The preparation without a plan (`chil.prepare(chip, bringup="none")`) of {big:,} rings takes '
            f"{prep['cpu_s']:.1f} s of CPU (goal <= {PREPARATION_GOAL_S:g} s: {verdict}), {spectra_per_row:g} "
            "spectra per row (the cold sweep, the tracked initialisation's four corrections and the aligned sweep "
            "its check reads); "
            + (
                f"one sweep of every row is {spectra['cpu_s']:.1f} s of it."
                if spectra
                else "the sweeps are most of it."
            )
        )
    return "\n".join(out)
