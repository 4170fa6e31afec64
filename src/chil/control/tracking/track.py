"""Keeping a programmed bank on target while it is used: recovery and continuous tracking.

A bank that computes for hours drifts with its temperature. This module keeps it
programmed, through the :class:`chil.chip.Chip` interface only:

* :func:`track` interleaves identity-input monitoring (one reading per column) with the
  user's computation at a configurable duty cycle, and corrects with a few programming steps
  (the default method) whenever the monitored precision falls below a threshold;
* :func:`correct` runs those steps through the one driver, warm-started from the monitoring
  reading (its first iterate) and the rings' branches;
* :func:`reference_dips` and :func:`compensate_drift` handle a large temperature step:
  one spectrum per row gives every resonance's shift since the reference, and
  P -= shift / gamma (the one-ring model's tuning efficiency) moves each ring back before
  ChiL polishes (a shift of a whole line width would otherwise put rings on the other
  branch of their tuning curve, where the first ChiL steps go the wrong way).

The one-ring model is used unchanged at every temperature. Lab time is read from
``chip.counters``; the twin's temperature profile advances with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from chil.chip import Chip, Counters
from chil.control.method import StartHint
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.control.program import program
from chil.control.registry import DEFAULT_METHOD
from chil.control.result import ProgramResult
from chil.control.stop import StopRule
from chil.control.tracking.drift import common_shift_nm, compensate_drift, reference_dips
from chil.control.weights import read_weights
from chil.metrics import bits_from_rmse, rmse

__all__ = [
    "model_gradient",
    "reference_dips",
    "common_shift_nm",
    "compensate_drift",
    "correct",
    "Correction",
    "TrackingConfig",
    "TrackingResult",
    "track",
]


def model_gradient(model: OneRingModel, w, *, sign=-1.0) -> np.ndarray:
    """dW/dP (1/mA^2) of a full-depth Lorentzian dip at weight ``w``, whose peak slope is G_max.

    ``sign`` is -1 on the left (blue) branch and +1 on the right; the magnitude is clamped to
    the model's [G_min, G_max] (:meth:`LineShape.slope_per_mA2`).
    """
    return LineShape.from_model(model, full_depth=True).slope_per_mA2(
        w, sign=sign, g_min_per_mA2=model.g_min_per_mA2, g_max_per_mA2=model.g_max_per_mA2
    )


@dataclass(frozen=True)
class Correction:
    """A burst of programming steps: the result, its history from the monitoring reading on."""

    result: ProgramResult


def correct(
    chip: Chip,
    target,
    model: OneRingModel,
    *,
    method: str = DEFAULT_METHOD,
    w_now=None,
    grad=None,
    slope_sign=None,
    max_steps: int = 5,
    stop_bits: float | None = None,
    n_average: int | None = None,
    patience: int = 5,
    **options,
) -> Correction:
    """Up to ``max_steps`` programming steps of ``method`` from the present controls (no verification reading).

    ``w_now`` : weights already measured at the present controls (e.g. the monitoring reading), used
    as iteration 0 instead of a new reading. ``grad`` : a warm-start gradient (…, rows, cols) in
    1/mA^2 for the paper's rule; ``slope_sign`` : -1 (left branch, default) or +1 (right branch) per
    ring, e.g. ``compensate_drift(...)["branch_sign"]``: the paper's rule starts from the model's
    Lorentzian slope at the measured weight on that branch, chil-fast aims at that branch.
    ``stop_bits`` : stop as soon as the measured precision reaches this. ``options`` go to the method.
    """
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    target = np.broadcast_to(np.asarray(target, dtype=float), chip.control_shape)
    sign = -np.ones(chip.control_shape) if slope_sign is None else slope_sign
    hint = StartHint(slope_sign=sign, gradient_per_mA2=grad)
    res = program(
        chip,
        target,
        model,
        method=method,
        p0_mA2=chip.controls(),
        w0=w_now,
        hint=hint,
        verify=False,
        stop=StopRule(target_bits=stop_bits, max_iterations=max_steps, patience=patience),
        n_average=n_average,
        **options,
    )
    return Correction(result=res)


@dataclass(frozen=True)
class TrackingConfig:
    """How a bank is kept programmed.

    duty_cycle : fraction of lab time given to monitoring (identity-input readings); the
        computation block between two monitors lasts t_monitor (1 - d) / d. Corrections
        come on top and are reported as overhead.
    threshold_bits : correct when the monitored precision falls below this (bit).
    stop_bits : a correction stops once the measured precision reaches this (bit).
    max_steps : programming steps per correction at most.
    n_average : readings averaged per monitoring reading and per correction step (default 1: a
        correction must be quick; None: the chip's default for monitoring, the method's choice for
        corrections — chil-fast then averages 16 readings near its noise floor, which costs more
        overhead than it gains while the bank drifts; docs/drift.md compares both).
    method : the programming method of the corrections (default: ``DEFAULT_METHOD``).
    """

    duty_cycle: float = 0.1
    threshold_bits: float = 9.0
    stop_bits: float = 9.0
    max_steps: int = 5
    n_average: int | None = 1
    method: str = DEFAULT_METHOD

    def __post_init__(self):
        if not 0 < self.duty_cycle <= 1:
            raise ValueError(
                f"duty_cycle must be in (0, 1] (fraction of lab time spent monitoring), got {self.duty_cycle}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.stop_bits < self.threshold_bits:
            raise ValueError(f"stop_bits ({self.stop_bits}) must be >= threshold_bits ({self.threshold_bits})")


@dataclass(frozen=True)
class TrackingResult:
    """One row per monitoring cycle (arrays of length n_cycles); lab time in s.

    monitored_bits : measured precision of the monitoring reading (before any correction).
    corrected_steps : ChiL steps taken in that cycle (0: none needed).
    probes : whatever ``probe(chip)`` returned before and after each cycle's correction.
    overhead_fraction : (monitoring + correction lab time) / total lab time.
    """

    time_s: np.ndarray
    monitored_bits: np.ndarray
    corrected_steps: np.ndarray
    monitor_time_s: float
    correction_time_s: float
    total_time_s: float
    counters: Counters
    config: TrackingConfig
    probes_before: tuple = ()
    probes_after: tuple = ()
    statuses: tuple = field(default=())

    @property
    def overhead_fraction(self) -> float:
        return (self.monitor_time_s + self.correction_time_s) / max(self.total_time_s, 1e-300)

    def summary(self) -> dict:
        return {
            "cycles": int(len(self.time_s)),
            "corrections": int(np.sum(self.corrected_steps > 0)),
            "correction_steps": int(np.sum(self.corrected_steps)),
            "median_monitored_bits": float(np.median(self.monitored_bits)),
            "min_monitored_bits": float(np.min(self.monitored_bits)),
            "monitor_time_s": self.monitor_time_s,
            "correction_time_s": self.correction_time_s,
            "total_time_s": self.total_time_s,
            "overhead_fraction": self.overhead_fraction,
            "measurements": self.counters.measurements,
        }


def track(
    chip: Chip,
    target,
    model: OneRingModel,
    *,
    duration_s: float,
    compute: Callable[[Chip, float], None],
    config: TrackingConfig = TrackingConfig(),
    probe: Callable[[Chip], object] | None = None,
) -> TrackingResult:
    """Keep ``target`` programmed for ``duration_s`` of lab time while ``compute`` uses the chip.

    Each cycle: monitor (identity inputs), correct (``config.method``) if the monitored precision is
    below ``config.threshold_bits``, then ``compute(chip, seconds)`` for the computation
    block set by the duty cycle (the caller's workload; it must use about that much bench
    time). ``probe(chip)`` (optional, e.g. the twin's true precision) is recorded before
    and after each correction. Unbatched chips only: a bench has one clock per chip.
    """
    if chip.batch_shape:
        raise ValueError("track() runs one chip on its own bench clock; give an unbatched chip (batch=None)")
    if duration_s <= 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    target = np.asarray(target, dtype=float)
    t0 = chip.counters.lab_time_s
    start = chip.counters.snapshot()
    times, bits, steps, before, after, statuses = [], [], [], [], [], []
    t_mon = t_cor = 0.0
    block_s = None
    while chip.counters.lab_time_s - t0 < duration_s:
        tm = chip.counters.lab_time_s
        w = read_weights(chip, n_average=config.n_average)
        dt_mon = chip.counters.lab_time_s - tm
        t_mon += dt_mon
        if block_s is None:
            block_s = dt_mon * (1.0 - config.duty_cycle) / config.duty_cycle
        b = float(bits_from_rmse(rmse(w, target)))
        times.append(tm - t0)
        bits.append(b)
        if probe is not None:
            before.append(probe(chip))
        n = 0
        if b < config.threshold_bits:
            tc = chip.counters.lab_time_s
            c = correct(
                chip,
                target,
                model,
                method=config.method,
                w_now=w,
                max_steps=config.max_steps,
                stop_bits=config.stop_bits,
                n_average=config.n_average,
            )
            n = int(c.result.iterations)
            statuses.append(c.result.stop_reason.name)
            t_cor += chip.counters.lab_time_s - tc
        steps.append(n)
        if probe is not None:
            after.append(probe(chip))
        if block_s > 0:
            compute(chip, block_s)
    total = chip.counters.lab_time_s - t0
    return TrackingResult(
        time_s=np.asarray(times),
        monitored_bits=np.asarray(bits),
        corrected_steps=np.asarray(steps),
        monitor_time_s=t_mon,
        correction_time_s=t_cor,
        total_time_s=total,
        counters=chip.counters.since(start),
        config=config,
        probes_before=tuple(before),
        probes_after=tuple(after),
        statuses=tuple(statuses),
    )
