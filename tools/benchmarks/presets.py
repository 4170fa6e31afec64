"""Every built-in preset programmed as a new user would: ``chil program --preset NAME --json``, nothing else.

Writes one record (schema ``chil.presets/1``): per preset the status, the exit code, measured and true bits, how
the default preparation prepared it (whether it decided on a bring-up, and why), what the preparation and the
programming cost (spectra, readings, lab time, CPU time) and the rings a plan ruled out. docs/bring-up.md's
table of presets is written from it by ``python -m tools.pages.write_tables``.

    python -m tools.benchmarks.presets --out docs/data/presets/presets.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from click.testing import CliRunner

from chil.cli.main import cli
from chil.files import atomic_write_text
from chil.twin.presets import PRESETS

SCHEMA = "chil.presets/1"


def run_preset(name: str) -> dict:
    """``chil program --preset NAME --json``: its exit code and what its report says."""
    r = CliRunner().invoke(cli, ["program", "--preset", name, "--json"])
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    d = json.loads(r.output[r.output.index("{\n") :])
    plan = d.get("plan") or {}
    return {
        "preset": name,
        "rings": d["rows"] * d["cols"],
        "exit_code": r.exit_code,
        "outcome": d["outcome"],
        "stop_reason": d["stop_reason"],
        "reached": d["reached"],
        "bits": d["bits"],
        "true_bits": d["true_bits"],
        "iterations": d["iterations"],
        "preparation": d["preparation"],
        "why": [f["step"] + ": " + f["cause"] for f in d["findings"] if f["advice"] == "bring-up"],
        "problems": [f["step"] + ": " + f["cause"] for f in d["findings"] if f["level"] == "problem"],
        "calibration_spectra": d["calibration"]["spectra"],
        "calibration_readings": d["calibration"]["readings"],
        "lab_time_s": d["lab_time_s"],
        "cpu_time_s": d["cpu_time_s"],
        "ruled_out": [r["ring"] for r in plan.get("unreachable", [])],
        "message": d["message"],
    }


def main(argv=None) -> int:
    """Run the presets and write the record."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/data/presets/presets.json", help="the record (JSON) to write")
    ap.add_argument("--presets", default=",".join(PRESETS), help="comma-separated preset names (default: all)")
    args = ap.parse_args(argv)
    names = [n for n in args.presets.split(",") if n]
    unknown = [n for n in names if n not in PRESETS]
    if unknown:
        ap.error(f"unknown preset(s) {', '.join(unknown)}; allowed: {', '.join(PRESETS)}")
    rows = []
    for name in names:
        rows.append(run_preset(name))
        print(f"{name}: {rows[-1]['outcome']}, {rows[-1]['true_bits']:.2f} true bits ({rows[-1]['preparation']})")
    cmd = (
        "python -m tools.benchmarks.presets --out "
        + args.out
        + ("" if args.presets == ",".join(PRESETS) else f" --presets {args.presets}")
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps({"schema": SCHEMA, "command": cmd, "presets": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
