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

The one-ring model is used unchanged at every temperature. Bench time is read from
``chip.counters``; the twin's temperature profile advances with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from chil.chip import Chip, Counters
from chil.metrics import bits_from_rmse, rmse

from .lineshape import LineShape, scan_grid
from .method import StartHint
from .model import OneRingModel
from .program import program
from .registry import DEFAULT_METHOD
from .result import ProgramResult
from .spectra import find_dips, nearest_dips
from .stop import StopRule
from .weights import read_weights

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


def _grid(chip: Chip, margin_nm: float) -> np.ndarray:
    return scan_grid(chip.channel_wavelengths_nm, blue_nm=margin_nm, red_nm=margin_nm)


def reference_dips(chip: Chip, *, near_nm=None, margin_nm: float = 0.8, max_distance_nm: float = 0.35) -> np.ndarray:
    """Resonance of every ring (…, rows, cols) in nm from one spectrum per row at the present controls.

    Ring (i, j) is the dip nearest ``near_nm[..., i, j]`` (default: laser j) within
    ``max_distance_nm``; NaN where there is none. Costs one spectrum per row.
    """
    grid = _grid(chip, margin_nm)
    near = np.broadcast_to(
        chip.channel_wavelengths_nm if near_nm is None else np.asarray(near_nm, float), chip.control_shape
    )
    out = np.full(chip.control_shape, np.nan)
    for i in range(chip.rows):
        spectra = np.asarray(chip.read_spectrum(i, grid))
        flat = spectra.reshape((-1, len(grid)))
        near_i = near[..., i, :].reshape((-1, chip.cols))
        res_i = np.full(near_i.shape, np.nan)
        for b, s in enumerate(flat):
            res_i[b] = nearest_dips(find_dips(grid, s), near_i[b], window_nm=max_distance_nm)
        out[..., i, :] = res_i.reshape(out[..., i, :].shape)
    return out


def _row_dips(chip: Chip, grid) -> list:
    """Dips of every row spectrum: list over rows of lists over trials of dip arrays (nm)."""
    out = []
    for i in range(chip.rows):
        flat = np.asarray(chip.read_spectrum(i, grid)).reshape((-1, len(grid)))
        out.append([find_dips(grid, s) for s in flat])
    return out


def common_shift_nm(dips, reference_nm, *, max_shift_nm: float, tolerance_nm: float = 0.03) -> float:
    """The one shift s (nm) that puts the most reference resonances onto a measured dip (ties: smallest |s|).

    All rings of a chip see the same temperature, so their resonances move together; matching
    the whole set resolves shifts larger than half the channel spacing, where the nearest
    dip of one ring would be its neighbour's.
    """
    ref = np.asarray(reference_nm, dtype=float).ravel()
    d = np.asarray(dips, dtype=float).ravel()
    ok = np.isfinite(ref)
    if not np.any(ok) or d.size == 0:
        return 0.0
    cand = np.arange(-max_shift_nm, max_shift_nm + 1e-12, 0.002)
    dist = np.min(np.abs(d[None, None, :] - (ref[ok][None, :, None] + cand[:, None, None])), axis=-1)
    score = np.sum(dist < tolerance_nm, axis=1) - 1e-3 * np.mean(np.minimum(dist, tolerance_nm), axis=1) / tolerance_nm
    best = np.flatnonzero(score >= score.max() - 1e-12)
    return float(cand[best[np.argmin(np.abs(cand[best]))]])


