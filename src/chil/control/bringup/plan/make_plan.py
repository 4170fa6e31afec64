"""The channel plan: laser wavelengths under which every ring of the chip can reach its targets (issue 13).

``make_plan(chip, model)`` identifies every ring (:func:`chil.control.bringup.identify.identify.identify`, unless a
``ring_map`` is given), then chooses one laser wavelength per column within the lasers' tuning range
such that

* every ring of the column reaches its initialisation point (resonance on its laser) with P >= 0 and
  the whole target range within its heater's reach, using the next resonance order (one FSR red or
  blue of the identified one) where the heater range allows;
* the channels stay ``min_spacing_linewidths`` line widths apart and increase from column to
  column;
* no resonance order of any ring of a row sits within ``guard_linewidths`` line widths of another
  channel at its operating point.

The search scores every candidate wavelength of every column (usable rings first, then the
smallest left-branch margin, then little heating and a small move from the nominal channel), then
picks one per column by dynamic programming over the spacing constraint, re-evaluates the crosstalk
heat at the chosen operating points and repeats. On rows of up to four rings the chosen channels are then
checked jointly -- every ring at every corner of the target range with its row's others at theirs -- and
searched again over the FSR circle where some ring misses one (:mod:`.joint_plan`). Where no plan makes every
ring reachable the plan
says so before anything is programmed: ``plan.feasibility()`` names the rings, why, and the interval
of weights each can still reach. With fixed lasers the plan is the present channels, evaluated.

``apply_plan(chip, plan)`` tunes the lasers (``chip.set_channel_wavelengths``);
``initialise(chip, model, plan=plan)`` then aligns every ring from its identified resonance.
Plans are frozen, saved as JSON (``PLAN_SCHEMA``, atomic writes) and loaded with validation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from chil.chip import Chip, LimitError, check_wavelengths
from chil.control.bringup.identify.identify import RingMap, identify
from chil.control.bringup.plan.budget import fit_budget, reaches
from chil.control.bringup.plan.channel_plan import PLAN_SCHEMA, TARGET_RANGE, ChannelPlan, PlanFeasibility, RingReach
from chil.control.bringup.plan.joint_plan import (
    JOINT_MAX_COLS,
    JointCheck,
    identified_rings,
    joint_channels,
    joint_check,
)
from chil.control.bringup.plan.reasons import ring_reasons
from chil.control.bringup.plan.search import (
    RingPhysics,
    banded_path,
    best_path,
    column_candidates,
    distant_penalty,
    evaluate,
    pair_penalty,
)
from chil.control.model.one_ring import OneRingModel

__all__ = [
    "PLAN_SCHEMA",
    "ChannelPlan",
    "RingReach",
    "PlanFeasibility",
    "make_plan",
    "apply_plan",
    "check_jointly",
    "TARGET_RANGE",
]

#: Stand-in FSR (nm) for rings whose FSR the identification did not see: other orders out of every window.
UNKNOWN_FSR_NM = 1e6


def _ring_physics(chip: Chip, model: OneRingModel, rmap: RingMap) -> RingPhysics:
    s = (
        rmap.shift_per_mA2_nm
        if np.isfinite(rmap.shift_per_mA2_nm) and rmap.shift_per_mA2_nm > 0
        else model.gamma_nm_per_mA2
    )
    fsr = rmap.ring_fsr_nm()
    depth = np.array(rmap.depth, dtype=float)
    typical = float(np.nanmedian(depth)) if np.any(np.isfinite(depth)) else 0.95
    depth = np.clip(np.where(np.isfinite(depth) & (rmap.confidence >= 0.5), depth, typical), 0.5, 0.999)
    fwhm = rmap.fwhm_nm if np.isfinite(rmap.fwhm_nm) else 2 * 0.6495 * model.gamma_nm_per_mA2 / model.g_max_per_mA2
    # each heater's reach, less what its uncertain tuning efficiency may cost: 2 % where the ring's own
    # shift was measured, 1.5 x the chip's measured spread of tuning efficiencies (2-6 %) where it was not
    ok = rmap.ring_shift_measured()
    measured = np.asarray(rmap.ring_shift_per_mA2_nm, dtype=float)[ok]
    spread = 1.4826 * float(np.median(np.abs(measured / np.median(measured) - 1))) if measured.size >= 4 else 0.05
    reach = rmap.ring_shift_nm_per_mA2() * np.asarray(chip.limits.p_max_mA2, float)
    reach = reach * (1.0 - np.where(ok, 0.02, float(np.clip(1.5 * spread, 0.02, 0.06))))
    # an FSR never seen (no ring showed two orders in the scan): only the identified orders are used, and
    # other orders cannot be checked against the channels (the plan says so in its notes)
    return RingPhysics(
        lambda0_nm=rmap.lambda0_nm,
        fsr_nm=np.where(np.isfinite(fsr), fsr, UNKNOWN_FSR_NM),
        depth=depth,
        fwhm_nm=fwhm,
        reach_nm=reach,
        shift_per_mA2_nm=s,
        crosstalk_fraction=rmap.ring_crosstalk(),
        found=rmap.found,
        heater_ohm=chip.limits.heater_resistance_ohm,
        budget_mW=chip.limits.total_power_mW,
    )


def _candidates(chip: Chip, phys: RingPhysics, nominal, tune: bool, step_nm: float | None) -> list:
    tuning = chip.laser_tuning if tune else None
    if tuning is None:
        return [np.array([v]) for v in nominal]
    step = max(float(tuning.step_nm), step_nm if step_nm is not None else phys.fwhm_nm / 8)
    out = []
    for j, v in enumerate(nominal):  # the feasible set repeats every FSR: +-0.6 FSR covers every option
        fsr = float(np.median(phys.fsr_nm[:, j]))
        fsr = fsr if fsr < UNKNOWN_FSR_NM / 2 else 5.0  # FSR not measured: search +-3 nm
        lo, hi = (
            max(float(np.broadcast_to(tuning.min_nm, nominal.shape)[j]), v - 0.6 * fsr),
            min(float(np.broadcast_to(tuning.max_nm, nominal.shape)[j]), v + 0.6 * fsr),
        )
        out.append(np.arange(lo, hi + step / 2, step) if hi >= lo else np.array([v]))
    return out


def make_plan(
    chip: Chip,
    model: OneRingModel,
    *,
    ring_map: RingMap | None = None,
    target_range=TARGET_RANGE,
    tune: bool = True,
    guard_linewidths: float = 2.5,
    min_spacing_linewidths: float = 3.0,
    margin_nm: float = 0.04,
    cap_nm: float = 0.3,
    step_nm: float | None = None,
    rounds: int = 5,
    joint_max_cols: int = JOINT_MAX_COLS,
) -> ChannelPlan:
    """The channel plan of ``chip`` (see the module docstring); identifies the rings unless ``ring_map``.

    target_range : (low, high) weights every ring must reach. tune : choose new wavelengths (False: keep
    the present channels and only evaluate them). guard_linewidths / min_spacing_linewidths : see the
    module docstring. margin_nm : safety margin on the heater range and P >= 0. cap_nm : left-branch
    margin beyond which a candidate is not preferred further. step_nm : search step (default line width / 8).
    joint_max_cols : widest row on which the spacing rules' channels are checked jointly and searched again
    where some ring misses a corner of the target range (:mod:`.joint_plan`; 0: never).
    """
    lo, hi = (float(v) for v in target_range)
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"target_range must satisfy 0 <= low < high <= 1, got {target_range}")
    rmap = identify(chip, model) if ring_map is None else ring_map
    if rmap.shape != (chip.rows, chip.cols):
        raise ValueError(f"ring map is {rmap.shape}; this chip is {chip.rows} x {chip.cols}")
    phys = _ring_physics(chip, model, rmap)
    nominal = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    opts: dict[str, Any] = dict(
        guard_linewidths=guard_linewidths,
        min_spacing_linewidths=min_spacing_linewidths,
        margin_nm=margin_nm,
        cap_nm=cap_nm,
        rounds=rounds,
    )
    lams = _candidates(chip, phys, nominal, tune, step_nm)
    spacing = min_spacing_linewidths * phys.fwhm_nm if len(lams[0]) > 1 else 0.0  # fixed lasers: as they are
    plan = _plan_at(chip, phys, rmap, lams, nominal, (lo, hi), tune, spacing_nm=spacing, **opts)
    if not (tune and chip.laser_tuning is not None and 0 < chip.cols <= joint_max_cols):
        return plan
    return _jointly(chip, phys, rmap, plan, nominal, (lo, hi), opts)


def check_jointly(chip: Chip, model: OneRingModel, plan: ChannelPlan) -> JointCheck:
    """The joint check (:func:`.joint_plan.joint_check`) of ``plan``'s identified rings at its channels: per ring
    in how many corners of its target range it misses its target with its row's others at theirs."""
    rings = identified_rings(chip, _ring_physics(chip, model, plan.ring_map))
    return joint_check(rings, plan.wavelengths_nm, plan.target_range)


