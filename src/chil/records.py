"""Run records: atomic writes so that nothing half-written is ever left behind.

* atomic writes (re-exported from :mod:`chil.files`): temporary file in the same folder,
  fsync, rename.
* :class:`Checkpoint`: a folder of completed result blocks (resumable experiments).
* :class:`RunRecord`: a self-describing run folder, ``run.json`` (schema, command, configuration,
  seed, versions, status, ...) plus NPZ arrays, updated as the run goes so an interrupted run
  keeps what it measured; ``chil resume FOLDER`` continues it (docs/reliability.md).
* :func:`record_program` / :func:`load_program`: a :class:`~chil.control.result.ProgramResult`
  with its full history, written to and read back from a run record.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from chil.files import atomic_write_json, atomic_write_npz, atomic_write_text, to_jsonable

__all__ = [
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_npz",
    "to_jsonable",
    "Checkpoint",
    "RunRecord",
    "RUN_SCHEMA",
    "versions",
    "record_program",
    "load_program",
    "program_callback",
    "read_npz",
]

#: Schema tag of run.json (also used by experiments/figures/fig2.py).
RUN_SCHEMA = "chil.run/1"


class Checkpoint:
    """A folder of completed result blocks, each written atomically, so an interrupted run resumes.

    ``save(key, arrays, meta)`` writes ``key.npz`` and ``key.json`` (arrays first, then the JSON
    that marks the block complete); ``has(key)`` is true only for complete blocks.
    """

    def __init__(self, folder):
        self.folder = Path(folder)

    def _paths(self, key: str):
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in key)
        return self.folder / f"{safe}.npz", self.folder / f"{safe}.json"

    def has(self, key: str) -> bool:
        npz, js = self._paths(key)
        return npz.is_file() and js.is_file()

    def save(self, key: str, arrays: dict, meta: dict) -> None:
        npz, js = self._paths(key)
        atomic_write_npz(npz, arrays)
        atomic_write_json(js, meta)

    def load(self, key: str) -> tuple[dict, dict]:
        """The arrays and the metadata of a complete block; a damaged block raises ValueError naming its file."""
        npz, js = self._paths(key)
        arrays = read_npz(npz, hint=f"delete {npz.name} and {js.name} and resume: the block is computed again")
        try:
            return arrays, json.loads(js.read_text())
        except ValueError as e:
            raise ValueError(f"{js}: damaged block metadata ({e}); delete it and {npz.name} and resume") from None


def read_npz(path, *, hint: str = "") -> dict:
    """Every array of an NPZ file; a truncated or damaged file raises ValueError naming it (and ``hint``)."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        raise ValueError(f"{path}: damaged or truncated array file ({e}){'; ' + hint if hint else ''}") from None


