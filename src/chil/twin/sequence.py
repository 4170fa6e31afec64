"""Many readings at many control settings in one call of the twin, with the numbers of the call-by-call loop.

``TwinChip.measure_sequence(p, x, n_average=, take=, apply=)`` is, by definition,

    for k in range(K):
        if apply[k]: chip.set_controls(p[k])
        for j in range(J):
            if take[k, j]: y[k, j] = chip.measure(x[k, j], n_average=n_average[j])

(a tiled matrix product: K tiles, J passes per tile). Evaluated here with the bank's arrays stacked
over all readings: the lab clock, the temperature wander and every noise draw are taken in the
loop's order and with its floating-point operations (one ``standard_normal`` call of the total
length gives the same numbers as the loop's calls one after the other), the crosstalk heating is
computed once per setting as in ``set_controls`` + ``measure``, and the through-port formula is
the same elementwise, so the result equals the loop's bit for bit (``tests/twin/test_sequence.py``).
With injected faults (whose hooks may act per reading) the loop itself runs.
"""

from __future__ import annotations

import math

import numpy as np

from chil.chip import check_controls
from chil.twin.ambient import ConstantTemperature, RampTemperature, SampledTemperature, StepTemperature, SumTemperature
from chil.twin.bank import SERIES_MIN_RINGS

__all__ = ["measure_sequence", "measure_sequence_loop"]

#: Largest number of through-port terms (readings x batch x rings x lit channels) evaluated at once.
MAX_ELEMENTS = 2**22


def _arguments(chip, p_mA2, x, n_average, take, apply):
    """Validated (p, x, n_average (J,), take (K, J), apply (K,)); raises ValueError / LimitError first."""
    p = np.asarray(p_mA2, dtype=float)
    if p.ndim != len(chip.control_shape) + 1:
        raise ValueError(f"controls have shape {p.shape}; expected (K, {', '.join(map(str, chip.control_shape))})")
    k_steps = p.shape[0]
    x = np.asarray(x, dtype=float)
    if x.ndim < 3 or x.shape[0] != k_steps or x.shape[2:] not in ((chip.cols,), chip.batch_shape + (chip.cols,)):
        raise ValueError(
            f"inputs have shape {x.shape}; expected ({k_steps}, J, {chip.cols}) or ({k_steps}, J, *batch, {chip.cols})"
        )
    j_reads = x.shape[1]
    default = chip.params.n_average
    n_avg = np.broadcast_to(np.asarray(default if n_average is None else n_average, dtype=object), (j_reads,))
    n_avg = np.array([default if n is None else int(n) for n in n_avg], dtype=int)
    if np.any(n_avg < 1):
        raise ValueError(f"n_average must be >= 1, got {n_average}")
    take = np.ones((k_steps, j_reads), bool) if take is None else np.asarray(take, bool)
    apply = np.ones(k_steps, bool) if apply is None else np.asarray(apply, bool)
    if take.shape != (k_steps, j_reads) or apply.shape != (k_steps,):
        raise ValueError(f"take must have shape {(k_steps, j_reads)} and apply {(k_steps,)}")
    if take.any():
        lit = x[take]
        if not (lit.min() >= 0 and lit.max() <= 1):
            raise ValueError("input powers must be finite relative powers in [0, 1] per channel")
    if apply.any():
        check_controls(p[apply], shape=(int(apply.sum()),) + tuple(chip.control_shape), limits=chip.limits)
    return p, x, n_avg, take, apply


def measure_sequence_loop(chip, p, x, n_avg, take, apply) -> np.ndarray:
    """The definition: set_controls and measure one call after the other (validated arguments)."""
    y = np.zeros(x.shape[:2] + tuple(chip.batch_shape) + (chip.rows,))
    for k in range(p.shape[0]):
        if apply[k]:
            chip.set_controls(p[k])
        for j in range(x.shape[1]):
            if take[k, j]:
                y[k, j] = chip.measure(x[k, j], n_average=int(n_avg[j]))
    return y


def measure_sequence(chip, p_mA2, x, *, n_average=None, take=None, apply=None) -> np.ndarray:
    """``chip.measure_sequence`` (see the module docstring) for a :class:`chil.twin.TwinChip`."""
    p, x, n_avg, take, apply = _arguments(chip, p_mA2, x, n_average, take, apply)
    if chip.faults:
        return measure_sequence_loop(chip, p, x, n_avg, take, apply)
    prm, counters, batch = chip.params, chip.counters, tuple(chip.batch_shape)
    k_steps, j_reads = take.shape
    # the clock and the controls each reading sees, in the loop's order and float operations
    t = counters.lab_time_s
    setting = np.empty(k_steps, int)  # which applied setting (index into p) each step reads at; -1: the present
    current, times, steps, reads = -1, [], [], []
    for k in range(k_steps):
        if apply[k]:
            current = k
            t += prm.settle_time_s
        setting[k] = current
        for j in range(j_reads):
            if take[k, j]:
                times.append(t)
                steps.append(k)
                reads.append(j)
                t += prm.integration_time_s * int(n_avg[j])
    y = np.zeros(x.shape[:2] + batch + (chip.rows,))
    if times:
        _readings(chip, p, x, n_avg, setting, times, steps, reads, y)
    if apply.any():
        chip._p = p[np.flatnonzero(apply)[-1]].copy()
    counters.control_updates += int(apply.sum())
    counters.readings += len(times)
    counters.raw_readings += int(sum(int(n_avg[j]) for j in reads))
    counters.lab_time_s = t
    return y


