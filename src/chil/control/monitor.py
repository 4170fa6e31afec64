"""The health monitor: per-ring fault detection composed into every programming run.

The driver passes every iterate through the monitor before the method sees it. Nothing here
sees the chip: the monitor works on the controls that were applied, the weights that were
read and the one-ring model (its gradient range), with the pure checks of
:mod:`chil.control.health`. It leaves a healthy ring's reading untouched, so on a healthy
chip every method runs exactly its own rule. What it does (docs/reliability.md):

* a NaN/inf reading, or a reading of a laser channel that went dark, is not used: the ring
  gets its last usable reading and its P is held; many in a row flag the ring;
* a ring whose weight does not move although P moved far (open or stuck heater) is flagged
  and returned to its initial control; a ring whose reading is frozen while P moves
  (saturated detector) is flagged and held;
* a ring held at a heater limit while in error is left out of the precision that decides
  when a trial stops (the feasibility diagnosis says why, at the end);
* a change of every reading of a channel by one factor (coupling loss, laser power step) is
  suspected when the readings leave the method's prediction together; the driver then goes
  back to the previous controls and re-measures there, and a confirmed factor renormalises
  every later reading (one common-mode event);
* flagged rings are left out of the precision that decides when a trial stops, so the
  healthy rings keep converging.

All settings are one :class:`HealthConfig`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from chil.chip import ChipLimits
from chil.control import health

__all__ = ["HealthConfig", "MonitorState", "Observation", "HealthMonitor"]


@dataclass(frozen=True)
class HealthConfig:
    """Settings of the health monitor.

    checks : False turns every fault check off (only NaN readings are still never used).
    weight_tolerance : error below which a ring held at a limit is fine.
    pin_iterations : iterates at a limit with error before a ring is left out of the precision.
    response_change, response_floor : a ring whose weight range stays below ``response_floor``
        although P moved by ``response_change / G_min`` does not respond.
    invalid_iterations : consecutive unusable readings (NaN/inf, dark channel) before a ring is flagged.
    dark_weight : a whole column reading below this (with targets above 10 x) is a dark laser channel.
    common_mode_threshold : smallest relative common change of a channel's readings that is suspected.
    quiet_iterations : iterates without a new suspicion after a false alarm.
    unreached_error : at the end, a trial in which at least half of the counted rings are this far
        from their targets is reported as a likely common-mode change (a message, not a flag).
    """

    checks: bool = True
    weight_tolerance: float = 0.01
    pin_iterations: int = 4
    response_change: float = 0.2
    response_floor: float = 0.02
    invalid_iterations: int = 5
    dark_weight: float = 1e-4
    common_mode_threshold: float = 0.1
    quiet_iterations: int = 8
    unreached_error: float = 0.03


@dataclass(frozen=True)
class Counts:
    """Consecutive iterates of evidence per ring (…, rows, cols)."""

    invalid: np.ndarray  # unusable readings
    dark: np.ndarray  # dark-channel readings
    frozen: np.ndarray  # identical readings while P moved
    pinned: np.ndarray  # iterates at a limit with error


@dataclass(frozen=True)
class Ranges:
    """The span of controls (mA^2) and usable weights seen per ring (…, rows, cols)."""

    p_lo: np.ndarray
    p_hi: np.ndarray
    w_lo: np.ndarray
    w_hi: np.ndarray


@dataclass(frozen=True)
class CommonMode:
    """Common-mode changes of the readings: the factors applied, the suspicion being verified."""

    scale: np.ndarray  # (…, 1, cols): the factor each channel's readings are divided by
    quiet: np.ndarray  # per trial: iterates without a new suspicion after a false alarm
    verify: np.ndarray  # per trial: the next reading re-measures at p_ref after a suspicion
    p_ref: np.ndarray
    w_ref: np.ndarray
    events: tuple = ()  # common-mode events (iterate, trial index, factor, channels)


@dataclass(frozen=True)
class LastReading:
    """The last iterate: its controls (mA^2), every ring's last usable weight, which readings were usable."""

    p: np.ndarray
    w: np.ndarray
    usable: np.ndarray


