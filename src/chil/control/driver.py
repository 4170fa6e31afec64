"""The one programming loop: every method, on the twin and on the bench alike.

``drive(chip, method, target, ...)`` runs a programming method (:mod:`chil.control.method`)
on a chip through the :class:`chil.chip.Chip` interface and owns everything around the
method's rule:

* the loop: ask, apply the controls (within the chip's limits), read, tell;
* the health monitor (:mod:`chil.control.monitor`) on every iterate;
* the stop rule and the status precedence (:mod:`chil.control.stop`), per trial;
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
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from chil.chip import Chip, Counters
from chil.control import health
from chil.control.messages import compose_message
from chil.control.method import Method, StartHint, select_trials
from chil.control.model.one_ring import OneRingModel
from chil.control.monitor import HealthConfig, HealthMonitor
from chil.control.outcome import run_result
from chil.control.result import ProgramResult, Status
from chil.control.stop import StopRule, set_status, stop_status
from chil.control.weights import read_weights

__all__ = ["drive", "RunState", "safe_on_error"]


class safe_on_error:
    """Context manager: on any exception or Ctrl-C, put the chip in its safe state, then re-raise."""

    def __init__(self, chip: Chip):
        self.chip = chip

    def __enter__(self):
        return self.chip

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.chip.safe_state()
        return False


@dataclass(frozen=True)
class RunState:
    """The driver's state after ``k`` iterates; this is what a callback sees.

    p_mA2 : the controls each trial holds now (its final controls once it stopped).
    status : per trial, the Status that ended it (None while it runs).
    """

    k: int
    p_mA2: np.ndarray
    active: np.ndarray
    status: np.ndarray
    iterations: np.ndarray
    best_rmse: np.ndarray
    since_best: np.ndarray
    best_p: np.ndarray
    best_w: np.ndarray
    time_prev_s: float = 0.0
    cycle_s: float = 0.0  # lab time between the last two iterates (probes included)
    n_average: int | None = None  # readings averaged at the last iterate (the verification reading uses it too)
    history_p: tuple = ()
    history_w: tuple = ()
    history_rmse: tuple = ()
    history_counted: tuple = ()
    history_usable: tuple = ()
    method_state: Any = None
    monitor_state: Any = None

    def stopped(self, status: Status) -> RunState:
        """Every running trial ended with ``status``."""
        return dataclasses.replace(
            self, status=set_status(self.status, self.active, status), active=np.zeros_like(self.active)
        )


def _start(p0, trials) -> RunState:
    return RunState(
        k=0,
        p_mA2=p0,
        active=np.ones(trials, bool),
        status=np.full(trials, None, dtype=object),
        iterations=np.zeros(trials, int),
        best_rmse=np.full(trials, np.inf),
        since_best=np.zeros(trials, int),
        best_p=p0,
        best_w=np.full(p0.shape, np.nan),
    )


#: Defaults of :func:`drive` (frozen: shared safely).
DEFAULT_STOP = StopRule()
DEFAULT_HEALTH = HealthConfig()


def drive(
    chip: Chip,
    method: Method,
    target,
    *,
    model: OneRingModel,
    p0_mA2=None,
    stop: StopRule = DEFAULT_STOP,
    health_config: HealthConfig | None = DEFAULT_HEALTH,
    callback: Callable[[RunState], Any] | None = None,
    n_average: int | None = None,
    w0=None,
    hint: StartHint | None = None,
    verify: bool = True,
    calibration: Counters | None = None,
    requested_bits: float = 9.0,
    ruled_out: frozenset = frozenset(),
) -> ProgramResult:
    """Run ``method`` on ``chip`` towards ``target`` (already checked, control shape) from ``p0_mA2``.

    ``ruled_out``: (row, col) of rings a channel plan found out of reach before the run. They are left out
    of the stop rule (the rest of the bank does not wait for them); a trial in which one misses its
    target, or whose hardware-flagged rings are all among them, ends INFEASIBLE, not FAULT (they were
    expected not to respond).

    ``n_average``: readings averaged per measurement; None lets the method choose (chil-fast averages
    more near its noise floor), a number overrides the method.
    ``w0``: weights already measured at ``p0_mA2`` (e.g. a monitoring reading), used as the first
    iterate instead of a new reading. ``verify=False`` skips the verification reading (the final
    controls are still applied; the result reports the iterate they came from).
    """
    target = np.broadcast_to(np.asarray(target, dtype=float), chip.control_shape)
    p0 = chip.controls() if p0_mA2 is None else np.asarray(p0_mA2, dtype=float)
    if not np.all(np.isfinite(p0)):
        raise ValueError("initial controls p0_mA2 contain NaN or inf; give finite P = I^2 in mA^2")
    p0 = chip.limits.clip(np.broadcast_to(p0, chip.control_shape))
    monitor = HealthMonitor(
        health_config or HealthConfig(checks=False),
        g_min_per_mA2=model.g_min_per_mA2,
        limits=chip.limits,
        target=target,
    )
    rs = dataclasses.replace(
        _start(p0, chip.batch_shape), method_state=method.init(p0, hint=hint), monitor_state=monitor.init(p0)
    )
    start = chip.counters.snapshot()
    timeout, final = None, None
    with safe_on_error(chip):
        progress = [rs]  # the latest state, kept if an instrument times out
        try:
            excluded = _ring_mask(ruled_out, target.shape[-2:])
            rs = _loop(chip, method, monitor, progress, target, stop, callback, n_average, w0, start, excluded)
            _apply(chip, rs.p_mA2)
            budget = stop.max_lab_time_s
            room = budget is None or chip.counters.since(start).lab_time_s + rs.cycle_s <= budget
            if verify and not method.one_shot and room:  # no room in the budget: report the last iterate
                final = read_weights(chip, n_average=rs.n_average) / rs.monitor_state.scale
        except TimeoutError as e:
            rs = progress[0]
            if not rs.history_w:
                raise
            timeout, rs = e, rs.stopped(Status.FAULT)
            chip.safe_state()
    res = run_result(
        method,
        monitor,
        rs,
        target,
        model=model,
        chip=chip,
        counters=chip.counters.since(start),
        calibration=calibration,
        final=final,
        requested_bits=requested_bits,
        stop=stop,
        ruled_out=ruled_out,
    )
    if timeout is not None:  # an instrument failure ends every trial FAULT, whatever else was diagnosed
        res = dataclasses.replace(res, status=Status.FAULT, trial_status=tuple(Status.FAULT for _ in res.trial_status))
        res = dataclasses.replace(
            res,
            message=f"{compose_message(res, monitor.config)}; instrument timeout after iteration "
            f"{len(res.history) - 1}: {timeout}; heaters set to their safe state",
        )
    return res


def _apply(chip: Chip, p) -> None:
    if not np.array_equal(chip.controls(), p):
        chip.set_controls(p)


def _ring_mask(rings, shape) -> np.ndarray:
    mask = np.zeros(shape, bool)
    for ring in rings:
        mask[tuple(ring[-2:])] = True
    return mask


def _loop(chip, method, monitor, progress: list, target, stop, callback, n_average, w0, start, excluded) -> RunState:
    """Ask, apply, read, tell until every trial stopped; ``progress[0]`` always holds the latest state."""
    rs = progress[0]
    pending_w0 = None if w0 is None else np.broadcast_to(np.asarray(w0, dtype=float), chip.control_shape)
    while np.any(rs.active):
        ask = method.ask(rs.method_state)
        act = rs.active[..., None, None]
        p = np.where(act, ask.p_mA2, rs.p_mA2)
        if not ask.probe:
            p = np.where(act, monitor.controls(rs.monitor_state, p), rs.p_mA2)
        if not ask.probe and _out_of_time(rs, ask, n_average, stop, chip.counters.since(start).lab_time_s):
            rs = rs.stopped(Status.TIME_LIMIT)
            break
        if pending_w0 is not None and not ask.probe:
            w, p, pending_w0 = pending_w0, rs.p_mA2, None
        else:
            _apply(chip, p)
            n_avg = n_average if n_average is not None else ask.n_average  # the caller's choice wins
            w = read_weights(chip, columns=ask.columns, n_average=n_avg)
        if ask.probe:
            rs = dataclasses.replace(
                rs, method_state=select_trials(rs.active, method.tell(rs.method_state, p, w), rs.method_state)
            )
            continue
        rs = _iterate(method, monitor, rs, p, w, ask, target, stop, chip.counters.since(start).lab_time_s, excluded)
        rs = dataclasses.replace(rs, n_average=n_average if n_average is not None else ask.n_average)
        progress[0] = rs
        if callback is not None and callback(rs):
            rs = rs.stopped(Status.STOPPED)  # every trial holds the controls of its last iterate
    return rs


def _out_of_time(rs: RunState, ask, n_average, stop: StopRule, elapsed_s: float) -> bool:
    """Would the next iterate and the verification reading exceed the lab-time budget?

    The last cycle's lab time, scaled up where the method now asks for more averaging, estimates
    the next one (the stop rule's own check assumes the cost does not change).
    """
    if stop.max_lab_time_s is None or not rs.history_w:
        return False
    n_next = n_average if n_average is not None else ask.n_average
    scale = max(1.0, (n_next or 1) / (rs.n_average or 1))
    return elapsed_s + 2.0 * rs.cycle_s * scale > stop.max_lab_time_s


def _iterate(method, monitor, rs: RunState, p, w, ask, target, stop: StopRule, lab_time_s: float, excluded) -> RunState:
    """One iterate: health check, history, stop rule, tell. ``excluded``: (rows, cols) rings the channel plan
    ruled out, left out of the stop rule (they cannot reach the target range; they are judged at the end)."""
    ms, w_clean, usable, counted, suspect = monitor.observe(
        rs.monitor_state, p, w, active=rs.active, expected=ask.expected, jump=ask.jump
    )
    if ask.held is not None:  # rings the method cannot steer now do not decide when the trial stops
        counted = counted & ~np.asarray(ask.held, bool)
    counted = counted & ~excluded
    r = health.masked_rmse(w_clean, target, counted)
    status = stop_status(
        stop,
        rmse=r,
        best_rmse=rs.best_rmse,
        since_best=rs.since_best,
        k=rs.k,
        lab_time_s=lab_time_s,
        time_per_iteration_s=lab_time_s - rs.time_prev_s,
    )
    if method.one_shot:
        status = set_status(status, True, Status.ONE_SHOT)
    status = set_status(status, suspect & (status == Status.NO_PROGRESS), None)  # verify the suspicion first
    status = set_status(status, (status == None) & (rs.k >= stop.max_iterations), Status.MAX_ITERATIONS)  # noqa: E711
    jump = np.zeros(rs.active.shape, bool) if ask.jump is None else np.asarray(ask.jump, bool)
    with np.errstate(invalid="ignore"):
        improved = (r < rs.best_rmse * (1.0 - stop.min_improvement)) | jump
    told = method.tell(rs.method_state, p, np.where(usable, w_clean, np.nan))
    stopping = rs.active & (status != None)  # noqa: E711
    tb = improved[..., None, None]
    best_p, best_w = np.where(tb, p, rs.best_p), np.where(tb, w_clean, rs.best_w)
    reached = (status == Status.TARGET_REACHED)[..., None, None]
    settle_p = np.where(reached, p, best_p)  # a trial that misses its target settles on its best iterate
    settle_p = np.where(ms.fault == health.NO_RESPONSE, ms.p0, settle_p)  # a dead ring goes back to its start
    hold = ~rs.active[..., None, None]
    return dataclasses.replace(
        rs,
        k=rs.k + 1,
        active=rs.active & ~stopping,
        status=np.where(stopping, status, rs.status).astype(object),
        iterations=np.where(rs.active, rs.k, rs.iterations),
        p_mA2=np.where(hold, rs.p_mA2, np.where(stopping[..., None, None], settle_p, p)),
        best_rmse=np.where(rs.active & improved, r, rs.best_rmse),
        since_best=np.where(suspect | rs.monitor_state.verify, rs.since_best, np.where(improved, 0, rs.since_best + 1)),
        best_p=np.where(hold, rs.best_p, best_p),
        best_w=np.where(hold, rs.best_w, np.where(reached, w_clean, best_w)),
        time_prev_s=lab_time_s,
        cycle_s=lab_time_s - rs.time_prev_s,
        method_state=select_trials(rs.active & ~suspect, told, rs.method_state),
        monitor_state=ms,
        history_p=rs.history_p + (p.copy(),),
        history_w=rs.history_w + (w_clean.copy(),),
        history_rmse=rs.history_rmse + (r,),
        history_counted=rs.history_counted + (counted,),
        history_usable=rs.history_usable + (usable,),
    )