def _readings(chip, p, x, n_avg, setting, times, steps, reads, y) -> None:
    """Fill y[steps, reads] with the noisy readings taken at ``times`` (the loop's noise, drawn at once)."""
    prm, bank, batch = chip.params, chip.bank, tuple(chip.batch_shape)
    m, n = chip.rows, chip.cols
    n_batch = int(np.prod(batch, dtype=int))
    sigma = prm.ambient_wander_K_per_sqrt_s
    # temperature wander: one draw of batch_shape per reading after time has passed (delta_T_K)
    dts = [ti - tp for ti, tp in zip(times, [chip._wander_time_s, *times[:-1]], strict=True)]
    wander = [dt > 0 and sigma > 0 for dt in dts]
    sizes = [(n_batch if w else 0) + n_batch * m * n + n_batch * m for w in wander]
    z = chip.rng.standard_normal(sum(sizes))
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int)
    wander_K = _wander(chip._wander_K, sigma, dts, wander, z, starts, batch)
    chip._wander_K, chip._wander_time_s = wander_K[-1], times[-1]
    # as delta_T_K: the profile at each reading's time plus the wander
    if _elementwise_profile(chip.ambient):
        offset = np.asarray(chip.ambient.offset_K(np.asarray(times)), dtype=float)
        dT = offset.reshape((-1,) + (1,) * len(batch)) + wander_K
    else:  # a profile need not take arrays: one call per reading, as delta_T_K makes them
        offsets = [np.asarray(chip.ambient.offset_K(ti), dtype=float) for ti in times]
        dT = np.stack([o + wk for o, wk in zip(offsets, wander_K, strict=True)])
    # noise of each reading: fluctuation (batch, m, n), then detector (batch, m)
    at = starts + np.where(wander, n_batch, 0)
    idx = at[:, None] + np.arange(n_batch * m * n)
    fluct_z = z[idx].reshape((len(times),) + batch + (m, n))
    idx = at[:, None] + n_batch * m * n + np.arange(n_batch * m)
    det_z = z[idx].reshape((len(times),) + batch + (m,))
    steps_a, reads_a = np.asarray(steps), np.asarray(reads)
    xs = x[steps_a, reads_a]  # (R, cols) or (R, *batch, cols)
    lit = np.flatnonzero(np.logical_or.reduce((xs != 0).reshape(-1, n), axis=0))
    heat = _heat_per_setting(chip, p, setting)
    # the heater's phase once per setting, as the loop's readings of a setting share it (large banks only)
    phases = bank.heater_phase(heat) if bank.lambda0_nm.size >= SERIES_MIN_RINGS else None
    per_reading = max(1, n_batch * m * n * max(lit.size, 1))
    chunk = max(1, MAX_ELEMENTS // per_reading)
    shape = batch + (m, n)
    for lo in range(0, len(times), chunk):
        sl = slice(lo, lo + chunk)
        at_setting = setting[steps_a[sl]] + 1
        phase = None if phases is None else tuple(a[at_setting] for a in phases)
        w = np.zeros((len(at_setting),) + shape)
        if lit.size == n:
            w[...] = bank.weights_from_heat(heat[at_setting], dT[sl], phase=phase)
        elif lit.size:
            w[..., lit] = bank.weights_from_heat(heat[at_setting], dT[sl], channels=lit, phase=phase)
        navg = n_avg[reads_a[sl]].astype(float)
        rel = np.array([prm.relative_power_noise / math.sqrt(v) for v in navg]).reshape((-1,) + (1,) * len(shape))
        det = np.array([prm.detector_noise_mW / math.sqrt(v) for v in navg]).reshape((-1,) + (1,) * (len(batch) + 1))
        fluct = 1.0 + rel * fluct_z[sl]
        xl = xs[sl].reshape((len(at_setting),) + (1,) * (len(batch) + 1 - (xs.ndim - 1)) + xs.shape[1:])
        y_mW = prm.channel_power_mW * np.add.reduce(w * fluct * xl[..., None, :], axis=-1)
        y_mW = y_mW + det * det_z[sl]
        y[steps_a[sl], reads_a[sl]] = y_mW / prm.channel_power_mW


def _wander(w0, sigma, dts, draws, z, starts, batch) -> np.ndarray:
    """The temperature wander (K) at every reading (R, *batch): delta_T_K's w <- w + sigma sqrt(dt) z, in order."""
    n_batch = int(np.prod(batch, dtype=int))
    inc = [
        sigma * math.sqrt(dt) * z[s : s + n_batch].reshape(batch) if d else None
        for dt, d, s in zip(dts, draws, starts, strict=True)
    ]
    every = [v for v in inc if v is not None]
    if len(every) == len(inc):  # cumsum adds one after the other, as the loop does
        return np.cumsum(np.stack([np.asarray(w0, dtype=float), *every]), axis=0)[1:]
    out, w = [], w0
    for v in inc:
        w = w if v is None else w + v
        out.append(w)
    return np.stack(out)


def _elementwise_profile(profile) -> bool:
    """Whether ``offset_K`` of an array of times is, entry by entry, the profile at each time (chil's profiles)."""
    if isinstance(profile, SumTemperature):
        return all(_elementwise_profile(part) for part in profile.parts)
    return type(profile) in (ConstantTemperature, StepTemperature, RampTemperature, SampledTemperature)


def _heat_per_setting(chip, p, setting) -> np.ndarray:
    """Crosstalk heating of the present controls (index 0) and of every applied setting (index k + 1),
    each from its own ``crosstalk.apply`` call, as ``set_controls`` + ``measure`` compute it."""
    m, n = chip.rows, chip.cols
    heat = np.empty((p.shape[0] + 1,) + p.shape[1:])
    heat[0] = chip.bank.crosstalk_heat(chip.applied_controls())
    apply = chip.bank.crosstalk.apply
    for k in np.unique(setting[setting >= 0]):
        heat[k + 1] = apply(p[k].reshape(p.shape[1:-2] + (m * n,))).reshape(p.shape[1:])
    return heat
