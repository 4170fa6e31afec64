"""The outcome of a finished run: statuses, flags, the feasibility diagnosis and the message.

:func:`run_result` turns the driver's final :class:`chil.control.state.RunState` into a
:class:`ProgramResult`: statuses from :func:`chil.control.stop.final` (FAULT > INFEASIBLE > the stop rule's); the
health monitor's flags; the feasibility diagnosis of every ring the monitor did not flag; the
rings that missed their targets; one message.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from chil.chip import Counters
from chil.control import health, stop
from chil.control.feasibility import diagnose
from chil.control.messages import compose_message
from chil.control.monitor import HealthMonitor
from chil.control.result import Outcome, ProgramResult, StopReason
from chil.control.state import RunState

__all__ = ["run_result"]


def run_result(
    method,
    monitor: HealthMonitor,
    rs: RunState,
    problem,
    *,
    chip,
    counters,
    calibration,
    final,
    requested_bits,
    stop_rule,
    ruled_out: frozenset = frozenset(),
    timeout: Exception | None = None,
    responsive: frozenset = frozenset(),
) -> ProgramResult:
    """Outcome and stop reason (decided by :func:`chil.control.stop.final`), flags, diagnosis and message of a
    finished run.

    ``responsive``: (row, col) of rings whose heater was seen to move a dip before the run (the bring-up's
    identification); a "no response" of one of them is not hardware evidence but a ring off its laser -- it counts
    as out of reach (INFEASIBLE, not FAULT) and its flag says so."""
    if not rs.trace:
        raise ValueError("no iteration has been measured yet")
    hist = rs.trace.history()
    ms = rs.monitor_state
    if final is None:  # no verification reading: the weights of the iterate the final controls came from
        last = np.all(rs.p_mA2 == hist.p_mA2[-1], axis=(-2, -1))[..., None, None]
        final = np.where(last | ~np.isfinite(rs.best.w), hist.weights[-1], rs.best.w)
    flagged = monitor.flagged(ms)
    wrong_dip = {r for r in flagged if ms.fault[r] == health.NO_RESPONSE and tuple(r[-2:]) in responsive}
    for r in wrong_dip:
        flagged[r] += (
            "; but its heater moved a dip in the bring-up's identification: the ring is off its laser (a bring-up "
            "finding, not a broken heater)"
        )
    healthy = monitor.counted(ms)
    res = ProgramResult(
        method=method.name,
        outcome=Outcome.NOT_REACHED,
        stop_reason=StopReason.STOPPED,
        message="",
        target=np.asarray(problem.target),
        p_mA2=rs.p_mA2,
        weights=np.asarray(final, dtype=float),
        history=hist,
        iterations=np.asarray(rs.iterations),
        counters=counters,
        calibration=calibration or Counters(),
        flagged_rings=flagged,
        options={**method.options, **dataclasses.asdict(stop_rule)},
        healthy=healthy,
        common_mode=tuple(ms.common.events),
        requested_bits=float(requested_bits),
    )
    infeasible: tuple = ()
    if not method.one_shot:  # a one-shot method's single reading says nothing about reachability
        report = diagnose(res, problem.model, chip.limits, weight_tolerance=monitor.config.weight_tolerance)
        judged = [d for d in report.rings if d.index not in flagged]  # hardware-flagged rings are not judged
        infeasible = tuple(d for d in judged if d.reason.name != "NOT_CONVERGED")
        for d in judged:
            flagged[d.index] = f"{d.reason.value}; {d.detail}"
        for d in infeasible:
            healthy[d.index] = False
    hardware = {r: v for r, v in monitor.flagged(ms).items() if r not in wrong_dip}
    facts = _end_facts(
        res, rs, monitor, hardware=hardware, infeasible=infeasible, ruled_out=ruled_out, off_laser=wrong_dip
    )
    missed_ruled_out = _flag_ruled_out(res, flagged, healthy, ruled_out, monitor.config.unreached_error)
    facts = dataclasses.replace(facts, ruled_out_missed=missed_ruled_out, instrument_error=timeout is not None)
    reason, outcome = stop.final(rs.reason, facts)
    _flag_missed(res, flagged, healthy, monitor.config.unreached_error)
    tr, to = tuple(reason.ravel()), tuple(outcome.ravel())
    summary_reason, summary_outcome = stop.summary(tr, to)
    res = dataclasses.replace(
        res,
        stop_reason=summary_reason,
        outcome=summary_outcome,
        trial_stop_reason=tr,
        trial_outcome=to,
        flagged_rings=flagged,
        healthy=healthy,
        infeasible=tuple(d.as_dict() for d in infeasible),
    )
    message = compose_message(res, monitor.config)
    if timeout is not None:
        message += f"; instrument timeout after iteration {len(hist) - 1}: {timeout}; heaters set to their safe state"
    return dataclasses.replace(res, message=message)


def _end_facts(
    res: ProgramResult, rs: RunState, monitor, *, hardware: dict, infeasible: tuple, ruled_out, off_laser=frozenset()
):
    """Per trial: rings with hardware evidence, rings out of reach (a flagged ring the channel plan ruled out
    counts as out of reach: it was expected not to respond; so does ``off_laser``, a ring that did not respond
    although its heater moved a dip before the run), whether a failing trial (flagged rings, or none left to
    count) has half of its rings or more off target (a common-mode cause), and whether no reading was usable at
    the last iterate (:class:`chil.control.stop.EndFacts`)."""
    reason = rs.reason
    n_hw, n_inf = np.zeros(reason.shape, int), np.zeros(reason.shape, int)
    for ring in hardware:
        (n_inf if tuple(ring[-2:]) in ruled_out else n_hw)[ring[:-2]] += 1
    for ring in off_laser:
        n_inf[ring[:-2]] += 1
    for d in infeasible:
        n_inf[d.index[:-2]] += 1
    n_rings = int(np.prod(res.target.shape[-2:]))
    missed = np.sum(np.abs(res.weights - res.target) > monitor.config.unreached_error, axis=(-2, -1))
    failing = (n_hw + n_inf > 0) | (reason == StopReason.NO_READINGS)
    return stop.EndFacts(
        bits=np.asarray(res.bits_per_trial()),
        requested_bits=res.requested_bits,
        n_hardware=n_hw,
        n_out_of_reach=n_inf,
        chip_wide=failing & (np.asarray(missed) >= max(2, n_rings / 2)),
        ruled_out_missed=np.zeros(reason.shape, bool),
        no_light=~np.any(rs.trace.usable[-1], axis=(-2, -1)),
    )


def _flag_ruled_out(res: ProgramResult, flagged: dict, healthy, ruled_out: frozenset, error: float) -> np.ndarray:
    """Name the rings the channel plan ruled out that missed their targets by more than ``error`` and leave
    them out of the healthy rings (the precision over the others is ``bits_healthy``); returns (trials,)
    True where one did."""
    miss = np.abs(res.weights - res.target) > error
    hit = np.zeros(miss.shape[:-2], bool)
    for ring in ruled_out:
        hit = hit | miss[(..., *ring)]
        for idx in np.argwhere(miss[(..., *ring)]):
            full = (*(int(i) for i in np.atleast_1d(idx)[: miss.ndim - 2]), *ring)
            flagged.setdefault(
                full,
                f"ruled out by the channel plan before the run; missed its target by "
                f"{abs(res.weights[full] - res.target[full]):.3g}",
            )
            healthy[full] = False
    return hit


def _flag_missed(res: ProgramResult, flagged: dict, healthy, error: float) -> None:
    """Name the counted rings still more than ``error`` from their targets at the end (not converged;
    the trial keeps its status) and leave them out of the healthy rings."""
    missed = healthy & (np.abs(res.weights - res.target) > error)
    for idx in np.argwhere(missed):
        ring = tuple(int(i) for i in idx)
        flagged.setdefault(
            ring,
            f"missed its target: |error| = {abs(res.weights[ring] - res.target[ring]):.3g} when "
            f"the run stopped (> {error:g})",
        )
        healthy[ring] = False