@dataclass(frozen=True)
class MonitorState:
    """Evidence per ring (…, rows, cols) and per trial (…); sticky fault codes."""

    k: int
    p0: np.ndarray
    fault: np.ndarray
    counts: Counts
    ranges: Ranges
    common: CommonMode
    last: LastReading | None = None


@dataclass(frozen=True)
class Observation:
    """What the monitor made of one iterate (:meth:`HealthMonitor.observe`).

    weights : renormalised by the common-mode factors, each unusable ring's last usable reading in its place.
    usable : readings that could be used; counted : rings healthy and not held at a limit;
    suspect : per trial, a common-mode change is suspected: the trial re-measures at its previous controls.
    """

    state: MonitorState
    weights: np.ndarray
    usable: np.ndarray
    counted: np.ndarray
    suspect: np.ndarray


class HealthMonitor:
    """Fault detection for one run (see the module docstring); pure state in, state out."""

    def __init__(self, config: HealthConfig, *, g_min_per_mA2: float, limits: ChipLimits, target):
        self.config = config
        self.g_min_per_mA2 = float(g_min_per_mA2)
        self.limits = limits
        self.target = np.asarray(target, dtype=float)

    def init(self, p0_mA2) -> MonitorState:
        p0 = np.asarray(p0_mA2, dtype=float)
        trials, zeros = p0.shape[:-2], np.zeros(p0.shape, int)
        inf = np.full(p0.shape, np.inf)
        return MonitorState(
            k=0,
            p0=p0.copy(),
            fault=zeros,
            counts=Counts(invalid=zeros, dark=zeros, frozen=zeros, pinned=zeros),
            ranges=Ranges(p_lo=inf, p_hi=-inf, w_lo=inf, w_hi=-inf),
            common=CommonMode(
                scale=np.ones(trials + (1, p0.shape[-1])),
                quiet=np.zeros(trials, int),
                verify=np.zeros(trials, bool),
                p_ref=p0.copy(),
                w_ref=np.full(p0.shape, np.nan),
            ),
        )

    # ------------------------------------------------------------------ controls
    def controls(self, s: MonitorState, p_mA2) -> np.ndarray:
        """The controls to apply instead of ``p_mA2``: held, returned or re-measured rings replaced."""
        p = np.asarray(p_mA2, dtype=float)
        if s.last is not None:
            hold = (s.fault != health.HEALTHY) | ~s.last.usable
            p = np.where(hold, s.last.p, p)
        p = np.where(s.fault == health.NO_RESPONSE, s.p0, p)  # no longer drive a dead ring
        p = np.where(s.common.verify[..., None, None], s.common.p_ref, p)
        return np.where(np.isfinite(p), p, s.p0 if s.last is None else s.last.p)  # never a NaN setpoint

    # ------------------------------------------------------------------ readings
    def observe(self, s: MonitorState, p, w, *, active, expected=None, jump=None) -> Observation:
        """Check the iterate ``w`` read at controls ``p`` (see :class:`Observation`)."""
        c = self.config
        w = np.asarray(w, dtype=float) / s.common.scale
        p = np.asarray(p, dtype=float)
        if c.checks:
            usable, dark = health.usable_readings(w, self.target, dark_weight=c.dark_weight)
            w, s = self._confirm(s, w, usable)
            suspect = self._suspect(s, p, w, usable, expected, jump, active)
        else:
            usable, dark = np.isfinite(w), np.zeros(w.shape, bool)
            suspect = np.zeros(np.shape(active), bool)
        last = self.target if s.last is None else s.last.w
        w_clean = np.where(usable, w, last)
        s = self._track(s, p, w, w_clean, usable & ~suspect[..., None, None], dark, active)
        counted = (s.fault == health.HEALTHY) & (s.counts.pinned < c.pin_iterations)
        # a suspect trial keeps its last reading before the suspected change: it is re-measured there
        tb = suspect[..., None, None]
        p_last = p.copy() if s.last is None else np.where(tb, s.last.p, p)
        w_last = w_clean if s.last is None else np.where(tb, s.last.w, w_clean)
        common = dataclasses.replace(
            s.common,
            verify=suspect,
            p_ref=np.where(tb, p_last, s.common.p_ref),
            w_ref=np.where(tb, w_last, s.common.w_ref),
        )
        s = dataclasses.replace(s, k=s.k + 1, last=LastReading(p=p_last, w=w_last, usable=usable), common=common)
        return Observation(state=s, weights=w_clean, usable=usable, counted=counted, suspect=suspect)

    def _suspect(self, s: MonitorState, p, w, usable, expected, jump, active) -> np.ndarray:
        """Trials in which every ring of some channel left its prediction by one factor."""
        if s.last is None:
            return np.zeros(np.shape(active), bool)
        if expected is None:  # no prediction from the method: only rings that did not move
            expected = np.where(np.abs(p - s.last.p) < 1e-9, s.last.w, np.nan)
        pred = np.asarray(expected, dtype=float)
        thr = self.config.common_mode_threshold
        with np.errstate(invalid="ignore"):
            small = np.abs(pred - s.last.w) < 0.2 * thr  # there the linear prediction is reliable
            eligible = (s.fault == health.HEALTHY) & usable & (pred > 0.1) & (s.counts.invalid == 0) & small
        n_min = max(2, int(np.ceil(0.5 * w.shape[-2])))
        m, _ = health.common_mode_factor(w, pred, eligible, threshold=thr, min_rows=n_min)
        hit = np.any(m != 1.0, axis=-1) & np.asarray(active, bool) & ~s.common.verify & (s.common.quiet == 0)
        return hit if jump is None else hit & ~np.asarray(jump, bool)

    def _confirm(self, s: MonitorState, w, usable):
        """Re-measurement at the controls of the last reading before the suspected change: exact factors.

        Per channel, the median ratio of the new reading to the old one at the same controls; a
        change seen on most channels is applied to the channels without evidence too. The readings
        are renormalised by the factors and the event is recorded; no change means a false alarm.
        """
        c, cm = self.config, s.common
        if not np.any(cm.verify):
            return w, dataclasses.replace(s, common=dataclasses.replace(cm, quiet=np.maximum(cm.quiet - 1, 0)))
        eligible = (
            usable
            & (s.fault == health.HEALTHY)
            & np.isfinite(cm.w_ref)
            & (cm.w_ref > 0.05)
            & cm.verify[..., None, None]
        )
        m, evidence = health.common_mode_factor(
            w,
            cm.w_ref,
            eligible,
            threshold=0.5 * c.common_mode_threshold,
            min_rows=1,
            spread=0.1 * c.common_mode_threshold,
        )
        m = np.where(cm.verify[..., None], health.coupling_factor(m, evidence), 1.0)
        hit = m != 1.0
        quiet = np.where(cm.verify & ~np.any(hit, axis=-1), c.quiet_iterations, np.maximum(cm.quiet - 1, 0))
        cm = dataclasses.replace(cm, quiet=quiet)
        if not np.any(hit):
            return w, dataclasses.replace(s, common=cm)
        events = []
        for idx in np.argwhere(np.any(hit, axis=-1)):
            trial = tuple(int(i) for i in idx)
            cols = np.nonzero(hit[trial])[0]
            events.append((s.k - 1, trial, float(np.median(m[trial][cols])), tuple(int(j) for j in cols)))
        m = m[..., None, :]
        cm = dataclasses.replace(cm, scale=cm.scale * m, events=cm.events + tuple(events))
        return w / m, dataclasses.replace(s, common=cm)

    def _track(self, s: MonitorState, p, w, w_clean, usable, dark, active) -> MonitorState:
        """Update the per-ring evidence and the sticky fault codes."""
        c, n, r = self.config, s.counts, s.ranges
        invalid = np.where(usable, 0, n.invalid + 1)
        n_dark = np.where(dark, n.dark + 1, 0)
        p_lo, p_hi = np.where(usable, np.minimum(r.p_lo, p), r.p_lo), np.where(usable, np.maximum(r.p_hi, p), r.p_hi)
        w_lo, w_hi = np.where(usable, np.minimum(r.w_lo, w), r.w_lo), np.where(usable, np.maximum(r.w_hi, w), r.w_hi)
        if s.last is None:
            frozen = n.frozen
        else:
            same = usable & (w == s.last.w)
            moved = np.abs(p - s.last.p) > 1e-9
            frozen = np.where(same & moved, n.frozen + 1, np.where(same, n.frozen, 0))
        p_max = np.broadcast_to(self.limits.p_max_mA2, p.shape)
        at_limit = (p <= 1e-9) | (p >= p_max * (1 - 1e-9))
        pinned = np.where(at_limit & (np.abs(w_clean - self.target) > c.weight_tolerance), n.pinned + 1, 0)
        fault = s.fault
        if c.checks:
            new = fault == health.HEALTHY
            dead = health.no_response(
                p_hi - p_lo,
                w_hi - w_lo,
                g_min_per_mA2=self.g_min_per_mA2,
                expected_change=c.response_change,
                floor=c.response_floor,
            )
            codes = (
                (frozen >= 2, health.CONSTANT_READING),
                (dead, health.NO_RESPONSE),
                (n_dark >= c.invalid_iterations, health.DARK_CHANNEL),
                (invalid >= c.invalid_iterations, health.BAD_READINGS),
            )
            for cond, code in codes:
                fault = np.where(new & cond, code, fault)
                new = new & ~cond
            fault = np.where(np.asarray(active, bool)[..., None, None], fault, s.fault)
        return dataclasses.replace(
            s,
            fault=fault,
            counts=Counts(invalid=invalid, dark=n_dark, frozen=frozen, pinned=pinned),
            ranges=Ranges(p_lo=p_lo, p_hi=p_hi, w_lo=w_lo, w_hi=w_hi),
        )

    # ------------------------------------------------------------------ report
    def counted(self, s: MonitorState) -> np.ndarray:
        """Rings counted in the precision: healthy and not held at a limit."""
        return (self.final_faults(s) == health.HEALTHY) & (s.counts.pinned < self.config.pin_iterations)

    def final_faults(self, s: MonitorState) -> np.ndarray:
        """The fault codes once the run has ended: a ring whose every reading of a short run was unusable (NaN/inf,
        or its laser channel dark) is flagged too, though the run ended before ``invalid_iterations`` of them."""
        n, least = s.counts, max(2, min(self.config.invalid_iterations, s.k))
        fault = np.where((s.fault == health.HEALTHY) & (n.dark >= least), health.DARK_CHANNEL, s.fault)
        return np.where((fault == health.HEALTHY) & (n.invalid >= least), health.BAD_READINGS, fault)

    def flagged(self, s: MonitorState) -> dict:
        """Ring index (…, row, col) -> reason, for every ring with a hardware fault code at the end of the run."""
        out = {}
        fault = self.final_faults(s)
        for idx in np.argwhere(fault != health.HEALTHY):
            i = tuple(int(v) for v in idx)
            r, n = s.ranges, s.counts
            out[i] = health.FAULT_REASONS[int(fault[i])].format(
                w_range=r.w_hi[i] - r.w_lo[i],
                p_range=r.p_hi[i] - r.p_lo[i],
                n=max(int(n.invalid[i]), int(n.dark[i])),
                w=s.last.w[i] if s.last is not None else np.nan,
                col=i[-1],
            )
        return out