def _jointly(chip: Chip, phys: RingPhysics, rmap: RingMap, plan: ChannelPlan, nominal, target_range, opts):
    """``plan``, or the plan at the channels of the joint search where the joint check of the identified rings
    fails fewer (ring, configuration) pairs there (:mod:`.joint_plan`)."""
    rings = identified_rings(chip, phys)
    before = joint_check(rings, plan.wavelengths_nm, target_range)
    if before.pairs == 0:
        return plan
    kept = dataclasses.replace(
        plan,
        options={**plan.options, "joint_pairs_failing": before.pairs},
        notes=(
            *plan.notes,
            f"the joint check finds {before.pairs} (ring, configuration) pairs of the identified rings that miss "
            f"their targets at these channels (each ring at the lowest or the highest target, its row's others at "
            f"theirs); the joint search found no channels with fewer",
        ),
    )
    lam = joint_channels(rings, target_range, start_nm=plan.wavelengths_nm, step_nm=phys.fwhm_nm / 10)
    try:
        lam = None if lam is None else check_wavelengths(lam, cols=chip.cols, tuning=chip.laser_tuning)
    except (ValueError, LimitError):  # outside the lasers' range: the search had nothing inside it
        lam = None
    after = None if lam is None else joint_check(rings, lam, target_range)
    if lam is None or after is None or after.pairs >= before.pairs:
        return kept
    moved = _plan_at(
        chip, phys, rmap, [np.array([v]) for v in lam], nominal, target_range, True, spacing_nm=0.0, joint=after, **opts
    )
    if any("budget" in n for n in moved.notes):  # the budget binds: the spacing rules' fit of it
        return kept
    note = (
        f"channels from the joint search: {after.pairs} of {after.configurations * int(np.sum(phys.found))} "
        f"(ring, configuration) pairs of the identified rings miss their targets there, {before.pairs} at the "
        f"spacing rules' channels {np.round(plan.wavelengths_nm, 4).tolist()} nm"
    )
    return dataclasses.replace(
        moved,
        options={**plan.options, "joint_pairs_failing": after.pairs, "joint_search": True},
        notes=(note, *moved.notes),
    )


