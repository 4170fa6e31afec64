"""Atomic file writes: a temporary file in the same folder, fsync, rename.

Nothing half-written is ever left behind: a run interrupted while writing keeps the previous
version of the file. Used by run records (:mod:`chil.records`), the one-ring model's JSON and
the bench's run record.
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "atomic_write_text",
    "atomic_write_json",
    "atomic_write_npz",
    "to_jsonable",
    "read_text_file",
    "parse_record",
]

_log = logging.getLogger("chil.files")


def _atomic_write(path, write, *, binary: bool) -> None:
    """Call ``write(file)`` on a temporary file in the same folder, fsync, then rename onto ``path``.

    The file gets the usual permissions (0666 less the umask), not mkstemp's private 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
        _log.debug("wrote %s", path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder, then rename."""
    _atomic_write(path, lambda f: f.write(text), binary=False)


def to_jsonable(obj):
    """Convert numpy scalars/arrays, tuples and enums to plain JSON types."""
    import enum

    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, enum.Enum):
        return obj.name
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def read_text_file(path, *, what: str, how_to_make: str) -> str:
    """The text of the file ``path``; a ValueError saying which kind of file (``what``) is missing and how to make
    one (``how_to_make``) when it does not exist."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} file {p} does not exist; {how_to_make}")
    return p.read_text()


def parse_record(text: str, *, schema: str, what: str, source: str, hint: str = "") -> dict:
    """A JSON object tagged ``"schema": schema`` (a model, a plan, a preparation); a ValueError naming ``source``
    when the text is not JSON or not that kind of file (``hint``: how to make one)."""
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{source}: not valid JSON ({e})") from None
    if not isinstance(d, dict) or d.get("schema") != schema:
        raise ValueError(f'{source}: not a chil {what} (expected "schema": "{schema}"){"; " + hint if hint else ""}')
    return d


def atomic_write_json(path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically (NumPy values made plain)."""
    atomic_write_text(path, json.dumps(to_jsonable(data), indent=2))


def atomic_write_npz(path, arrays: dict) -> None:
    """Write ``arrays`` (name -> array) as an NPZ file via a temporary file, then rename."""
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    _atomic_write(path, lambda f: np.savez(f, **named), binary=True)
