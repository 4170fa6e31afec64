"""docs/performance.md, the methods: every registered method, the speed variants, the comparison of methods."""

from __future__ import annotations

from tools.pages.pagekit import f, table
from tools.pages.pagekit import load as _load


def load(rel: str) -> dict:
    """A record of docs/performance.md (see tools/pages/write_performance.py for the commands)."""
    return _load(rel, writer="tools/pages/write_performance.py")


def it(v, reached=None):
    """Iterations as the tables print them, with the share of trials that reached 9 bit where not all did."""
    s = "-" if v is None else f"{v:g}"
    return s if reached is None or reached == 1.0 else f"{s} ({reached:.0%})"


METHODS = ("chil", "chil-lineshape", "chil-fast")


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


def aligned(r: dict) -> bool:
    """Did the initialisation align the bank? W = 0 reached to 8 bits on the twin; on the independent chip, whose
    dips are 13-23 dB deep (a W = 0 floor of 0.005-0.045), to 4.5 bits."""
    return r["init_bits"] >= (4.5 if r["variant"] == "independent" else 8.0)


def variants_section() -> str:
    d = load("docs/data/variants/variants.json")
    rows, fast = [], []
    for r in d["records"]:
        m = r["methods"]
        rows.append(
            [f"{r['rings']:,}", r["variant"], f"{r['init_bits']:.2f} ({r['init_flagged_rings']})"]
            + [it(m[k]["median_iterations_to_9bit"], m[k]["reached_9bit"]) for k in METHODS]
            + [f"{m[k]['true_bits']:.2f}" for k in METHODS]
            + [str(m["chil-fast"]["readings"])]
        )
        if aligned(r):
            fast.append((r["rings"], r["variant"], m["chil-fast"]["median_iterations_to_9bit"]))
    worst = max((x[2] for x in fast if x[2] is not None), default=None)
    failed = [
        f"{r['rings']:,} rings {r['variant']} (W = 0 at {r['init_bits']:.2f} bits, {r['init_flagged_rings']} "
        f"ring(s) flagged)"
        for r in d["records"]
        if not aligned(r)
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
    for rel in ("docs/data/compare/small/compare.json", "docs/data/compare/1024/compare.json"):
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