def _plan_at(
    chip: Chip,
    phys: RingPhysics,
    rmap: RingMap,
    lams: list,
    nominal,
    target_range,
    tune: bool,
    *,
    spacing_nm: float,
    guard_linewidths: float,
    min_spacing_linewidths: float,
    margin_nm: float,
    cap_nm: float,
    rounds: int,
    joint: JointCheck | None = None,
) -> ChannelPlan:
    """The plan with one channel per column chosen among the candidates ``lams`` (one candidate each: evaluated
    there); ``joint``: the joint check at those channels decides which rings are reachable."""
    lo, hi = target_range
    d_lo, d_hi = phys.detuning_nm(lo), phys.detuning_nm(hi)
    w = phys.fwhm_nm
    guard = guard_linewidths * w
    lam, order, xt = _choose(chip, phys, lams, nominal, (lo, hi), spacing_nm, guard, margin_nm, cap_nm, rounds)
    ev = evaluate(phys, lam, order, xt, (lo, hi), guard_nm=guard, m0=margin_nm)
    reachable = reaches(phys, ev, (lo, hi))
    if joint is not None:  # what the rules doubt but the rings jointly reach at every corner is reachable
        reachable = reachable | (joint.ring_ok & phys.found)
    fit = fit_budget(
        phys,
        lam,
        order,
        xt,
        ev,
        reachable,
        (lo, hi),
        guard_nm=guard,
        m0=margin_nm,
        spacing_nm=spacing_nm,
        tuning=chip.laser_tuning if tune else None,
    )
    lam, xt, ev, reachable, parked = fit.lam, fit.xt, fit.ev, fit.reachable, fit.parked_mA2
    notes = list(fit.notes)
    reasons = ring_reasons(phys, lam, ev, reachable, (lo, hi), margin_nm, parked=parked, budget_text=fit.why)
    if chip.laser_tuning is not None and tune:
        lam = check_wavelengths(lam, cols=chip.cols, tuning=chip.laser_tuning)
    if not np.all(np.isfinite(rmap.ring_fsr_nm())):
        notes.append(
            "the FSR was not measured (no ring showed two resonance orders in the scan): only the "
            "identified orders are used and other orders are not checked against the channels"
        )
    return ChannelPlan(
        wavelengths_nm=lam,
        nominal_nm=nominal,
        order=order.astype(int),
        cold_nm=ev["cold"],
        heat_nm=ev["heat_lo"],
        margin_nm=ev["margin"],
        weight_min=ev["weight_min"],
        weight_max=ev["weight_max"],
        reachable=reachable,
        reasons=reasons,
        crosstalk_heat_nm=xt,
        target_range=(lo, hi),
        ring_map=rmap,
        tunable=bool(chip.laser_tuning is not None and tune),
        options={
            "guard_linewidths": guard_linewidths,
            "min_spacing_linewidths": min_spacing_linewidths,
            "margin_nm": margin_nm,
            "delta_hi_nm": d_hi,
            "delta_lo_nm": d_lo,
        },
        notes=tuple(notes),
        parked_mA2=parked if np.any(np.isfinite(parked)) else None,
    )


