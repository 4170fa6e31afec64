"""Tables of docs/bring-up.md written from the bring-up benchmarks' records (registered in :mod:`.write_tables`)."""

from __future__ import annotations


def _pct(v) -> str:
    return "-" if v is None else f"{v:.0%}"


def _share(v) -> str:
    return "-" if v is None else f"{v:.1%}"


def physics_limit_table(record: dict) -> str:
    """Per bank and spread: the physics limit (channels certified under the twin's full physics with the true
    rings), its necessary condition, and the default preparation's yield on the same chips
    (``tools/benchmarks/physics_limit.py``'s record, ``chil.physics-limit/1``)."""
    rows = [f"`{record['command']}`", ""]
    if not record.get("complete", True):
        rows += [
            "(the run was stopped before every chip of the command was measured: the table holds the chips it measured)",
            "",
        ]
    rows += [
        f"Effort: {record['effort']}; target range {record['target_range'][0]:g}..{record['target_range'][1]:g}; "
        f"default's results from `{record['sweep']}`.",
        "",
        "| bank | spread (nm) | chips | physics limit (channels certified, true rings) | necessary condition "
        "(every column has positions) | yield default (check) | yield default on the chips within the limit "
        "| gap to the limit | median spectra default | median CPU s per chip (search) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in record["summary"]:
        gap = s["limit"] - s["default_yield"]
        rows.append(
            f"| {s['bank']} | {s['sigma_nm']:g} | {s['chips']} | {_pct(s['limit'])} | {_pct(s['upper'])} | "
            f"{_pct(s['default_yield'])} | {_pct(s['default_yield_of_limit'])} | {gap * 100:+.0f} points | "
            f"{s['median_default_spectra']:.0f} | {s['median_cpu_s']:.0f} |"
        )
    return "\n".join(rows) + "\n"


def bringup_spectra_table(record: dict) -> str:
    """Per bank, spread and bring-up variant: spectra and lab time of the preparation, plan and identification
    quality, yield (``tools/benchmarks/bringup_spectra.py``'s record, ``chil.bringup-spectra/1``)."""
    rows = [
        f"`{record['command']}`",
        "",
        "| bank | spread (nm) | variant | chips | median spectra | spectra per row | goal | median lab time "
        "| plan finds every ring | rings misplaced | yield (>= 9 true bits) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in record["summary"]:
        rows.append(
            f"| {s['bank']} | {s['sigma_nm']:g} | {s['variant']} | {s['chips']} | {s['median_spectra']:.0f} | "
            f"{s['median_spectra_per_row']:.1f} | <= {s['goal_spectra']} | {s['median_lab_time_s']:.1f} s | "
            f"{_pct(s['plan_feasible'])} | {_share(None if s['plan_feasible'] is None else s['rings_misplaced'])} | {_pct(s['yield'])} |"
        )
    per_row = record["identification_sweeps_per_row"]
    rows += [
        "",
        "Identification sweeps per row (the cold sweep included), from the codes: "
        + "; ".join(f"{c} columns: binary {v['binary']}, levels {v['levels']}" for c, v in per_row.items())
        + ".",
    ]
    return "\n".join(rows) + "\n"
