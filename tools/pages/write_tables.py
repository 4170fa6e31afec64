"""Rewrite every generated table in docs/*.md from the record it names.

A generated table sits between two markers in a Markdown page:

    <!-- table: docs/data/studies/dead-heater-scan.json -->
    ... (whatever is here is replaced) ...
    <!-- /table -->

The record's schema picks the renderer (``chil.study/1``: the study's own columns, with the
command that wrote the record). A ``.md`` path is a table a command wrote as Markdown (e.g.
``chil faults``' ``fault_matrix.md``), copied in as it is. ``registry:methods`` names no file:
the table of programming methods is written from ``chil.control.registry.METHODS``, and
``command:params`` is what ``chil params --markdown`` prints, ``chil.bench-interop/1`` the bench's real-client
interop table (tests/bench/test_interop.py's record), and ``demo:RECORD`` the README's caption
of the demo figure, ``tracking:RECORD`` the per-seed table of ``chil track``, ``recovery:RECORD`` Fig. 3c-d's recovery table. Pages: README.md and docs/*.md. Nothing
between markers is ever edited by hand.

Usage: python -m tools.pages.write_tables [--check]     (--check: exit 1 if a page is out of date)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from chil.experiments.studies import STUDY_SCHEMA, study_table
from tools.pages.bringup_tables import bringup_spectra_table, physics_limit_table
from tools.pages.pagekit import ROOT

MARKER = re.compile(r"(<!-- table: (?P<path>\S+) -->\n)(?P<body>.*?)(<!-- /table -->)", re.DOTALL)
RENDERERS = {STUDY_SCHEMA: study_table}


def methods_table() -> str:
    from chil.control import DEFAULT_METHOD, METHODS

    rows = ["| method | what it does | source | default stop rule |", "|---|---|---|---|"]
    for name, spec in METHODS.items():
        stop = (
            "one shot"
            if spec.calibrate is not None and not spec.options
            else (f"patience {spec.stop.patience}, at most {spec.stop.max_iterations} iterations")
        )
        label = f"`{name}` (default)" if name == DEFAULT_METHOD else f"`{name}`"
        rows.append(f"| {label} | {spec.summary} | {spec.source} | {stop} |")
    return "\n".join(rows) + "\n"


def demo_caption(record: dict) -> str:
    """The README's caption of the demo figure, from ``chil demo``'s record."""
    by = {r["method"]: r for r in record["records"]}
    fast, paper, lut = by["chil-fast"], by["chil"], by["lut"]
    return (
        "*`chil demo`: the paper's 4x4 bank on the twin, programmed from a cold chip with only a one-ring model. "
        f"The default method reaches {fast['bits']:.2f} measured bits ({fast['true_bits']:.2f} true; 9 bits after "
        f"{fast['iterations_to_9bit']} iterations), the paper's rule {paper['bits']:.2f} ({paper['true_bits']:.2f} true; "
        f"9 bits after {paper['iterations_to_9bit']}), the crosstalk-blind lookup table {lut['bits']:.2f}.*\n"
    )


def tracking_table(record: dict) -> str:
    """Per seed of ``chil track``'s record: true and monitored precision over time, overhead, corrections."""
    rows = [
        f"`{record['command']}`",
        "",
        "| seed | method | median true bits over time | min true bits | median monitored bits | overhead "
        "(monitor + correction lab time) | corrections | correction steps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in record["runs"]:
        rows.append(
            f"| {r['seed']} | {r['method']} | {r['median_true_bits_before_correction']:.2f} | "
            f"{r['min_true_bits_before_correction']:.2f} | {r['median_monitored_bits']:.2f} | "
            f"{r['overhead_fraction']:.1%} | {r['corrections']:,} | {r['correction_steps']:,} |"
        )
    return "\n".join(rows) + "\n"


def recovery_table(record: dict) -> str:
    """Fig. 3c-d recovery per temperature step, from ``chil reproduce fig3``'s record (fig3.json)."""
    rows = [
        "| step | median heater updates to 9 bit | seeds reaching 9 bit | seeds whose target is out of reach after "
        "the step | median lab time to 9 bit | median ChiL iterations after the compensation | target |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in record["recovery"]:
        n = len(r["seeds"])
        out = r.get("infeasible_seeds") or []
        chil_its = [k for k in r["chil_iterations_to_9bit"] if k >= 0]
        med_chil = f"{sorted(chil_its)[len(chil_its) // 2]:g}" if chil_its else "-"
        rows.append(
            f"| {r['step_C']:+.0f} °C | **{r['median_updates_to_9bit']:g}** | {round(r['reached_fraction'] * n)} / {n} | "
            f"{len(out)}{' (seeds ' + ', '.join(str(s) for s in out) + ')' if out else ''} | "
            f"{r['median_lab_time_to_9bit_s']:.2f} s | {med_chil} | <= 5 |"
        )
    return "\n".join(rows) + "\n"


def interop_table(record: dict) -> str:
    """Independently written clients on the emulators, from tests/bench/test_interop.py's record (``chil.bench-interop/1``)."""
    rows = [
        f"`{record['command']}`",
        "",
        "| client | calls tried | calls that work | the calls |",
        "|---|---|---|---|",
    ]
    for client, calls in record["clients"].items():
        ok = sum(c["ok"] for c in calls)
        listed = "; ".join(f"`{c['call']}`" + ("" if c["ok"] else f" (**fails**: {c['error']})") for c in calls)
        rows.append(f"| {client} | {len(calls)} | {ok} | {listed} |")
    total = sum(len(c) for c in record["clients"].values())
    working = sum(c["ok"] for calls in record["clients"].values() for c in calls)
    rows.append(f"| **all clients** | **{total}** | **{working}** | |")
    return "\n".join(rows) + "\n"


RENDERERS["chil.bench-interop/1"] = interop_table


def stop_rule_table(record: dict) -> str:
    """Per variant of the stop rule: medians over the seeds of ``tools/benchmarks/stop_rule.py``'s record."""
    import statistics as st

    rows = [
        f"`{record['command']}`",
        "",
        "| variant | seeds | reached (>= 9 bit measured) | median measured bits | median true bits | median iterations "
        "| median programming lab time | median raw readings |",
        "|---|---|---|---|---|---|---|---|",
    ]
    by: dict = {}
    for r in record["rows"]:
        by.setdefault(r["variant"], []).append(r)
    for name, rs in by.items():
        reached = sum(r["outcome"] == "REACHED" for r in rs)
        rows.append(
            f"| {name} | {len(rs)} | {reached} / {len(rs)} | {st.median(r['bits'] for r in rs):.2f} | "
            f"{st.median(r['true_bits'] for r in rs):.2f} | {st.median(r['iterations'] for r in rs):g} | "
            f"{st.median(r['programming_lab_time_s'] for r in rs):.2f} s | "
            f"{st.median(r['programming_raw_readings'] for r in rs):g} |"
        )
    return "\n".join(rows) + "\n"


RENDERERS["chil.stop-rule/1"] = stop_rule_table


def presets_table(record: dict) -> str:
    """Every built-in preset as ``chil program --preset NAME`` programs it (``tools/benchmarks/presets.py``'s record)."""
    rows = [
        f"`{record['command']}`",
        "",
        "| preset | rings | exit | outcome | true bits | measured bits | preparation | spectra of the preparation | lab time "
        "| rings ruled out |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in record["presets"]:
        rows.append(
            f"| {r['preset']} | {r['rings']:,} | {r['exit_code']} | {r['outcome']} | {r['true_bits']:.2f} | "
            f"{r['bits']:.2f} | {r['preparation']} | {r['calibration_spectra']:,} | {r['lab_time_s']:.0f} s | "
            f"{len(r['ruled_out'])} |"
        )
    why = [f"* {r['preset']}: " + "; ".join(r["why"]) for r in record["presets"] if r["why"]]
    if why:
        rows += ["", "Why the default preparation brought these presets up:", "", *why]
    return "\n".join(rows) + "\n"


RENDERERS["chil.presets/1"] = presets_table


def default_bringup_table(record: dict) -> str:
    """Per bank and spread: yield never / by default / always brought up, how often the default brings chips up,
    and the spectra of the preparation (``tools/benchmarks/default_bringup.py``'s record)."""
    by = {(r["bank"], r["sigma_nm"], r["mode"]): r for r in record["summary"]}
    left: dict = {}  # chips the default did not bring up that missed 9 true bits (a wrong decision)
    for c in record["chips"]:
        if c["mode"] == "check" and not c["brought_up"]:
            key = (c["bank"], c["sigma_nm"])
            left[key] = left.get(key, 0) + int(not (c["true_bits"] >= 9.0))
    rows = [f"`{record['command']}`", ""]
    for bank in sorted({r["bank"] for r in record["summary"]}):
        rows += [
            f"**{bank}**",
            "",
            "| spread (nm) | chips | yield none | yield default (check) | yield auto | brought up by default | "
            "left alone and below 9 bits | spectra none | spectra default (all chips / brought up) | spectra auto |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for sigma in sorted({k[1] for k in by if k[0] == bank}):
            n, c, a = (by.get((bank, sigma, m)) for m in ("none", "check", "auto"))
            if c is None:
                continue

            def pct(r, key="yield"):
                return "-" if r is None else f"{r[key]:.0%}"

            def spectra(r):
                return "-" if r is None else f"{r['median_spectra']:.0f}"

            up = c["median_spectra_brought_up"]
            rows.append(
                f"| {sigma:g} | {c['chips']} | {pct(n)} | {pct(c)} | {pct(a)} | {pct(c, 'brought_up')} | "
                f"{left.get((bank, sigma), 0)} | {spectra(n)} | {c['median_spectra']:.0f} / "
                f"{'-' if up is None else f'{up:.0f}'} | {spectra(a)} |"
            )
        rows.append("")
    return "\n".join(rows)


RENDERERS["chil.default-bringup/1"] = default_bringup_table
RENDERERS["chil.physics-limit/1"] = physics_limit_table
RENDERERS["chil.bringup-spectra/1"] = bringup_spectra_table


def render(path: str) -> str:
    if path == "registry:methods":
        return methods_table()
    if path == "command:params":  # what `chil params --markdown` prints (the paper-4x4 preset)
        from chil.cli.common import build_params
        from chil.cli.params_cmds import params_markdown
        from chil.twin.params import param_table

        return params_markdown(param_table(build_params("paper-4x4", None, None, ())))
    if path.startswith("recovery:"):
        return recovery_table(json.loads((ROOT / path.removeprefix("recovery:")).read_text()))
    if path.startswith("tracking:"):
        return tracking_table(json.loads((ROOT / path.removeprefix("tracking:")).read_text()))
    if path.startswith("demo:"):
        return demo_caption(json.loads((ROOT / path.removeprefix("demo:")).read_text()))
    if path.endswith(".md"):
        return (ROOT / path).read_text().strip() + "\n"
    record = json.loads((ROOT / path).read_text())
    schema = record.get("schema")
    if schema not in RENDERERS:
        raise SystemExit(f"{path}: no table renderer for schema {schema!r}; known: {', '.join(RENDERERS)}")
    return RENDERERS[schema](record).rstrip() + "\n"


def rewrite(page: Path) -> tuple[str, str]:
    text = page.read_text()
    return text, MARKER.sub(lambda m: m.group(1) + render(m.group("path")) + m.group(4), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report pages whose tables are out of date")
    args = ap.parse_args(argv)
    stale = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        old, new = rewrite(page)
        if new != old:
            stale.append(page.relative_to(ROOT))
            if not args.check:
                page.write_text(new)
    for page in stale:
        print(f"{'out of date' if args.check else 'rewrote'}: {page}")
    if args.check:  # the pages written whole by a writer of their own must match it too
        from tools.pages import write_computing, write_performance, write_results

        writers = (write_performance, write_computing, write_results)
        stale += [Path(w.__name__) for w in writers if w.main(["--check"])]
    return 1 if (args.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
