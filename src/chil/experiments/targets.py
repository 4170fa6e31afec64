"""Target weight matrices: random draws and files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["random_targets", "load_target_file", "load_targets_file", "TARGET_LOW", "TARGET_HIGH"]

#: Default range of random targets: inside the weights every ring of the paper chip reaches
#: on the left branch at 22 degC (min ~0.002 at resonance; the max at P = 0 depends on how far
#: blue of its laser fabrication left the ring and on crosstalk from heated neighbours, and
#: falls to ~0.93 for the least-detuned rings).
TARGET_LOW, TARGET_HIGH = 0.05, 0.90


def random_targets(
    rng: np.random.Generator, shape, *, low: float = TARGET_LOW, high: float = TARGET_HIGH
) -> np.ndarray:
    """Uniform random target weights in [low, high]."""
    if not 0 <= low < high <= 1:
        raise ValueError(f"target range must satisfy 0 <= low < high <= 1, got [{low}, {high}]")
    return rng.uniform(low, high, size=tuple(shape))


def load_target_file(path, shape) -> np.ndarray:
    """Load a (rows, cols) target from .npy, .csv or .json (a nested list); validate it."""
    return _load(path, shape, many=False)


def load_targets_file(path, shape) -> np.ndarray:
    """Load several targets, (n, rows, cols), from .npy or .json (a list of (rows, cols) nested lists; one
    (rows, cols) matrix is one target); validate every one. A ValueError names the file and what is wrong."""
    return _load(path, shape, many=True)


def _load(path, shape, *, many: bool) -> np.ndarray:
    p = Path(path)
    what = "targets file" if many else "target file"
    if not p.is_file():
        raise ValueError(f"{what} {p} does not exist (use --target random or a .npy/.csv/.json file)")
    try:
        if p.suffix == ".npy":
            t = np.load(p, allow_pickle=False)
        elif p.suffix == ".csv" and not many:
            t = np.loadtxt(p, delimiter=",", ndmin=2)
        elif p.suffix == ".json":
            t = np.asarray(json.loads(p.read_text()))
        else:
            allowed = ".npy or .json" if many else ".npy, .csv or .json"
            raise ValueError(f"{what} {p}: unsupported extension {p.suffix!r}; use {allowed}")
        if np.iscomplexobj(t):
            raise ValueError(f"{what} {p}: complex weights are refused; weights are real numbers in [0, 1]")
        t = np.asarray(t, dtype=float)
    except (OSError, json.JSONDecodeError, EOFError) as e:
        raise ValueError(f"{what} {p}: cannot be read ({e})") from None
    except (ValueError, TypeError, OverflowError) as e:
        if str(p) in str(e):
            raise
        raise ValueError(
            f"{what} {p}: not a numeric (rows, cols) array ({e}); expected a {shape[0]} x "
            f"{shape[1]} array of weights in [0, 1]"
        ) from None
    if many and t.shape == tuple(shape):
        t = t[None]
    want = ("n",) + tuple(shape) if many else tuple(shape)
    if t.shape[-2:] != tuple(shape) or t.ndim != len(want) or (many and t.shape[0] == 0):
        raise ValueError(f"{what} {p}: shape {t.shape} does not match the bank {want} (rows, cols)")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{what} {p}: contains NaN or inf")
    if np.any(t < 0) or np.any(t > 1):
        raise ValueError(f"{what} {p}: weights must lie in [0, 1], got [{t.min():.4g}, {t.max():.4g}]")
    return t
