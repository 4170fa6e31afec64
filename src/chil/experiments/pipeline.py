"""Programming trials on a prepared twin: many targets in lock-step on the same fabricated bank.

A chip is prepared once with :func:`chil.prepare` (unbatched); the trials then run on a batched twin
that shares the same fabricated bank (same chip, independent noise per trial), so a Monte-Carlo study
over hundreds of targets is a handful of vectorised evaluations per iteration.
"""

from __future__ import annotations

import numpy as np

from chil.control import DEFAULT_METHOD, get_method
from chil.control.methods.lut import build_lut
from chil.control.result import ProgramResult
from chil.metrics import bit_precision
from chil.progress import task
from chil.session import Session
from chil.twin import TwinChip

__all__ = ["twin_of", "trial_chip", "run_trials", "run_chil_trials", "run_lut_trials", "true_bits"]


def twin_of(session: Session) -> TwinChip:
    """The twin a session was prepared on (experiments use its fabricated bank); a ValueError for a bench."""
    if not isinstance(session.chip, TwinChip):
        raise ValueError("this needs a twin's fabricated bank: prepare a TwinChip (chil.twin.make_twin)")
    return session.chip


def trial_chip(session: Session, batch: int, *, seed: int, ambient=None) -> TwinChip:
    """A batched twin on the session's fabricated bank, controls at the initialisation point."""
    twin = twin_of(session)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7919]))
    chip = TwinChip(twin.bank, rng, batch=batch, ambient=ambient if ambient is not None else twin.ambient)
    chip.start_clock_at(twin.counters.lab_time_s)
    chip.set_controls(np.broadcast_to(session.init.p_mA2, chip.control_shape))
    return chip


def run_trials(
    session: Session,
    targets: np.ndarray,
    *,
    method: str = DEFAULT_METHOD,
    seed: int,
    ambient=None,
    calibration_data=None,
    **options,
) -> tuple[ProgramResult, TwinChip]:
    """Program every target of ``targets`` (B, rows, cols) with ``method`` from the initialisation controls.

    A calibrated method (a lookup table) is calibrated once, on the unbatched characterisation chip,
    unless ``calibration_data`` is given, and reports that as its calibration; the other methods report
    the preparation's.
    """
    spec = get_method(method)
    if spec.calibrate is not None and calibration_data is None:
        calibration_data = spec.calibrate(session.chip, session.model)
    chip = trial_chip(session, len(targets), seed=seed, ambient=ambient)
    with task(f"{len(targets)} trials of {method}", total=1) as t:
        res = session.on(chip).program(
            targets,
            method=method,
            calibration=None if spec.calibrate is not None else session.calibration,
            calibration_data=calibration_data,
            **options,
        )
        t.advance(note=f"{res.bits:.2f} bit measured")
    return res, chip


def run_chil_trials(session: Session, targets: np.ndarray, *, seed: int, ambient=None, **options):
    """The paper's rule on every target (``run_trials(..., method="chil")``)."""
    return run_trials(session, targets, method="chil", seed=seed, ambient=ambient, **options)


def run_lut_trials(session: Session, targets: np.ndarray, *, seed: int, k: int = 50, lut=None, ambient=None):
    """LUT programming of every target (the table built once, on the unbatched chip, unless given)."""
    lut = build_lut(session.chip, session.model, k=k) if lut is None else lut
    return run_trials(session, targets, method="lut", seed=seed, ambient=ambient, calibration_data=lut)


def true_bits(chip: TwinChip, result: ProgramResult) -> float:
    """Precision of the noise-free weights at the final controls (twin only), pooled over trials."""
    return float(bit_precision(chip.true_weights(result.p_mA2), result.target, axis=None))
