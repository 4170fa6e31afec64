"""Records that cannot be lost: every record path is checked before the run, never overwritten, never half-written.

The rule, the same for every command (docs/cli.md, "Records"):

* a record is written to a *free* path: a folder that does not exist or is empty, a file that does not
  exist. The path is checked before anything is measured (:func:`check_folder`, :func:`check_file`): a path
  under a file, in a folder that cannot be written, or a file where a folder is wanted is refused with the
  option and the path;
* an existing record is refused (the message names it, ``--force`` to replace it, ``chil resume PATH`` to
  continue an interrupted one). With ``force`` the old record is set aside and removed only once the new
  run has ended; a run that fails puts it back;
* a run that fails (bad input, a bug) removes what it wrote: the path is as it was before;
* a run interrupted (Ctrl-C, SIGTERM, SIGHUP) or stopped by a hardware error keeps its partial record,
  marked ``"status": "interrupted"`` in its ``run.json``, and the exception carries the note that says
  ``chil resume PATH``.
"""

from __future__ import annotations

import datetime
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from chil.files import atomic_write_json

__all__ = ["check_folder", "check_file", "RecordFolder", "is_record", "INTERRUPTED"]

#: ``status`` of the run.json of a partial record (resumable with ``chil resume``).
INTERRUPTED = "interrupted"


def _existing_ancestor(p: Path) -> Path:
    a = p.absolute()
    while not a.exists():
        if a.parent == a:
            break
        a = a.parent
    return a