def compensate_drift(
    chip: Chip,
    model: OneRingModel,
    reference_nm,
    *,
    rounds: int = 2,
    max_shift_nm: float = 0.6,
    ring_tolerance_nm: float = 0.05,
    allow_mirror: bool = True,
) -> dict:
    """Move every ring back to its reference weight: P -= shift / gamma, ``rounds`` times.

    Each round costs one spectrum per row and one heater update. A second round removes
    most of what the first leaves because of thermal crosstalk (moving every heater also
    changes the heat each ring receives from its neighbours; the model knows nothing of
    crosstalk).

    A ring whose way back needs P < 0 (a warm chip and a ring that had little heat) or more
    than its limit is sent instead to the mirror image of its reference resonance about its
    laser, 2 lambda_laser - lambda_ref: the same detuning on the other branch of the tuning
    curve, so the same weight (``allow_mirror``; Supplementary 7's right-branch switch,
    done in one move instead of by ChiL). Where neither is within the limits the ring is
    clipped and ChiL's feasibility check reports it.

    Returns the last round's controls ``p_mA2``, the shifts (nm) of every round, the goal
    resonances ``goal_nm`` (…, rows, cols) and ``branch_sign`` (…, rows, cols): -1 where the
    goal is blue of the laser (left branch, dW/dP < 0), +1 where it is red; pass it to
    :func:`model_gradient` to warm-start ChiL on the right branch.
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    goal = np.broadcast_to(np.asarray(reference_nm, dtype=float), chip.control_shape)
    out = []
    for k in range(int(rounds)):
        out.append(
            _compensate_once(
                chip,
                model,
                goal,
                max_shift_nm=max_shift_nm if k == 0 else ring_tolerance_nm * 2,
                ring_tolerance_nm=ring_tolerance_nm,
                allow_mirror=allow_mirror and k == 0,
            )
        )
        goal = out[-1]["goal_nm"]
    laser = np.broadcast_to(chip.channel_wavelengths_nm, chip.control_shape)
    return {
        "p_mA2": out[-1]["p_mA2"],
        "shift_nm": np.stack([o["shift_nm"] for o in out]),
        "common_shift_nm": np.stack([o["common_shift_nm"] for o in out]),
        "goal_nm": goal,
        "branch_sign": np.where(goal > laser, 1.0, -1.0),
        "mirrored": out[0]["mirrored"],
    }


def _measured_shift_nm(chip: Chip, reference_nm, *, max_shift_nm: float, ring_tolerance_nm: float):
    """Shift (nm) of every ring's resonance since ``reference_nm`` and the common shift of each trial.

    One spectrum per row. The common shift of each trial comes from :func:`common_shift_nm`;
    each ring then takes the dip nearest its shifted reference (within ``ring_tolerance_nm``),
    or the common shift where there is none.
    """
    grid = _grid(chip, max_shift_nm + 0.3)
    rows = _row_dips(chip, grid)
    flat_ref = reference_nm.reshape((-1, chip.rows, chip.cols))
    shift = np.zeros(flat_ref.shape)
    common = np.zeros(len(flat_ref))
    for b in range(len(flat_ref)):
        dips_b = [rows[i][b] for i in range(chip.rows)]
        common[b] = common_shift_nm(np.concatenate(dips_b), flat_ref[b], max_shift_nm=max_shift_nm)
        for i, d in enumerate(dips_b):
            shifted = nearest_dips(d, flat_ref[b, i] + common[b], window_nm=ring_tolerance_nm)
            shift[b, i] = np.where(np.isfinite(shifted), shifted - flat_ref[b, i], common[b])
    return shift.reshape(chip.control_shape), common.reshape(chip.batch_shape)


def _compensate_once(
    chip: Chip, model: OneRingModel, reference_nm, *, max_shift_nm: float, ring_tolerance_nm: float, allow_mirror: bool
) -> dict:
    """One round of :func:`compensate_drift`: measure the shifts, move every ring to its goal.

    ``reference_nm`` (…, rows, cols): resonances at the reference state, e.g.
    :func:`reference_dips` after programming, or the lasers for rings aligned by the
    initialisation. Returns the new controls, the shifts (nm), the goals and which rings
    were mirrored.
    """
    shift, common = _measured_shift_nm(
        chip, reference_nm, max_shift_nm=max_shift_nm, ring_tolerance_nm=ring_tolerance_nm
    )
    p_now = chip.controls()
    p_back = p_now - shift / model.gamma_nm_per_mA2
    goal = np.array(reference_nm, dtype=float)
    mirrored = np.zeros(chip.control_shape, dtype=bool)
    if allow_mirror:
        laser = np.broadcast_to(chip.channel_wavelengths_nm, chip.control_shape)
        mirror = 2.0 * laser - reference_nm
        p_mirror = p_back + (mirror - reference_nm) / model.gamma_nm_per_mA2
        p_max = np.broadcast_to(chip.limits.p_max_mA2, chip.control_shape)
        outside = (p_back < 0.0) | (p_back > p_max)
        mirrored = outside & (p_mirror >= 0.0) & (p_mirror <= p_max)
        p_back = np.where(mirrored, p_mirror, p_back)
        goal = np.where(mirrored, mirror, goal)
    p = chip.limits.clip(p_back)
    chip.set_controls(p)
    return {"p_mA2": p, "shift_nm": shift, "common_shift_nm": common, "goal_nm": goal, "mirrored": mirrored}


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

    duty_cycle : fraction of bench time given to monitoring (identity-input readings); the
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
                f"duty_cycle must be in (0, 1] (fraction of bench time spent monitoring), got {self.duty_cycle}"
            )
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.stop_bits < self.threshold_bits:
            raise ValueError(f"stop_bits ({self.stop_bits}) must be >= threshold_bits ({self.threshold_bits})")


@dataclass(frozen=True)
class TrackingResult:
    """One row per monitoring cycle (arrays of length n_cycles); bench time in s.

    monitored_bits : measured precision of the monitoring reading (before any correction).
    corrected_steps : ChiL steps taken in that cycle (0: none needed).
    probes : whatever ``probe(chip)`` returned before and after each cycle's correction.
    overhead_fraction : (monitoring + correction bench time) / total bench time.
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
    """Keep ``target`` programmed for ``duration_s`` of bench time while ``compute`` uses the chip.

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
    t0 = chip.counters.bench_time_s
    start = chip.counters.snapshot()
    times, bits, steps, before, after, statuses = [], [], [], [], [], []
    t_mon = t_cor = 0.0
    block_s = None
    while chip.counters.bench_time_s - t0 < duration_s:
        tm = chip.counters.bench_time_s
        w = read_weights(chip, n_average=config.n_average)
        dt_mon = chip.counters.bench_time_s - tm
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
            tc = chip.counters.bench_time_s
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
            statuses.append(c.result.status.name)
            t_cor += chip.counters.bench_time_s - tc
        steps.append(n)
        if probe is not None:
            after.append(probe(chip))
        if block_s > 0:
            compute(chip, block_s)
    total = chip.counters.bench_time_s - t0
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
