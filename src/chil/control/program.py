"""``program(chip, target, model)``: the Python API of chil's programming, every method by name.

    from chil.control import program
    from chil.control.model.build import build_model
    from chil.control.bringup.initialise import initialise
    model = build_model(chip)                    # one ring (Supplementary 4)
    init = initialise(chip, model)               # every ring on its laser (Supplementary 5)
    result = program(chip, target, model, p0_mA2=init.p_mA2)     # the default method
    result = program(chip, target, model, p0_mA2=init.p_mA2, method="chil")   # the paper's rule

The method comes from :mod:`chil.control.registry`; the loop, the health monitor, the stop
rule, the safe state and the result come from :func:`chil.control.driver.drive`.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np

from chil.chip import Chip, Counters
from chil.control.driver import drive, safe_on_error
from chil.control.method import Problem, StartHint
from chil.control.model.one_ring import OneRingModel
from chil.control.monitor import HealthConfig
from chil.control.registry import DEFAULT_METHOD, get_method
from chil.control.result import ProgramResult
from chil.control.state import RunState
from chil.control.stop import StopRule

__all__ = ["program", "plan_report", "checked_target", "safe_on_error", "DEFAULT_METHOD"]


def checked_target(target, *, shape, clip: bool = False, reachable=None) -> np.ndarray:
    """Target weights validated against the chip's (…, rows, cols) shape and the reachable range.

    ``reachable``: (low, high) weights the chip can reach (e.g. ``lineshape.reachable_range(model)``);
    None: [0, 1]. Out-of-range targets raise a ValueError, or are clipped with a warning (``clip``).
    """
    target = np.asarray(target, dtype=float)
    rows, cols = shape[-2:]
    if target.ndim < 2 or target.shape[-2:] != (rows, cols):
        raise ValueError(f"target has shape {target.shape}; this chip is {rows} x {cols} (rows x cols)")
    if not np.all(np.isfinite(target)):
        bad = [tuple(int(v) for v in i) for i in np.argwhere(~np.isfinite(target))[:4]]
        raise ValueError(f"target contains NaN or inf at {bad}; give finite weights in [0, 1]")
    low, high = (0.0, 1.0) if reachable is None else (max(0.0, float(reachable[0])), min(1.0, float(reachable[1])))
    outside = (target < low) | (target > high)
    if np.any(outside):
        where = tuple(int(v) for v in np.argwhere(outside)[0])
        what = "normalised transmissions" if reachable is None else "the weights this chip reaches"
        text = (
            f"target weights must lie in [{low:.4g}, {high:.4g}] ({what}); got range "
            f"[{target.min():.4g}, {target.max():.4g}], first outside at {where}"
        )
        if not clip:
            raise ValueError(text + "; pass clip_targets=True to clip them (with a warning)")
        warnings.warn(f"{text}; clipped {int(outside.sum())} weight(s) to the range", UserWarning, stacklevel=3)
        target = np.clip(target, low, high)
    try:
        return np.broadcast_to(target, np.broadcast_shapes(target.shape, tuple(shape))).copy()
    except ValueError:
        raise ValueError(f"target has shape {target.shape}; this chip runs trials of shape {tuple(shape)}") from None


def program(
    chip: Chip,
    target,
    model: OneRingModel,
    *,
    method: str = DEFAULT_METHOD,
    p0_mA2=None,
    stop: StopRule | None = None,
    health: HealthConfig | bool = True,
    callback: Callable[[RunState], bool | None] | None = None,
    n_average: int | None = None,
    calibration: Counters | None = None,
    calibration_data=None,
    hint: StartHint | None = None,
    w0=None,
    verify: bool = True,
    requested_bits: float | None = None,
    clip_targets: bool = False,
    reachable=None,
    plan=None,
    **options,
) -> ProgramResult:
    """Program ``target`` on ``chip`` with ``method`` from ``p0_mA2`` (default: the controls now applied).

    method : a name of :data:`chil.control.registry.METHODS` (default ``DEFAULT_METHOD``).
    stop : the stop rule (default: the method's); its fields may also be given as options
        (``target_bits``, ``patience``, ``max_iterations``, ``max_lab_time_s``, ``min_improvement``).
    health : a :class:`HealthConfig`, True (the default checks) or False (no fault checks).
    callback : ``callback(run_state)`` after every iterate; True stops the run (status STOPPED).
    n_average : readings averaged per measurement (None: the method's choice, else the chip's default).
    calibration : counters of the calibration already spent (model, initialisation), reported with the result.
    calibration_data : what a calibrated method needs (e.g. a ``LookupTable`` for "lut"); built on
        ``chip`` (and counted in ``result.calibration``) when omitted.
    hint, w0, verify : warm start, a reading already taken at ``p0_mA2``, the verification reading.
    requested_bits : the precision the caller needs (default: ``target_bits`` if given, else 9 bits);
        ``result.reached`` says whether it was met.
    plan : the :class:`chil.control.bringup.plan.make_plan.ChannelPlan` the chip was brought up with (already applied;
        see :func:`chil.prepare`); its report of the rings it ruled out becomes
        ``result.plan`` and is named in the message; the rings it leaves unheated for the heater budget stay at
        P = 0; a ring it could not identify keeps the health monitor's verdict (no dip moved: hardware), one it
        identified does not (its heater moved a dip: "no response" is then a ring off its laser, INFEASIBLE).
    options : the method's own options (``chil.control.registry.METHODS[method].options``).
    """
    spec = get_method(method)
    rule, options = (stop or spec.stop).with_options(options)
    m = spec.make(**options)
    target = checked_target(target, shape=chip.control_shape, clip=clip_targets, reachable=reachable)
    cost = calibration or Counters()
    if spec.calibrate is not None and calibration_data is None:
        calibration_data = spec.calibrate(chip, model)
    if calibration_data is not None and hasattr(calibration_data, "counters"):
        cost = cost + calibration_data.counters
    health_config = HealthConfig(checks=False) if health is False else (HealthConfig() if health is True else health)
    problem = Problem(
        target=target, model=model, limits=chip.limits, data=calibration_data, channels_nm=_channels(chip, target)
    )
    bits = requested_bits if requested_bits is not None else (rule.target_bits if rule.target_bits is not None else 9.0)
    res = drive(
        chip,
        m,
        problem,
        p0_mA2=p0_mA2,
        stop_rule=rule,
        health_config=health_config,
        callback=callback,
        n_average=n_average,
        w0=w0,
        hint=hint,
        verify=verify,
        calibration=cost,
        requested_bits=bits,
        ruled_out=frozenset() if plan is None else _ruled_out(plan),
        hold=None if plan is None else plan.parked(),
        responsive=frozenset() if plan is None else frozenset(map(tuple, np.argwhere(plan.ring_map.found).tolist())),
    )
    res = dataclasses.replace(res, options={"method": method, **res.options})
    return res if plan is None else with_plan(res, plan)


def _ruled_out(plan) -> frozenset:
    """The rings the plan ruled out whose heater the identification saw move a dip: a ring it could not identify
    (its heater moved no dip anywhere in the scan) is hardware evidence, and its flags stay faults."""
    found = plan.ring_map.found
    return frozenset(r for r in plan.unreachable_rings() if found[r])


def _channels(chip: Chip, target) -> np.ndarray | None:
    """The chip's channel wavelengths now (nm; after a channel plan tuned the lasers, the plan's), when there is one
    per column of ``target``."""
    channels = getattr(chip, "channel_wavelengths_nm", None)
    if channels is None or len(channels) != target.shape[-1]:
        return None
    return np.asarray(channels, dtype=float)


def plan_report(plan) -> dict:
    """What a run reports of its channel plan: feasible, the channels, the rings ruled out and their reach, the
    rings left unheated for the heater budget, and the plan's notes."""
    feas = plan.feasibility()
    return {
        "feasible": plan.feasible,
        "wavelengths_nm": [float(v) for v in plan.wavelengths_nm],
        "tuned": bool(plan.tunable),
        "target_range": list(feas.target_range),
        "unreachable": [r.as_dict() for r in feas.unreachable],
        "parked": [[int(i), int(j)] for i, j in np.argwhere(plan.parked())],
        "notes": list(plan.notes),
    }


