"""The one programming loop: every method, on the twin and on the bench alike.

``drive(chip, method, problem, ...)`` runs a programming method (:mod:`chil.control.method`) on a
chip through the :class:`chil.chip.Chip` interface and owns everything around the method's rule:

* the loop: ask, apply the controls (within the chip's limits), read, tell;
* the health monitor (:mod:`chil.control.monitor`) on every iterate;
* the stop rule (:mod:`chil.control.stop`, where every stop reason and outcome is decided), per trial;
  a stop at the target is confirmed by the verification reading, and a trial that falls below its
  target there goes on while it has iterations left;
* a trial that stops without reaching its target settles on its best measured controls;
* the callback (``callback(run_state)`` returning True stops every trial, status STOPPED);
* the safe state on any exception or Ctrl-C; an instrument timeout after the first iterate
  ends the run with status FAULT and everything measured so far;
* the verification reading at the final controls (the stop rule must not bias the reported
  weights), the history, and (:mod:`chil.control.outcome`) the feasibility diagnosis and the
  :class:`ProgramResult`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from chil.chip import Chip, Counters
from chil.control import health, stop
from chil.control.method import Method, Problem, StartHint, select_trials
from chil.control.monitor import HealthConfig, HealthMonitor, Observation
from chil.control.outcome import run_result
from chil.control.result import ProgramResult, StopReason
from chil.control.state import Best, Clock, RunState, start_state
from chil.control.stop import IterateFacts, StopRule
from chil.control.weights import read_weights
from chil.metrics import bits_from_rmse

__all__ = ["drive", "RunState", "safe_on_error"]


class safe_on_error:
    """Context manager: on any exception or Ctrl-C, put the chip in its safe state, then re-raise.

    The exception that ended the run is the one raised; where the safe state fails too (a dead link), that
    failure is added to it as a note, so neither is lost and the user is told to check the hardware."""

    def __init__(self, chip: Chip):
        self.chip = chip

    def __enter__(self):
        return self.chip

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            try:
                self.chip.safe_state()
            except Exception as e:  # noqa: BLE001 -- reported on the exception that ended the run
                if exc is None:
                    raise
                exc.add_note(
                    f"the safe state failed too ({type(e).__name__}: {e}): check the heaters and lasers by hand"
                )
        return False


#: Defaults of :func:`drive` (frozen: shared safely).
DEFAULT_STOP = StopRule()
DEFAULT_HEALTH = HealthConfig()


def drive(
    chip: Chip,
    method: Method,
    problem: Problem,
    *,
    p0_mA2=None,
    stop_rule: StopRule = DEFAULT_STOP,
    health_config: HealthConfig | None = DEFAULT_HEALTH,
    callback: Callable[[RunState], Any] | None = None,
    n_average: int | None = None,
    w0=None,
    hint: StartHint | None = None,
    verify: bool = True,
    calibration: Counters | None = None,
    requested_bits: float = 9.0,
    ruled_out: frozenset = frozenset(),
    hold=None,
    responsive: frozenset = frozenset(),
) -> ProgramResult:
    """Run ``method`` on ``chip`` for ``problem`` (its target already checked, control shape) from ``p0_mA2``.

    ``ruled_out``: (row, col) of rings a channel plan found out of reach before the run. They are left out
    of the stop rule (the rest of the bank does not wait for them); a trial in which one misses its
    target, or whose hardware-flagged rings are all among them, ends INFEASIBLE, not FAULT (they were
    expected not to respond).

    ``n_average``: readings averaged per measurement; None lets the method choose (chil-fast averages
    more near its noise floor), a number overrides the method.
    ``w0``: weights already measured at ``p0_mA2`` (e.g. a monitoring reading), used as the first
    iterate instead of a new reading. ``verify=False`` skips the verification reading (the final
    controls are still applied; the result reports the iterate they came from).
    ``hold``: (rows, cols) rings kept at their ``p0_mA2`` whatever the method asks (a channel plan's rings left
    parked for the heater budget); None: none. ``responsive``: (row, col) of rings whose heater was seen to move
    a dip before the run (a bring-up's identification): their "no response" is a ring off its laser, not hardware.
    """
    target = np.broadcast_to(np.asarray(problem.target, dtype=float), chip.control_shape)
    problem = dataclasses.replace(problem, target=target)
    p0 = chip.controls() if p0_mA2 is None else np.asarray(p0_mA2, dtype=float)
    if not np.all(np.isfinite(p0)):
        raise ValueError("initial controls p0_mA2 contain NaN or inf; give finite P = I^2 in mA^2")
    p0 = chip.limits.clip(np.broadcast_to(p0, chip.control_shape))
    monitor = HealthMonitor(
        health_config or HealthConfig(checks=False),
        g_min_per_mA2=problem.model.g_min_per_mA2,
        limits=chip.limits,
        target=target,
    )
    rs = start_state(
        p0,
        chip.batch_shape,
        method_state=method.init(problem, p0, hint=hint),
        monitor_state=monitor.init(p0),
    )
    excluded = _ring_mask(ruled_out, target.shape[-2:])
    loop = _Loop(chip, method, problem, monitor, stop_rule, n_average, excluded, requested_bits)
    if hold is not None and np.any(hold):
        loop.hold, loop.p0 = np.broadcast_to(np.asarray(hold, bool), p0.shape), p0
    timeout, final, resumed = None, None, None
    with safe_on_error(chip):
        try:
            while True:
                for latest in loop.iterates(rs, w0, callback):
                    rs = latest  # the last state is at hand if an instrument times out
                w0 = None
                _apply(chip, rs.p_mA2)
                room = stop.fits(stop_rule, elapsed_s=loop.elapsed_s(), cost_s=rs.clock.cycle_s)
                if not (verify and not method.one_shot and room):  # no room in the budget: report the last iterate
                    final = None  # (a verification before a resumed trial moved on no longer holds for it)
                    break
                verified = read_weights(chip, n_average=rs.clock.n_average) / rs.monitor_state.common.scale
                final = verified if resumed is None else np.where(resumed[..., None, None], verified, final)
                resumed = loop.unconfirmed(rs, final)
                if not np.any(resumed):
                    break
                rs = rs.with_reason(stop.resume(rs.reason, resumed))  # not confirmed: those trials go on
        except TimeoutError as e:
            if not rs.trace:
                raise
            timeout = e
            chip.safe_state()
    return run_result(
        method,
        monitor,
        rs,
        problem,
        chip=chip,
        counters=chip.counters.since(loop.start),
        calibration=calibration,
        final=final,
        requested_bits=requested_bits,
        stop_rule=stop_rule,
        ruled_out=ruled_out,
        timeout=timeout,
        responsive=responsive,
    )


def _apply(chip: Chip, p) -> None:
    if not np.array_equal(chip.controls(), p):
        chip.set_controls(p)


def _ring_mask(rings, shape) -> np.ndarray:
    mask = np.zeros(shape, bool)
    for ring in rings:
        mask[tuple(ring[-2:])] = True
    return mask


class _Loop:
    """One run's loop: ask, apply, read, tell, until every trial stopped (see :func:`drive`)."""

    def __init__(self, chip, method, problem, monitor, stop_rule, n_average, excluded, requested_bits):
        self.chip, self.method, self.problem, self.monitor = chip, method, problem, monitor
        self.stop_rule, self.n_average, self.excluded = stop_rule, n_average, excluded
        self.requested_bits = requested_bits
        self.start = chip.counters.snapshot()
        self.hold: np.ndarray | None = None  # rings kept at their start controls (drive's ``hold``)
        self.p0: np.ndarray = np.zeros(0)

    def unconfirmed(self, rs: RunState, verified) -> np.ndarray:
        """Trials that stopped at the target but whose verification reading (over the rings the stop rule
        counted) fell below it, and that still have iterations and lab time left."""
        counted = rs.trace.counted[-1]
        bits = bits_from_rmse(health.masked_rmse(verified, self.problem.target, counted))
        room = stop.fits(self.stop_rule, elapsed_s=self.elapsed_s(), cost_s=2.0 * rs.clock.cycle_s)
        return stop.unconfirmed(self.stop_rule, rs.reason, verified_bits=bits, next_k=rs.k, room=room)

    def elapsed_s(self) -> float:
        """Lab time of the run so far (s)."""
        return self.chip.counters.since(self.start).lab_time_s

    def _averaging(self, ask) -> int | None:
        return self.n_average if self.n_average is not None else ask.n_average  # the caller's choice wins

    def iterates(self, rs: RunState, w0, callback) -> Iterator[RunState]:
        """The state after every iterate, until every trial stopped (the last one is the run's end)."""
        chip, method = self.chip, self.method
        pending_w0 = None if w0 is None else np.broadcast_to(np.asarray(w0, dtype=float), chip.control_shape)
        while np.any(rs.active):
            ask = method.ask(self.problem, rs.method_state)
            act = rs.active[..., None, None]
            p = np.where(act, ask.p_mA2, rs.p_mA2)
            if self.hold is not None:
                p = np.where(self.hold, self.p0, p)
            if not ask.probe:  # the monitor's holds stay where they are; the other rings make room in the budget
                held = np.where(act, self.monitor.controls(rs.monitor_state, p), rs.p_mA2)
                fixed = held != p if self.hold is None else (held != p) | self.hold
                p = chip.limits.clip(held, fixed=fixed)
            if pending_w0 is not None and not ask.probe:
                w, p, pending_w0 = pending_w0, rs.p_mA2, None
            else:
                _apply(chip, p)
                w = read_weights(chip, columns=ask.columns, n_average=self._averaging(ask))
            if ask.probe:
                told = method.tell(self.problem, rs.method_state, p, w)
                rs = dataclasses.replace(rs, method_state=select_trials(rs.active, told, rs.method_state))
                continue
            rs = self._iterate(rs, p, w, ask)
            if callback is not None and callback(rs):
                rs = rs.with_reason(stop.stopped(rs.reason))  # every trial holds the controls of its last iterate
            yield rs

    def _iterate(self, rs: RunState, p, w, ask) -> RunState:
        """One iterate: health check, history, stop rule, tell."""
        obs: Observation = self.monitor.observe(
            rs.monitor_state, p, w, active=rs.active, expected=ask.expected, jump=ask.jump
        )
        counted = obs.counted
        if ask.held is not None:  # rings the method cannot steer now do not decide when the trial stops
            counted = counted & ~np.asarray(ask.held, bool)
        counted = counted & ~self.excluded  # rings the plan ruled out are judged at the end
        r = health.masked_rmse(obs.weights, self.problem.target, counted)
        told = self.method.tell(self.problem, rs.method_state, p, np.where(obs.usable, obs.weights, np.nan))
        elapsed = self.elapsed_s()
        clock = Clock(prev_s=elapsed, cycle_s=elapsed - rs.clock.prev_s, n_average=self._averaging(ask))
        reason = stop.decide(self.stop_rule, rs.reason, self._facts(rs, r, obs.suspect, clock, told))
        jump = np.zeros(rs.active.shape, bool) if ask.jump is None else np.asarray(ask.jump, bool)
        improved = self.stop_rule.improved(r, rs.best.rmse) | jump
        stopping = rs.active & (reason != rs.reason)
        best, settle = self._best(rs, p, obs, r, improved, reason)
        hold = ~rs.active[..., None, None]
        return dataclasses.replace(
            rs,
            k=rs.k + 1,
            reason=reason,
            iterations=np.where(rs.active, rs.k, rs.iterations),
            p_mA2=np.where(hold, rs.p_mA2, np.where(stopping[..., None, None], settle, p)),
            best=best,
            clock=clock,
            method_state=select_trials(rs.active & ~obs.suspect, told, rs.method_state),
            monitor_state=obs.state,
            trace=rs.trace.add(p, obs.weights, r, counted, obs.usable),
        )

    def _facts(self, rs: RunState, r, suspect, clock: Clock, told) -> IterateFacts:
        """The stop rule's facts: the next iterate costs the last cycle, scaled where the method averages more."""
        scale = 1.0
        if self.stop_rule.max_lab_time_s is not None:  # only a budget needs the next iterate's averaging
            n_next = self._averaging(self.method.ask(self.problem, told))
            scale = max(1.0, (n_next or 1) / (clock.n_average or 1))
        return IterateFacts(
            rmse=r,
            best_rmse=rs.best.rmse,
            since_best=rs.best.since,
            k=rs.k,
            suspect=suspect,
            one_shot=self.method.one_shot,
            elapsed_s=clock.prev_s,
            next_cost_s=2.0 * clock.cycle_s * scale,
            requested_bits=self.requested_bits,
        )

    def _best(self, rs: RunState, p, obs: Observation, r, improved, reason) -> tuple[Best, np.ndarray]:
        """Every trial's best iterate after this one, and the controls a trial that stops now settles on:
        its last iterate if it reached its target, else its best, a dead ring back at its start."""
        b, tb = rs.best, improved[..., None, None]
        best_p, best_w = np.where(tb, p, b.p_mA2), np.where(tb, obs.weights, b.w)
        reached = (reason == StopReason.TARGET_REACHED)[..., None, None]
        settle = np.where(reached, p, best_p)
        dead = obs.state.fault == health.NO_RESPONSE
        settle = self.chip.limits.clip(np.where(dead, obs.state.p0, settle), fixed=dead)
        hold = ~rs.active[..., None, None]
        frozen = obs.suspect | rs.monitor_state.common.verify  # a re-measurement neither counts nor resets patience
        return (
            Best(
                rmse=np.where(rs.active & improved, r, b.rmse),
                since=np.where(frozen, b.since, np.where(improved, 0, b.since + 1)),
                p_mA2=np.where(hold, b.p_mA2, best_p),
                w=np.where(hold, b.w, np.where(reached, obs.weights, best_w)),
            ),
            settle,
        )
