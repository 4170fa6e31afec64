"""The outcome of a finished run: statuses, flags, the feasibility diagnosis and the message.

:func:`run_result` turns the driver's final :class:`chil.control.driver.RunState` into a
:class:`ProgramResult`: status precedence FAULT > INFEASIBLE > the stop rule's, per trial; the
health monitor's flags; the feasibility diagnosis of every ring the monitor did not flag; the
rings that missed their targets; one message.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from chil.chip import Counters
from chil.control.feasibility import diagnose
from chil.control.messages import compose_message
from chil.control.monitor import HealthMonitor
from chil.control.result import History, ProgramResult, Status
from chil.control.stop import set_status, summary_status

if TYPE_CHECKING:
    from chil.control.driver import RunState

__all__ = ["run_result"]


def run_result(
    method,
    monitor: HealthMonitor,
    rs: RunState,
    target,
    *,
    model,
    chip,
    counters,
    calibration,
    final,
    requested_bits,
    stop,
    ruled_out: frozenset = frozenset(),
) -> ProgramResult:
    """Statuses (FAULT > INFEASIBLE > the stop rule's), flags, diagnosis and message of a finished run."""
    if not rs.history_w:
        raise ValueError("no iteration has been measured yet")
    hist = History(
        np.stack(rs.history_p),
        np.stack(rs.history_w),
        np.stack(rs.history_rmse),
        healthy=np.stack(rs.history_counted),
        usable=np.stack(rs.history_usable),
    )
    ms = rs.monitor_state
    status = set_status(rs.status, rs.status == None, Status.STOPPED)  # noqa: E711
    if final is None:  # no verification reading: the weights of the iterate the final controls came from
        last = np.all(rs.p_mA2 == hist.p_mA2[-1], axis=(-2, -1))[..., None, None]
        final = np.where(last | ~np.isfinite(rs.best_w), hist.weights[-1], rs.best_w)
    flagged = monitor.flagged(ms)
    healthy = monitor.counted(ms)
    res = ProgramResult(
        method=method.name,
        status=Status.STOPPED,
        message="",
        target=np.asarray(target),
        p_mA2=rs.p_mA2,
        weights=np.asarray(final, dtype=float),
        history=hist,
        iterations=np.asarray(rs.iterations),
        counters=counters,
        calibration=calibration or Counters(),
        trial_status=tuple(status.ravel()),
        flagged_rings=flagged,
        options={**getattr(method, "options", {}), **dataclasses.asdict(stop)},
        healthy=healthy,
        common_mode=tuple(ms.events),
        requested_bits=float(requested_bits),
    )
    infeasible: tuple = ()
    if not method.one_shot:  # a one-shot method's single reading says nothing about reachability
        report = diagnose(res, model, chip.limits, weight_tolerance=monitor.config.weight_tolerance)
        judged = [d for d in report.rings if d.index not in flagged]  # hardware-flagged rings are not judged
        infeasible = tuple(d for d in judged if d.reason.name != "NOT_CONVERGED")
        for d in judged:
            flagged[d.index] = f"{d.reason.value}; {d.detail}"
        for d in infeasible:
            healthy[d.index] = False
    status = _label(
        status,
        hardware=monitor.flagged(ms),
        infeasible=infeasible,
        ruled_out=ruled_out,
        n_rings=int(np.prod(res.target.shape[-2:])),
        missed=np.sum(np.abs(res.weights - res.target) > monitor.config.unreached_error, axis=(-2, -1)),
    )
    missed_ruled_out = _flag_ruled_out(res, flagged, healthy, ruled_out, monitor.config.unreached_error)
    missed_ruled_out &= status != Status.FAULT
    status = set_status(status, missed_ruled_out, Status.INFEASIBLE)
    _flag_missed(res, flagged, healthy, monitor.config.unreached_error)
    ts = tuple(status.ravel())
    summary = summary_status(ts)
    res = dataclasses.replace(
        res,
        status=summary,
        trial_status=ts,
        flagged_rings=flagged,
        healthy=healthy,
        infeasible=tuple(d.as_dict() for d in infeasible),
    )
    return dataclasses.replace(res, message=compose_message(res, monitor.config))


def _label(
    status, *, hardware: dict, infeasible: tuple, n_rings: int, missed, ruled_out: frozenset = frozenset()
) -> np.ndarray:
    """FAULT for a trial with hardware-flagged rings, INFEASIBLE for one with rings out of reach.

    When a trial has both, the more numerous decides: a ring that does not respond because its
    resonance left the laser looks like a dead heater, and many rings out of reach at once point
    to one cause of the chip (its temperature), not to many broken heaters; so does a failing trial
    (flagged rings, or none left to count) in which half of the rings or more missed their targets
    at the end (``missed``: count per trial; the message then names a common-mode cause).
    A flagged ring that the channel plan ruled out (``ruled_out``) counts as out of reach.
    """
    n_hw, n_inf = np.zeros(status.shape, int), np.zeros(status.shape, int)
    for ring in hardware:
        (n_inf if tuple(ring[-2:]) in ruled_out else n_hw)[ring[:-2]] += 1
    for d in infeasible:
        n_inf[d.index[:-2]] += 1
    failing = (n_hw + n_inf > 0) | (status == Status.FAULT)  # flagged rings, or no ring left to count
    chip_wide = failing & (np.asarray(missed) >= max(2, n_rings / 2))
    status = set_status(status, (n_inf > 0) | chip_wide, Status.INFEASIBLE)
    return set_status(status, (n_hw > 0) & (n_hw >= n_inf) & ~chip_wide, Status.FAULT)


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