def versions() -> dict:
    """Versions of what produced a record: chil, numpy, scipy, Python, platform."""
    import platform
    import sys
    from importlib import metadata

    out: dict[str, str | None] = {
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
    }
    for pkg in ("chil", "scipy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


class RunRecord:
    """A self-describing run folder: ``run.json`` plus ``<name>.npz`` array files.

    ``run.json`` holds ``schema``, ``command`` (what ``chil resume`` dispatches on), ``config``
    (everything needed to rerun), ``seed``, ``versions``, ``created_utc``, ``status`` and
    ``complete``; :meth:`update` merges more fields. Every write is atomic, so a run that is
    interrupted leaves the last complete state of every file.
    """

    def __init__(self, folder):
        self.folder = Path(folder)
        self.path = self.folder / "run.json"

    @classmethod
    def create(cls, folder, *, command: str, config: dict, seed=None, **fields) -> RunRecord:
        import datetime

        rec = cls(folder)
        meta = {
            "schema": RUN_SCHEMA,
            "command": command,
            "config": config,
            "seed": seed,
            "versions": versions(),
            "created_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "status": "running",
            "complete": False,
        }
        atomic_write_json(rec.path, meta | fields)
        return rec

    @classmethod
    def open(cls, path) -> RunRecord:
        """Open a record folder (or its run.json); a malformed record raises ValueError naming the file and field."""
        p = Path(path)
        rec = cls(p.parent if p.name == "run.json" else p)
        _ = rec.meta  # validate
        return rec

    @property
    def meta(self) -> dict:
        if not self.path.is_file():
            raise ValueError(f"{self.path}: no run record here (expected a folder with run.json written by chil)")
        try:
            meta = json.loads(self.path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{self.path}: not valid JSON ({e})") from None
        if not isinstance(meta, dict) or meta.get("schema") != RUN_SCHEMA:
            raise ValueError(f"{self.path}: field 'schema' must be \"{RUN_SCHEMA}\" (a chil run record)")
        for name, kind in (("command", str), ("config", dict)):
            if not isinstance(meta.get(name), kind):
                raise ValueError(f"{self.path}: field '{name}' is missing or not a {kind.__name__}")
        return meta

    def update(self, **fields) -> None:
        atomic_write_json(self.path, self.meta | fields)

    def finish(self, *, status: str, **fields) -> None:
        self.update(status=status, complete=True, **fields)

    def save_arrays(self, name: str, **arrays) -> None:
        atomic_write_npz(self.folder / f"{name}.npz", arrays)

    def load_arrays(self, name: str) -> dict:
        """The arrays of ``<name>.npz``; a missing or damaged file raises ValueError naming it."""
        path = self.folder / f"{name}.npz"
        if not path.is_file():
            raise ValueError(f"{path}: array file missing from the run record")
        return read_npz(path)


_HISTORY_FIELDS = ("p_mA2", "weights", "rmse", "healthy", "usable")


def _history_arrays(history) -> dict:
    return {f"history_{k}": getattr(history, k) for k in _HISTORY_FIELDS if getattr(history, k) is not None}


def record_program(
    folder, result, *, command: str = "program", config: dict | None = None, seed=None, model=None
) -> RunRecord:
    """Write a programming result (outcome, stop reason, flags, counters, model, full history) as a run record."""
    rec = RunRecord.create(folder, command=command, config=config or {}, seed=seed)
    arrays = {
        "target": result.target,
        "p_mA2": result.p_mA2,
        "weights": result.weights,
        "iterations": result.iterations,
        **_history_arrays(result.history),
    }
    if result.healthy is not None:
        arrays["healthy"] = result.healthy
    rec.save_arrays("result", **arrays)
    rec.finish(
        status=result.outcome.name,
        result={
            "method": result.method,
            "outcome": result.outcome.name,
            "stop_reason": result.stop_reason.name,
            "message": result.message,
            "trial_outcome": [s.name for s in result.trial_outcome],
            "trial_stop_reason": [s.name for s in result.trial_stop_reason],
            "flagged_rings": [[list(k), v] for k, v in result.flagged_rings.items()],
            "counters": result.counters.as_dict(),
            "calibration": result.calibration.as_dict(),
            "options": result.options,
            "common_mode": [[k, list(t), f, list(c)] for k, t, f, c in result.common_mode],
            "summary": result.summary(),
        },
        model=None if model is None else json.loads(model.to_json()),
    )
    return rec


def load_program(folder):
    """Read back a :class:`~chil.control.result.ProgramResult` written by :func:`record_program`."""
    from chil.chip import Counters
    from chil.control.result import History, Outcome, ProgramResult, StopReason

    rec = RunRecord.open(folder)
    meta = rec.meta
    if "result" not in meta:
        raise ValueError(f"{rec.path}: field 'result' missing: the run did not finish or is not a programming run")
    r, a = meta["result"], rec.load_arrays("result")

    def counters(d):
        return Counters(d["readings"], d["spectra"], d["control_updates"], d["lab_time_s"], d.get("raw_readings", 0))

    hist = History(
        a["history_p_mA2"],
        a["history_weights"],
        a["history_rmse"],
        healthy=a.get("history_healthy"),
        usable=a.get("history_usable"),
    )
    return ProgramResult(
        method=r["method"],
        outcome=Outcome[r["outcome"]],
        stop_reason=StopReason[r["stop_reason"]],
        message=r["message"],
        target=a["target"],
        p_mA2=a["p_mA2"],
        weights=a["weights"],
        history=hist,
        iterations=a["iterations"],
        counters=counters(r["counters"]),
        calibration=counters(r["calibration"]),
        trial_outcome=tuple(Outcome[s] for s in r["trial_outcome"]),
        trial_stop_reason=tuple(StopReason[s] for s in r["trial_stop_reason"]),
        flagged_rings={tuple(k): v for k, v in r["flagged_rings"]},
        options=r["options"],
        healthy=a.get("healthy"),
        common_mode=tuple((k, tuple(t), f, tuple(c)) for k, t, f, c in r["common_mode"]),
        requested_bits=float(r.get("summary", {}).get("requested_bits", 9.0)),
    )


def program_callback(record: RunRecord, *, every: int = 1):
    """A :func:`chil.control.program` callback that flushes the history measured so far to ``progress.npz``.

    Every ``every`` iterations the controls, weights and RMSE of all iterations so far are
    written atomically, so an interrupted programming run keeps every measurement it took.
    """

    def callback(state) -> bool:
        if state.k % every == 0 and state.trace:
            hist = state.trace.history()
            record.save_arrays("progress", p_mA2=hist.p_mA2, weights=hist.weights, rmse=hist.rmse)
            record.update(iterations_recorded=len(hist))
        return False

    return callback