def _check_creatable(p: Path, option: str, what: str) -> None:
    """``p`` can be created: its first existing ancestor is a folder this process may write."""
    a = _existing_ancestor(p if p.is_dir() else p.parent)
    if a.exists() and not a.is_dir():
        raise ValueError(f"{option} {p}: cannot create the {what}: {a} is a file, not a folder")
    if not os.access(a, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {p}: cannot create the {what}: {a} is not writable")


def is_record(p: Path) -> bool:
    """Whether folder ``p`` holds anything (a record, or files the command would mix with its own)."""
    return p.is_dir() and any(p.iterdir())


def _interrupted(p: Path) -> bool:
    try:
        meta = json.loads((p / "run.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(meta, dict) and not meta.get("complete", True)


def check_folder(path, *, option: str, force: bool = False, resume: bool = False) -> Path:
    """The record folder ``path`` if a run may write it; a ValueError naming ``option`` and the path otherwise.

    Free: absent or empty. ``resume``: it must hold a record (``run.json``). ``force``: an existing record
    may be replaced (:class:`RecordFolder` sets it aside until the new run ends).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option} {p}: is a file; a record is a folder (give a folder that does not exist)")
    _check_creatable(p, option, "folder")
    if resume:
        if not (p / "run.json").is_file():
            raise ValueError(f"{option} {p}: no run record to resume here (expected {p / 'run.json'})")
        return p
    if is_record(p) and not force:
        hint = f"`chil resume {p}` continues it, " if _interrupted(p) else ""
        raise ValueError(
            f"{option} {p}: already holds a record, which is never overwritten; {hint}--force replaces it, "
            "or give another folder"
        )
    if is_record(p):
        _check_replaceable(p, option)
    return p


#: Subfolders a run writes into its own record (checkpoint blocks, one record per target of ``--targets``).
_OWN_SUBFOLDER = re.compile(r"blocks|target-\d+|\.[\w.-]+")


def _check_replaceable(p: Path, option: str) -> None:
    """``--force`` replaces one run's record, never a folder of other things: not the working folder or one above
    it, not a folder with other records or folders in it (e.g. ``docs/figures``, which holds one per figure)."""
    here, there = Path.cwd().resolve(), p.resolve()
    if there == here or there in here.parents:
        raise ValueError(f"{option} {p}: is the working folder or holds it; --force replaces a record folder only")
    others = sorted(e.name for e in p.iterdir() if e.is_dir() and not _OWN_SUBFOLDER.fullmatch(e.name))
    if others:
        shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
        raise ValueError(
            f"{option} {p}: holds other folders ({shown}), so it is not one run's record; --force replaces a "
            "record folder only: give a folder of its own (e.g. a new subfolder)"
        )


def check_file(path, *, option: str, force: bool = False) -> Path:
    """The record file ``path`` if a run may write it (absent, or ``force``); a ValueError naming ``option``."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {p}: is a folder; give a file name")
    _check_creatable(p, option, "file")
    if p.exists() and not force:
        raise ValueError(f"{option} {p}: already exists and is never overwritten; --force replaces it, or give another")
    return p


class RecordFolder:
    """The folder of one run, from the check before the run to its end (a context manager; see the module).

    ``keep(exc)``: whether an exception leaves a partial record (default: KeyboardInterrupt, which SIGTERM and
    SIGHUP become on the command line); any other exception removes what the run wrote. ``resumable``: the
    note of a kept record says ``chil resume PATH``.
    """

    def __init__(
        self,
        path,
        *,
        option: str = "--out",
        force: bool = False,
        resume: bool = False,
        resumable: bool = True,
        keep: Callable[[BaseException], bool] | None = None,
    ):
        self.path = check_folder(path, option=option, force=force, resume=resume)
        self.option, self.resume, self.resumable = option, resume, resumable
        self.keep = keep or (lambda e: isinstance(e, KeyboardInterrupt))
        self._aside: Path | None = None
        self._created: list[Path] = []
        self._existed = self.path.is_dir()

    def __enter__(self) -> Path:
        p = self.path
        if not self.resume and is_record(p):  # force: set the old record aside until the new run ends
            self._aside = Path(tempfile.mkdtemp(prefix=f".{p.name}.replaced-", dir=p.absolute().parent))
            os.replace(p, self._aside / p.name)
            self._existed = False
        missing = []
        a = p.absolute()
        while not a.exists():
            missing.append(a)
            a = a.parent
        try:
            p.mkdir(parents=True, exist_ok=True)
            probe = tempfile.NamedTemporaryFile(dir=p, prefix=".write-check-", delete=True)  # noqa: SIM115
            probe.close()
        except OSError as e:
            self._restore()
            raise ValueError(f"{self.option} {p}: cannot write there ({e.strerror or e})") from None
        self._created = missing  # deepest first
        return p

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc is None:
            self._drop_aside()
            return
        if self.keep(exc) and (self.path / "run.json").is_file():
            self._mark_interrupted(exc)
            self._drop_aside()
            if self.resumable:
                exc.add_note(f"partial record in {self.path}: continue it with `chil resume {self.path}`")
            else:
                exc.add_note(f"partial record in {self.path}")
            return
        if not self.resume:
            self._remove_written()
            self._restore()

    # ---------------------------------------------------------------------------------------------- helpers
    def _mark_interrupted(self, exc: BaseException) -> None:
        run = self.path / "run.json"
        try:
            meta = json.loads(run.read_text())
        except (OSError, ValueError):
            return
        if isinstance(meta, dict) and not meta.get("complete", False):
            now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
            why = "interrupt" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"[:300]
            atomic_write_json(run, meta | {"status": INTERRUPTED, "interrupted_utc": now, "interrupted_by": why})

    def _remove_written(self) -> None:
        p = self.path
        if not p.exists():
            return
        if self._existed:  # an empty folder given by the user: empty it again
            for child in p.iterdir():
                shutil.rmtree(child) if child.is_dir() and not child.is_symlink() else child.unlink()
            return
        shutil.rmtree(p, ignore_errors=True)
        for d in self._created:
            if d != p.absolute():
                try:
                    d.rmdir()  # only if empty: never a folder someone else wrote into meanwhile
                except OSError:
                    break

    def _restore(self) -> None:
        if self._aside is not None:
            os.replace(self._aside / self.path.name, self.path)
            self._aside.rmdir()
            self._aside = None

    def _drop_aside(self) -> None:
        if self._aside is not None:
            shutil.rmtree(self._aside, ignore_errors=True)
            self._aside = None
