"""docs/performance.md, the calibration budget and the notes on what the default method does."""

from __future__ import annotations

import numpy as np

from tools.pages.pagekit import load as _load
from tools.pages.pagekit import table
from tools.pages.performance_methods import aligned


def load(rel: str) -> dict:
    """A record of docs/performance.md (see tools/pages/write_performance.py for the commands)."""
    return _load(rel, writer="tools/pages/write_performance.py")


def it(v, reached=None):
    """Iterations as the tables print them, with the share of trials that reached 9 bit where not all did."""
    s = "-" if v is None else f"{v:g}"
    return s if reached is None or reached == 1.0 else f"{s} ({reached:.0%})"


def budget_section() -> str:
    d = load("docs/data/benchmarks/calibration_budget.json")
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
initialisation: tools/benchmarks/calibration_budget.py.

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
        for r in load("docs/data/benchmarks/calibration_budget.json")["records"]
        if r["chip"].startswith(chip_prefix) and r["pipeline"] == pipeline
    ]
    return float(np.median([(r[sub][key] if sub else r[key]) for r in rs]))


def notes_section() -> str:
    osa, multi = "twin paper-4x4, 1 row", "twin paper-4x4, every row"
    prof = {(r["rings"], r["pipeline"]): r for r in load("docs/data/benchmarks/prepare_profile.json")["records"]}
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
            for r in load("docs/data/variants/variants.json")["records"]
            if r["rings"] == n and r["variant"] == "independent"
        )
        b[f"it_indep{n}"] = rec["methods"]["chil-fast"]["median_iterations_to_9bit"]
    paper_prep = load("docs/data/variants/variants-paper-preparation.json")
    b["cmd_paper"] = paper_prep["command"]
    for r in paper_prep["records"]:
        b[f"it_indep{r['rings']}_paper"] = r["methods"]["chil-fast"]["median_iterations_to_9bit"]
    variants = load("docs/data/variants/variants.json")["records"]
    first = [r["methods"]["chil-fast"]["bits_per_iteration"][1] for r in variants if aligned(r)]
    v = {"lo": min(first), "hi": max(first)}
    twin_sweeps = proto["parts_cpu_s"].get("twin spectra (multi-row)", 0)
    b["proto_rest"] = proto["model_cpu_s"] + proto["init_cpu_s"] - twin_sweeps
    scaling = load("docs/data/benchmarks/scaling.json")["records"]
    plain = [r for r in scaling if r["stage"] == "preparation" and r["rings"] == today["rings"]]
    prep_plain = (
        f'Without the profiler, `chil.prepare(chip, bringup="none")` of the same bank takes {plain[0]["cpu_s"]:.0f} s '
        f"(docs/data/benchmarks/scaling.json; goal <= 30 s: {'met' if plain[0]['cpu_s'] <= 30 else '**not met**'})."
        if plain
        else ""
    )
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

Preparation CPU at {big:,} rings under the profiler (which adds to the Python-heavy parts):
{before["model_cpu_s"] + before["init_cpu_s"]:.0f} s with the paper's model procedure
(model {before["model_cpu_s"]:.0f} s, initialisation {before["init_cpu_s"]:.0f} s), {
        today["model_cpu_s"] + today["init_cpu_s"]:.0f} s with today's, {
        proto["model_cpu_s"] + proto["init_cpu_s"]:.0f} s with the prototype on a
twin that reads every row per sweep. Of today's,
{today["parts_cpu_s"].get("twin spectra (multi-row)", 0):.0f} s are the twin simulating its spectra
({today["spectra"]:,} one-row sweeps, evaluated in blocks of rows) and
{today["parts_cpu_s"].get("dip finding", 0):.0f} s the per-row dip finding. {prep_plain} Of the prototype's,
{proto["parts_cpu_s"].get("twin spectra (multi-row)", 0):.0f} s are the twin simulating its two sweeps
(every row's transmission on the 2 pm scan grid: {proto["rings"]:,} rings x the grid's points) and
{proto["parts_cpu_s"].get("dip finding", 0):.0f} s the dip finding: what the controller itself spends
is the remaining {b["proto_rest"]:.0f} s; on a bench the sweeps are the instruments' time, not the computer's."""
