"""Bringing up a chip end to end: one-ring model, ring identification, channel plan, initialisation.

``bring_up(chip)`` is what a researcher does with a new chip, through the chip interface only:

1. the one-ring model (Supplementary 4) on the default ring; if that ring cannot be characterised
   (fabrication spread put it past its laser) the paper's model is used as a prior for step 2 only;
2. ring identification (:func:`chil.control.bringup.identify.identify.identify`) and the channel plan
   (:func:`chil.control.bringup.plan.make_plan.make_plan`), applied to the lasers (``tune=False``: evaluated only); if
   the plan finds rings out of reach, those and the doubtful rings of their columns are measured again
   one heater at a time (:func:`chil.control.bringup.identify.verify.verify_rings`) and the plan is made again;
3. if step 1 failed, or its tuning efficiency disagrees with what the identification measured for
   that ring by more than ``model_tolerance``, or its line width (from its steepest slope) with the
   cold dips' by more than 30 %, the model is characterised again on the rings the plan gives the
   widest margins (identified, with no other dip near their channel), the first that agrees; if none
   does, the model is made from what the identification measured (:func:`model_from_identification`);
4. the initialisation from the plan (:func:`chil.control.bringup.initialise.initialise` with ``plan=``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Chip, Counters
from chil.control.bringup.identify.identify import RingMap, identify
from chil.control.bringup.initialise import InitResult, initialise
from chil.control.bringup.plan.make_plan import ChannelPlan, apply_plan, make_plan
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel

__all__ = ["BringUp", "bring_up", "model_for_plan", "model_rings_from_plan", "model_from_identification"]


@dataclass(frozen=True)
class BringUp:
    """Everything the bring-up produced; ``calibration`` counts all of it (model(s), identification, init)."""

    model: OneRingModel
    ring_map: RingMap
    plan: ChannelPlan
    init: InitResult
    calibration: Counters
    model_rebuilt: bool


def model_rings_from_plan(plan: ChannelPlan, n: int = 4) -> list:
    """Rings to characterise, best first (at most ``n``): reachable, identified with confidence, with a wide
    margin, and no other cold resonance of their row within three line widths of their channel (the
    tuning curve is measured with every other heater off)."""
    rmap = plan.ring_map
    fsr = rmap.ring_fsr_nm()
    room = np.full(plan.shape, np.inf)  # distance (nm) from the ring's channel to its row's other cold dips
    for i, j in np.ndindex(plan.shape):
        others = np.delete(np.arange(plan.shape[1]), j)
        k = np.arange(-2, 3)[None, :]
        dips = (rmap.lambda0_nm[i, others][:, None] + k * np.nan_to_num(fsr[i, others], nan=1e9)[:, None]).ravel()
        dips = dips[np.isfinite(dips)]
        if dips.size:
            room[i, j] = float(np.min(np.abs(dips - plan.wavelengths_nm[j])))
    ok = (
        plan.reachable
        & (rmap.confidence >= 0.5)
        & np.isfinite(plan.margin_nm)
        & (room > 3 * rmap.fwhm_nm)
        & (plan.heat_nm > 0.3)
    )
    if not np.any(ok):
        return []
    score = np.where(ok, np.minimum(plan.margin_nm, 0.5) + 0.2 * np.minimum(room, 1.0) + 0.2 * rmap.confidence, -np.inf)
    order = np.argsort(score.ravel())[::-1][: int(np.sum(ok))][:n]
    return [tuple(int(v) for v in np.unravel_index(k, plan.shape)) for k in order]


def model_from_identification(
    rmap: RingMap, *, depth: float | None = None, w_high: float = 0.9, p_switch_mA2: float = 20.0
) -> OneRingModel:
    """A one-ring model from what the identification measured (no ring of its own could be characterised):
    gamma = the median shift per mA^2, and the gradient range of a Lorentzian dip of the measured line
    width -- G_max = 2 x 0.6495 x A gamma / FWHM, G_min the slope where the left branch crosses ``w_high``."""
    from chil.control.model.lineshape import LORENTZ_MAX_SLOPE, LineShape

    a = float(np.nanmedian(rmap.depth)) if depth is None else float(depth)
    a = float(np.clip(a if np.isfinite(a) else 0.98, 0.5, 0.999))
    gamma = float(rmap.shift_per_mA2_nm)
    g_max = 2.0 * LORENTZ_MAX_SLOPE * a * gamma / rmap.fwhm_nm
    shape = LineShape(depth=a, fwhm_nm=rmap.fwhm_nm, gamma_nm_per_mA2=gamma)
    g_min = float(abs(shape.slope_per_mA2(w_high)))
    return OneRingModel(
        gamma_nm_per_mA2=gamma,
        g_min_per_mA2=min(g_min, 0.5 * g_max),
        g_max_per_mA2=g_max,
        p_switch_mA2=p_switch_mA2,
        ring=(0, 0),
    )


def _consistent(model: OneRingModel, rmap: RingMap, tolerance: float) -> bool:
    """The model agrees with the identification: its ring's tuning efficiency within ``tolerance`` of the
    measured one, and its line width within 30 % of the cold dips' (when both are known)."""
    measured = rmap.ring_shift_nm_per_mA2()[model.ring]
    if abs(model.gamma_nm_per_mA2 / measured - 1) > tolerance:
        return False
    from chil.control.model.lineshape import LineShape

    width = LineShape.from_model(model).fwhm_mA2 * measured
    cold = rmap.cold_fwhm_nm
    return not (np.isfinite(cold) and not 0.7 * cold <= width <= 1.3 * cold)


