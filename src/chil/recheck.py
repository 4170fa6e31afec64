"""A preparation reused: a few readings say whether the chip is still where the saved preparation says, and
only the rings that moved are re-aligned (``chil calibrate --out prep.json``, then ``chil program --prep``).

:func:`reference` is taken when the preparation is saved: the weights read at the initialisation's controls
(every ring on its laser, averaged readings), the chip's temperature offset where the chip reports one (the
twin; a bench has no thermometer in chil) and the time. :func:`check` reads the same weights again on the
chip the preparation is loaded on (``cols`` readings, ``n_average`` averaged each): rings whose weight moved by
more than ``tolerance`` are moved back to their lasers with the drift compensation of
:func:`chil.control.tracking.drift.compensate_drift` (one round: one spectrum per row), the others keep their
saved controls, and one more reading says whether the re-alignment worked.
"""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime

import numpy as np

from chil.control.tracking.drift import compensate_drift
from chil.control.weights import read_weights
from chil.session import Session

__all__ = ["reference", "check", "TOLERANCE"]

#: Largest change of a ring's weight at the initialisation controls that is not a move (a weight from 0 to 1;
#: a few times the readings' noise, far below what 0.1 K of drift does at the bottom of a dip).
TOLERANCE = 0.03


def _temperature(chip) -> float | None:
    t = getattr(chip, "delta_T_K", None)
    return None if t is None else float(np.mean(t()))


def reference(session: Session, *, n_average: int = 4) -> dict:
    """What a later :func:`check` compares against (JSON-ready): weights at the initialisation controls, the
    readings they took, the chip's temperature offset (K, or None) and the time (UTC)."""
    chip = session.chip
    chip.set_controls(session.init.p_mA2)
    w = read_weights(chip, n_average=n_average)
    return {
        "weights": w,
        "n_average": n_average,
        "temperature_offset_K": _temperature(chip),
        "time_utc": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def check(session: Session, ref: dict, *, tolerance: float = TOLERANCE, source: str = "the preparation") -> tuple:
    """``(session, report)``: the session ready to program on its chip (re-aligned where rings moved; its
    ``calibration`` is now what the check cost, the saved preparation's cost is in the report) and what the check
    found: ``moved`` (rings), ``realigned``, ``still_off`` (rings the re-alignment did not bring
    back), the largest weight change, temperatures, and the check's cost (``counters``)."""
    chip = session.chip
    try:
        w_ref = np.asarray(ref["weights"], dtype=float)
        n_average = int(ref.get("n_average", 4))
    except (KeyError, TypeError, ValueError):
        raise ValueError(
            f"{source}: field check.weights missing or malformed; save it again with chil calibrate"
        ) from None
    if w_ref.shape != tuple(chip.control_shape):
        raise ValueError(f"{source}: check.weights has shape {w_ref.shape}; this chip is {chip.control_shape}")
    start = chip.counters.snapshot()
    chip.set_controls(session.init.p_mA2)
    w = read_weights(chip, n_average=n_average)
    delta = np.abs(w - w_ref)
    moved = ~(delta <= tolerance)  # NaN: moved
    report = {
        "tolerance": tolerance,
        "largest_change": float(np.nanmax(delta)) if np.any(np.isfinite(delta)) else None,
        "moved": [list(map(int, ix)) for ix in np.argwhere(moved)],
        "realigned": False,
        "still_off": [],
        "temperature_offset_K": {"saved": ref.get("temperature_offset_K"), "now": _temperature(chip)},
        "saved_utc": ref.get("time_utc"),
    }
    if np.any(moved):
        lasers = np.broadcast_to(np.asarray(chip.channel_wavelengths_nm, dtype=float), chip.control_shape)
        back = compensate_drift(chip, session.model, lasers, rounds=1)
        p = chip.limits.clip(np.where(moved, back["p_mA2"], session.init.p_mA2))
        chip.set_controls(p)
        w2 = read_weights(chip, n_average=n_average)
        report.update(
            realigned=True,
            common_shift_nm=float(np.ravel(back["common_shift_nm"])[0]),
            still_off=[list(map(int, ix)) for ix in np.argwhere(~(np.abs(w2 - w_ref) <= tolerance))],
        )
        session = dataclasses.replace(
            session, init=dataclasses.replace(session.init, p_mA2=p), preparation=f"{session.preparation}, re-aligned"
        )
    cost = chip.counters.since(start)
    report["counters"] = cost.as_dict()
    report["saved_calibration"] = session.calibration.as_dict()
    return dataclasses.replace(session, calibration=cost), report
