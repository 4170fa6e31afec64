"""Side-by-side comparison of every programming method on one twin (``chil compare``).

For one bank size, one fabricated chip is characterised and initialised once (the one-ring
model, ``build_model``'s default procedure; the paper's initialisation on the paper chip and
``initialise.initialise_tracked`` on generated banks; counted as calibration of the model-based
methods); every method of ``chil.control.registry.METHODS`` then programs the same random
targets on a batched copy of the same chip, with the same noise seed, and stops at 9 measured
bits (or by its own patience / iteration limit). A record per method:

method, rows, cols; bits (measured, pooled over trials) and true_bits (noise-free weights at the
final controls, twin only); iterations (median control updates to the stop) and
iterations_to_9bit (median, trials that never reach it excluded; None if none does), reached_9bit
(fraction of trials); readings (programming only) and readings_with_calibration; spectra likewise;
measurements (readings + spectra, calibration included) with calibration_measurements and
programming_measurements; lab_time_s (calibration + programming, the twin's clock) with
calibration_lab_time_s and programming_lab_time_s; cpu_time_s (process time of calibration
+ programming) with cpu_calibration_s and cpu_programming_s; delta_T_C (the largest tested
chip-temperature offset, from ``temperature_offsets_K``, at which the method still reaches 9 bits
with its calibration taken at 0 K; None if none); and ``ratio_to_chil``: the same quantities
divided by those of the paper's rule (``method="chil"``) in the same run (None without it).

Trials run in lock-step on a batched twin, so a batched reading counts once and the lab time is
that of the slowest trial.
"""

from __future__ import annotations

import time

import numpy as np

from chil.control import METHODS, get_method
from chil.experiments.pipeline import run_trials, true_bits
from chil.experiments.targets import random_targets
from chil.progress import task
from chil.session import Session, prepare
from chil.twin import generated_bank, make_twin, paper_4x4
from chil.twin.ambient import ConstantTemperature
from chil.twin.presets import LARGE_DIE as _LARGE_DIE

__all__ = [
    "compare_params",
    "compare_size",
    "SIZES",
    "LARGE_DIE",
    "RATIO_KEYS",
    "table_rows",
    "markdown_table",
    "plot_compare",
]

#: Generator overrides for dies of hundreds of rings and more (:data:`chil.twin.presets.LARGE_DIE`).
LARGE_DIE = _LARGE_DIE

#: Ring counts of the comparison and their banks.
SIZES = {2: (2, 1), 16: (4, 4), 64: (8, 8), 1024: (64, 16)}


def compare_params(rows: int, cols: int):
    """The bank used for a rows x cols comparison: the paper chip (or its first rows/cols) or a generated bank."""
    if cols <= 4 and rows <= 4:
        base = paper_4x4()
        return base.with_overrides(
            rows=rows, cols=cols, wavelengths_nm=base.wavelengths_nm[:cols], radius_um=base.radius_um[:cols]
        )
    extra = LARGE_DIE if rows * cols >= 256 else {}
    return generated_bank(rows=rows, cols=cols, **extra)


#: Quantities of a record that ``ratio_to_chil`` divides by the paper's rule's.
RATIO_KEYS = (
    "iterations_to_9bit",
    "readings",
    "readings_with_calibration",
    "measurements",
    "lab_time_s",
    "programming_lab_time_s",
    "cpu_time_s",
    "cpu_programming_s",
)


def _run(method: str, prep: Session, targets, *, seed: int, ambient=None, cache: dict):
    """Program ``targets`` with ``method``; returns (result, chip). A calibrated method's data (its
    tables) is built once per run on the characterisation chip and kept in ``cache`` with its CPU time."""
    spec = get_method(method)
    if spec.calibrate is not None and method not in cache:
        t0 = time.process_time()
        cache[method] = spec.calibrate(prep.chip, prep.model)
        cache[method + ":cpu"] = time.process_time() - t0
    res, chip = run_trials(
        prep, targets, method=method, seed=seed, ambient=ambient, calibration_data=cache.get(method), target_bits=9.0
    )
    return res, chip


def _record(method, rows, cols, res, chip, *, cpu_calibration_s: float, cpu_programming_s: float) -> dict:
    it9 = np.atleast_1d(res.iterations_to(9.0))
    cal, prog = res.calibration, res.counters
    total = cal + prog
    return {
        "method": method,
        "rows": rows,
        "cols": cols,
        "bits": res.bits,
        "true_bits": true_bits(chip, res),
        "iterations": float(np.median(res.iterations)),
        "iterations_to_9bit": float(np.median(it9[it9 >= 0])) if np.any(it9 >= 0) else None,
        "reached_9bit": float(np.mean(it9 >= 0)),
        "readings": int(prog.readings),
        "readings_with_calibration": int(total.readings),
        "spectra": int(prog.spectra),
        "spectra_with_calibration": int(total.spectra),
        "measurements": int(total.measurements),
        "calibration_measurements": int(cal.measurements),
        "programming_measurements": int(prog.measurements),
        "lab_time_s": float(total.lab_time_s),
        "calibration_lab_time_s": float(cal.lab_time_s),
        "programming_lab_time_s": float(prog.lab_time_s),
        "cpu_time_s": float(cpu_calibration_s + cpu_programming_s),
        "cpu_calibration_s": float(cpu_calibration_s),
        "cpu_programming_s": float(cpu_programming_s),
        "outcome": res.outcome.name,
        "stop_reason": res.stop_reason.name,
    }