def model_for_plan(
    chip: Chip, plan: ChannelPlan, prior: OneRingModel | None = None, *, tolerance: float = 0.15
) -> tuple[OneRingModel, bool]:
    """The one-ring model to program with under ``plan`` (applied), and whether it was made here.

    ``prior`` is kept if it agrees with the identification (:func:`_consistent`); otherwise the rings
    the plan gives the widest margins are characterised, the first that agrees is used; if none
    does, the model is made from what the identification measured.
    """
    rmap = plan.ring_map
    if prior is not None and _consistent(prior, rmap, tolerance):
        return prior, False
    for ring in model_rings_from_plan(plan):
        try:
            candidate = build_model(chip, ring=ring)
        except (RuntimeError, ValueError):
            continue
        if _consistent(candidate, rmap, tolerance):
            return candidate, True
    return model_from_identification(rmap), True


def bring_up(
    chip: Chip, *, model: OneRingModel | None = None, tune: bool = True, model_tolerance: float = 0.15, **plan_options
) -> BringUp:
    """Model, identification, plan and initialisation of ``chip`` (see the module docstring)."""
    start = chip.counters.snapshot()
    given = model is not None
    prior = model
    if prior is None:
        try:
            prior = build_model(chip)
        except (RuntimeError, ValueError):
            prior = None
    rmap = identify(chip, prior if prior is not None else OneRingModel.paper())
    plan = make_plan(
        chip, prior if prior is not None else OneRingModel.paper(), ring_map=rmap, tune=tune, **plan_options
    )
    if not plan.feasible:  # one misplaced ring can make a plan look impossible: check the doubtful ones
        from chil.control.bringup.identify.verify import verify_rings

        bad = plan.unreachable_rings()
        cols = {j for _, j in bad}
        doubtful = bad + [tuple(int(v) for v in ij) for ij in np.argwhere(rmap.confidence < 0.5) if ij[1] in cols]
        checked = verify_rings(chip, rmap, doubtful, anywhere=bad)
        again = make_plan(
            chip, prior if prior is not None else OneRingModel.paper(), ring_map=checked, tune=tune, **plan_options
        )
        if len(again.unreachable_rings()) < len(bad):
            rmap, plan = checked, again
    apply_plan(chip, plan)
    rebuilt = False
    if not given:
        prior, rebuilt = model_for_plan(chip, plan, prior, tolerance=model_tolerance)
    if prior is None:  # only when a model was given, which it was not: keep mypy informed
        raise RuntimeError("no one-ring model")
    init = initialise(chip, prior, plan=plan)
    return BringUp(
        model=prior, ring_map=rmap, plan=plan, init=init, calibration=chip.counters.since(start), model_rebuilt=rebuilt
    )