def with_plan(res: ProgramResult, plan) -> ProgramResult:
    """``res`` with its channel plan's report, and the rings the plan ruled out named in the message."""
    if plan.shape != tuple(res.target.shape[-2:]):
        raise ValueError(
            f"the plan is for a {plan.shape[0]} x {plan.shape[1]} bank; the target is "
            f"{res.target.shape[-2]} x {res.target.shape[-1]}"
        )
    report = plan_report(plan)
    message = res.message
    if not plan.feasible:
        rings = ", ".join(f"({r['ring'][0]},{r['ring'][1]})" for r in report["unreachable"])
        message += f"; the channel plan ruled out ring(s) {rings} before programming (see result.plan)"
        reached = [tuple(r["ring"]) for r in report["unreachable"] if not _missed(res, tuple(r["ring"]))]
        report["reached_anyway"] = [list(r) for r in reached]
        if reached:  # the plan's estimate of their reach was too cautious (issue 23, "Why" 5)
            message += (
                f"; of these, {', '.join(f'({i},{j})' for i, j in reached)} reached their targets in every trial "
                "all the same"
            )
    return dataclasses.replace(res, plan=report, message=message)


def _missed(res: ProgramResult, ring: tuple) -> bool:
    """Whether ``ring`` (row, col) is flagged in any trial of ``res`` (missed its target, held, faulty)."""
    return any(tuple(k[-2:]) == ring for k in res.flagged_rings)