def _ratios(records: list[dict]) -> None:
    """Add ``ratio_to_chil`` to every record of one size (in place)."""
    ref = next((r for r in records if r["method"] == "chil"), None)
    for r in records:
        r["ratio_to_chil"] = (
            None
            if ref is None
            else {k: (r[k] / ref[k] if r[k] is not None and ref[k] not in (None, 0) else None) for k in RATIO_KEYS}
        )


def compare_size(
    rows: int,
    cols: int,
    *,
    trials: int = 10,
    seed: int = 0,
    methods=METHODS,
    temperature_offsets_K=(0.5, 1.0, 2.0, 4.0),
    progress=None,
) -> list[dict]:
    """One record per method on a rows x cols bank (see the module docstring).

    Every method runs with its registry defaults (``chil.control.registry.METHODS``) and stops at
    9 measured bits (or by its own patience / iteration limit). The peers' parameters (finite
    differences eta = 0.8, delta = 1 mA^2; dithering eta = 0.3, amplitude = 0.3 mA^2) are the
    best true precision of the grid in the peer-tuning study (docs/performance.md).
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; allowed: {', '.join(METHODS)}")
    prep = prepare(make_twin(compare_params(rows, cols), seed=seed))  # as `chil program` prepares a cold chip
    targets = random_targets(np.random.default_rng([seed, 1]), (trials, rows, cols))
    cache: dict = {}
    records = []
    with task(f"compare {rows} x {cols}", total=len(methods)) as t:
        for method in methods:
            records.append(_method_record(method, prep, targets, rows, cols, seed, cache, temperature_offsets_K))
            t.advance(note=f"{method}: {records[-1]['bits']:.2f} bit")
            if progress is not None:
                progress(records[-1])
    _ratios(records)
    return records


def _method_record(method, prep, targets, rows, cols, seed, cache, temperature_offsets_K) -> dict:
    """One method's record of :func:`compare_size` (its robustness to the temperature offsets included)."""
    prep_cpu = prep.cost
    t0 = time.process_time()
    res, chip = _run(method, prep, targets, seed=seed + 1, cache=cache)
    calibrated = get_method(method).calibrate is not None
    cpu_cal = cache[method + ":cpu"] if calibrated else prep_cpu["model"] + prep_cpu["init"]
    cpu_prog = time.process_time() - t0 - (cache[method + ":cpu"] if calibrated else 0.0)
    rec = _record(method, rows, cols, res, chip, cpu_calibration_s=cpu_cal, cpu_programming_s=cpu_prog)
    rec["delta_T_C"] = None
    for dt in temperature_offsets_K:
        r_dt, _ = _run(method, prep, targets, seed=seed + 2, ambient=ConstantTemperature(dt), cache=cache)
        if r_dt.bits >= 9.0:
            rec["delta_T_C"] = float(dt)
        else:
            break
    return rec


#: Columns of the comparison table for people: (header, function of a record -> text).
TABLE_COLUMNS = (
    ("rings", lambda r: f"{r['rows'] * r['cols']}"),
    ("method", lambda r: r["method"]),
    ("bits", lambda r: f"{r['bits']:.2f}"),
    ("true bits", lambda r: "-" if r["true_bits"] is None else f"{r['true_bits']:.2f}"),
    ("it. to 9 bit", lambda r: "-" if r["iterations_to_9bit"] is None else f"{r['iterations_to_9bit']:g}"),
    ("readings", lambda r: f"{r['readings']}"),
    ("with calibration", lambda r: f"{r['readings_with_calibration']}"),
    ("programming (s)", lambda r: f"{r['programming_lab_time_s']:.2f}"),
    ("lab time (s)", lambda r: f"{r['lab_time_s']:.2f}"),
    ("CPU (s)", lambda r: f"{r['cpu_time_s']:.2f}"),
    ("robust to (K)", lambda r: "-" if r["delta_T_C"] is None else f"{r['delta_T_C']:g}"),
)


def table_rows(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    """The comparison as a table for people: headers and rows of rounded text with units in the headers
    (lab time: calibration + programming on the twin's clock; readings: programming, and with calibration)."""
    return [h for h, _ in TABLE_COLUMNS], [[f(r) for _, f in TABLE_COLUMNS] for r in records]


def markdown_table(records: list[dict], *, command: str | None = None) -> str:
    """The comparison as a Markdown table (written from its record), headed by the command that wrote it."""
    head, rows = table_rows(records)
    lines = ([f"Regenerate: `{command}`", ""] if command else []) + [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def plot_compare(records: list[dict], path, *, command: str = "") -> None:
    """True (else measured) precision and programming lab time of every method against the ring count (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    methods = list(dict.fromkeys(r["method"] for r in records))
    for k, method in enumerate(methods):
        rs = sorted((r for r in records if r["method"] == method), key=lambda r: r["rows"] * r["cols"])
        n = [r["rows"] * r["cols"] for r in rs]
        bits = [r["true_bits"] if r["true_bits"] is not None else r["bits"] for r in rs]
        ax[0].plot(n, bits, "o-", color=f"C{k}", label=method)
        ax[1].plot(n, [max(r["programming_lab_time_s"], 1e-6) for r in rs], "o-", color=f"C{k}", label=method)
    ax[0].axhline(9, color="k", ls=":", lw=0.8)
    ax[0].set(xscale="log", xlabel="rings", ylabel="true precision (bit)", title="precision")
    ax[1].set(xscale="log", yscale="log", xlabel="rings", ylabel="programming lab time (s)", title="cost")
    ax[0].legend(fontsize=7)
    if command:
        import textwrap

        fig.suptitle("regenerate: " + textwrap.shorten(command, 140), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
