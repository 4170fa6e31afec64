"""The benchmark harness: every study behind ``chil study NAME``, one record format, tables from records.

A study is a small function that measures something on the twin (or the virtual bench) and
returns records (a list of flat dicts). ``run_study`` writes them as ``DIR/NAME.json``::

    {"schema": "chil.study/1", "study": NAME, "summary": ..., "command": "chil study NAME ...",
     "options": {...}, "versions": {...}, "records": [...]}

and ``study_table(record)`` renders the study's Markdown table from that file, so a table in
``docs/`` is regenerated from its record (``python -m tools.pages.write_tables``), never pasted.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Study", "STUDIES", "get_study", "run_study", "study_table", "STUDY_SCHEMA"]

STUDY_SCHEMA = "chil.study/1"


@dataclass(frozen=True)
class Study:
    """A study: ``run(**options) -> records``; ``columns`` (key, header, format) make its table; ``choices``:
    the values a text option (or each item of a tuple option) may take."""

    name: str
    summary: str
    run: Callable[..., list]
    options: dict = field(default_factory=dict)
    columns: tuple = ()
    choices: dict = field(default_factory=dict)


#: name -> module under chil.experiments.studies that defines STUDY (imported on first use).
_MODULES = {
    "peer-tuning": "peer_tuning",
    "lut-crosstalk-check": "lut_crosstalk_check",
    "monitor-cost": "monitor_cost",
    "monitor-on-off": "monitor_on_off",
    "dead-heater-scan": "dead_heater_scan",
    "floor-heating": "floor_heating",
    "twin-calibration": "twin_calibration",
    "fig2i-causes": "fig2i_causes",
    "virtual-bench": "virtual_bench",
    "generated-banks": "generated_banks",
}

STUDIES = tuple(_MODULES)


def get_study(name: str) -> Study:
    """The study called ``name``; a ValueError lists the known ones."""
    if name not in _MODULES:
        raise ValueError(f"unknown study {name!r}; allowed: {', '.join(_MODULES)}")
    return importlib.import_module(f"{__name__}.{_MODULES[name]}").STUDY


def parse_options(study: Study, pairs) -> dict:
    """KEY=VALUE strings -> options typed like the study's defaults; unknown keys raise ValueError."""
    out: dict = {}
    for text in pairs:
        if "=" not in text:
            raise ValueError(f"--set {text!r}: expected KEY=VALUE, e.g. --set targets=20")
        key, raw = (s.strip() for s in text.split("=", 1))
        if key not in study.options:
            raise ValueError(
                f"--set {text!r}: study {study.name!r} has no option {key!r}; "
                f"allowed: {', '.join(study.options) or 'none'}"
            )
        default = study.options[key]
        try:
            if isinstance(default, tuple):
                out[key] = tuple(type(default[0])(v) for v in raw.split(",")) if default else tuple(raw.split(","))
            elif isinstance(default, bool):
                out[key] = raw.lower() in ("1", "true", "yes", "on")
            else:
                out[key] = type(default)(raw)
        except ValueError:
            raise ValueError(f"--set {text!r}: {key} expects {type(default).__name__}, got {raw!r}") from None
        _check_option(study, key, out[key], text)
    return out


#: Integer options that count something (at least 1); every other number must be finite and >= 0.
_COUNTS = ("targets", "iterations", "steps", "rows", "cols")


def _check_option(study: Study, key: str, value, text: str) -> None:
    """A ValueError naming ``--set KEY=VALUE`` when the value is not one the study can run with."""
    import math

    items = value if isinstance(value, tuple) else (value,)
    if isinstance(value, tuple) and not value and study.options[key]:
        raise ValueError(f"--set {text!r}: {key} needs at least one value")
    choices = study.choices.get(key)
    if choices is None and key in ("method", "methods"):
        from chil.control import METHODS

        choices = tuple(METHODS)
    for v in items:
        if isinstance(v, str):
            if choices is not None and v not in choices:
                raise ValueError(f"--set {text!r}: {key} {v!r} is not one of {', '.join(map(str, choices))}")
            if key == "files" and not Path(v).is_file():
                raise ValueError(f"--set {text!r}: {v} is not a file")
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            low = 1 if key in _COUNTS else 0
            if not (math.isfinite(v) and low <= v <= 1e9):
                raise ValueError(f"--set {text!r}: {key} must be a finite number in [{low}, 1e9], got {v!r}")


def run_study(name: str, out_dir, *, command: str, **options) -> dict:
    """Run study ``name`` with ``options`` (its defaults otherwise); write and return its record."""
    from chil.files import atomic_write_json
    from chil.records import versions

    study = get_study(name)
    opts = {**study.options, **options}
    record = {
        "schema": STUDY_SCHEMA,
        "study": name,
        "summary": study.summary,
        "command": command,
        "options": opts,
        "versions": versions(),
        "records": _run(study, opts),
    }
    atomic_write_json(Path(out_dir) / f"{name}.json", record)
    return record


def _run(study: Study, opts: dict) -> list:
    """The study's records, its run shown as one task (its programming runs as steps below it)."""
    from chil.progress import task

    with task(f"study {study.name}", total=1) as t:
        records = study.run(**opts)
        t.advance(note=f"{len(records)} records")
    return records


def _cell(value, fmt: str) -> str:
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v, fmt) for v in value)
    try:
        return format(value, fmt) if fmt else str(value)
    except (TypeError, ValueError):
        return str(value)


def study_table(record: dict) -> str:
    """The Markdown table of a study record (its study's columns), with the command that wrote it."""
    if record.get("schema") != STUDY_SCHEMA:
        raise ValueError(f"not a chil study record (expected schema {STUDY_SCHEMA!r})")
    study = get_study(record["study"])
    head = "| " + " | ".join(h for _, h, _ in study.columns) + " |"
    rule = "|" + "---|" * len(study.columns)
    rows = ["| " + " | ".join(_cell(r.get(k), f) for k, _, f in study.columns) + " |" for r in record["records"]]
    return "\n".join([f"`{record['command']}`", "", head, rule, *rows])