def _choose(chip: Chip, phys: RingPhysics, lams, nominal, target_range, spacing, guard, margin_nm, cap_nm, rounds):
    """One channel per column among ``lams`` (the module docstring's search): channels, every ring's resonance
    order and the crosstalk heat at the chosen operating points."""
    d_lo, d_hi = phys.detuning_nm(target_range[0]), phys.detuning_nm(target_range[1])
    xt = phys.crosstalk_fraction * 0.5 * float(np.mean(phys.reach_nm)) * (phys.lambda0_nm.size - 1)
    penalty = [np.zeros(len(v)) for v in lams]
    pairs = [
        pair_penalty(
            phys,
            j - 1,
            j,
            lams[j - 1],
            lams[j],
            d_hi,
            min_spacing_nm=spacing,
            guard_nm=guard,
            nominal_spacing_nm=float(nominal[j] - nominal[j - 1]),
            transposed=True,
        )
        for j in range(1, chip.cols)
    ]
    fsr_min = float(np.nanmin(phys.fsr_nm)) if np.any(np.isfinite(phys.fsr_nm)) else np.inf
    band = fsr_min - 2 * guard - float(np.max(d_hi))
    lam = None
    for _ in range(max(1, int(rounds))):
        cols = [
            column_candidates(phys, j, lams[j], xt, d_lo, d_hi, m0=margin_nm, cap_nm=cap_nm, nominal_nm=nominal[j])
            for j in range(chip.cols)
        ]
        scores = [c[0] + p for c, p in zip(cols, penalty, strict=True)]
        banded = band >= (chip.cols - 1) * spacing and len(lams[0]) > 1
        idx, _ = banded_path(scores, pairs, lams, band, 0.1) if banded else best_path(scores, pairs)
        new = np.array([lams[j][k] for j, k in enumerate(idx)])
        order = np.stack([cols[j][1][:, k] for j, k in enumerate(idx)], axis=1)
        ev = evaluate(phys, new, order, xt, target_range, guard_nm=guard, m0=margin_nm)
        p = ev["p_mid_mA2"]
        xt_new = phys.crosstalk_fraction * phys.shift_per_mA2_nm * (p.sum() - p)
        collide = np.any(ev["collision"], axis=0)
        # the next round scores every candidate against the other columns' present channels too (the
        # dynamic programme sees only neighbouring columns)
        penalty = [
            np.minimum(penalty[j], distant_penalty(phys, j, lams[j], new, d_hi, guard_nm=guard))
            for j in range(chip.cols)
        ]
        settled = lam is not None and np.allclose(new, lam) and np.allclose(xt_new, xt, atol=0.01) and not collide.any()
        lam, xt = new, xt_new
        if settled:
            break
    assert lam is not None
    return lam, order, xt


def apply_plan(chip: Chip, plan: ChannelPlan) -> None:
    """Tune the chip's lasers to the plan's channels (nothing to do if they are there already).

    Raises LimitError (nothing tuned) when the plan moves channels and the lasers are fixed or out of
    range, ValueError when the plan is for another bank shape.
    """
    if plan.shape != (chip.rows, chip.cols):
        raise ValueError(
            f"the plan is for a {plan.shape[0]} x {plan.shape[1]} bank; this chip is {chip.rows} x {chip.cols}"
        )
    if np.allclose(plan.wavelengths_nm, chip.channel_wavelengths_nm, atol=1e-6):
        return
    if chip.laser_tuning is None:
        raise LimitError("the plan moves the channels but this chip's lasers are fixed; nothing was tuned")
    chip.set_channel_wavelengths(plan.wavelengths_nm)
