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

__all__ = ["atomic_write_text", "atomic_write_json", "atomic_write_npz", "to_jsonable"]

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


def atomic_write_json(path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically (NumPy values made plain)."""
    atomic_write_text(path, json.dumps(to_jsonable(data), indent=2))


def atomic_write_npz(path, arrays: dict) -> None:
    """Write ``arrays`` (name -> array) as an NPZ file via a temporary file, then rename."""
    named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
    _atomic_write(path, lambda f: np.savez(f, **named), binary=True)
