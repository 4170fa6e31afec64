"""Bringing up a chip end to end: one-ring model, ring identification, channel plan, initialisation.

``bring_up(chip)`` is what a researcher does with a new chip, through the chip interface only:

1. the one-ring model (Supplementary 4) on the default ring (or the ``prior`` the preparation measured); if
   that ring cannot be characterised (fabrication spread put it past its laser) the paper's model is used as a
   prior for step 2 only, and where the model's dip width at its own tuning efficiency disagrees with the
   cold dip it was taken from (a model ring fitted to its neighbour's dip), step 2's probes are sized with the
   tuning efficiency the widths give (:func:`identification_prior`);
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

Every decision is a :class:`chil.control.bringup.findings.Finding` of the result (``BringUp.findings``), and the
steps report their progress through :mod:`chil.progress`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from chil import progress
from chil.chip import Chip, Counters
from chil.control.bringup.findings import NOTE, PROBLEM, Finding
from chil.control.bringup.identify.decode import single_dip_linewidth_nm
from chil.control.bringup.identify.identify import RingMap, identification_grid, identify
from chil.control.bringup.initialise import InitResult, initialise
from chil.control.bringup.model_choice import (
    consistent,
    lorentzian_model,
    model_for_plan,
    model_from_identification,
    model_rings_from_plan,
)
from chil.control.bringup.plan.make_plan import ChannelPlan, apply_plan, make_plan
from chil.control.model.build import build_model, cold_spectra
from chil.control.model.one_ring import OneRingModel

__all__ = [
    "BringUp",
    "bring_up",
    "identification_prior",
    "model_for_plan",
    "model_rings_from_plan",
    "model_from_identification",
]


@dataclass(frozen=True)
class BringUp:
    """Everything the bring-up produced; ``calibration`` counts all of it (model(s), identification, init)."""

    model: OneRingModel
    ring_map: RingMap
    plan: ChannelPlan
    init: InitResult
    calibration: Counters
    model_rebuilt: bool
    findings: tuple = ()


#: Spectral corrections of the initialisation after bring-up: the first one also checks every identified ring
#: (its dip must show up where the plan sent it); the W = 0 alignment by readings does the rest.
BRINGUP_INIT_ROUNDS = 1


def _on_identification_grid(chip: Chip, grid, spectra):
    """(grid, spectra) when the cold spectra were taken on the identification's grid (so that the identification and
    the verification read no cold spectrum again), else None."""
    ident = identification_grid(chip.channel_wavelengths_nm)
    g = np.asarray(grid, dtype=float)
    if g.shape == ident.shape and np.allclose(g, ident, atol=1e-9):
        return g, np.asarray(spectra, dtype=float)
    return None


def identification_prior(
    chip: Chip, model: OneRingModel | None, *, grid, cold, linewidth_nm: float, depth: float
) -> tuple[OneRingModel, Finding | None]:
    """The model that sizes the identification's probes, and a finding when it is not ``model`` as measured.

    A model ring characterised on another ring's dip (fabrication spread put a neighbour's dip between its
    resonance and its laser) has a tuning efficiency several times off, and so has its dip's width in nm at that
    efficiency against the chip's line width ``linewidth_nm`` (the cold dips that hold one ring each). Where the
    two disagree (outside ``MODEL_WIDTH_RANGE``), or there is no model, the probes are sized from the die
    instead: one sweep with every heater on gives the die's shift per mA^2
    (:func:`chil.control.bringup.heater_check.die_shift_per_mA2`) and the dip is a Lorentzian of the chip's line
    width and depth. ``grid``, ``cold``: every row's cold spectrum.
    """
    from chil.control.bringup.cold_check import MODEL_WIDTH_RANGE, model_width_ratio
    from chil.control.bringup.heater_check import die_shift_per_mA2

    if model is not None:
        ratio = model_width_ratio(model, linewidth_nm)
        if not np.isfinite(ratio) or MODEL_WIDTH_RANGE[0] <= ratio <= MODEL_WIDTH_RANGE[1]:
            return model, None
    shift = die_shift_per_mA2(chip, grid=grid, cold=cold)
    why = (
        "no one-ring model could be made"
        if model is None
        else f"the one-ring model's dip at gamma = {model.gamma_nm_per_mA2:.4f} nm/mA^2 is "
        f"{model_width_ratio(model, linewidth_nm):.2f} x the chip's line width"
    )
    if not (np.isfinite(shift) and shift > 0 and np.isfinite(linewidth_nm)):
        return OneRingModel.paper(), Finding(
            "identification", f"{why}, and the die's shift could not be measured: probes sized with the paper's values"
        )
    prior = lorentzian_model(gamma_nm_per_mA2=shift, fwhm_nm=linewidth_nm, depth=depth)
    return prior, Finding(
        "identification",
        f"{why}: probes sized from the die instead (every heater on: {shift:.4f} nm/mA^2 including crosstalk; line "
        f"width {linewidth_nm * 1e3:.0f} pm)",
    )


def _plan_findings(plan: ChannelPlan, tune: bool, tunable: bool) -> list:
    """What the plan found: every group of rings it ruled out (one finding per reason), and its notes."""
    out = [Finding("plan", note, level=PROBLEM if "budget" in note else NOTE) for note in plan.notes]
    groups: dict = {}
    for r in plan.feasibility().unreachable:  # one finding per kind of reason, its numbers aside
        key = re.sub(r"[-+]?\d+(\.\d+)?", "#", r.reason.split(";")[0])
        groups.setdefault(key, []).append(r)
    for rings in groups.values():
        advice = (
            "use --plan auto (bringup='auto') to tune the lasers to a plan"
            if not tune and tunable
            else "left out of the stop rule; result.plan gives the weights each can still reach"
        )
        cause = rings[0].reason if len(rings) == 1 else f"{rings[0].reason} (ring {rings[0].ring}; the others alike)"
        out.append(Finding("plan", cause, rings=tuple(r.ring for r in rings), advice=advice, level=PROBLEM))
    if not groups:
        lasers = "tuned to the plan" if tune and tunable else "at their present channels"
        out.append(
            Finding(
                "plan",
                f"every ring reaches weights {plan.target_range[0]:g}..{plan.target_range[1]:g} "
                f"with the lasers {lasers}",
            )
        )
    return out


def _model_findings(prior: OneRingModel | None, chosen: OneRingModel, rmap: RingMap, given: bool) -> list:
    """What the cross-check of the one-ring model against the identification decided."""
    if prior is not None and chosen is prior:
        text = "agrees with" if consistent(prior, rmap, 0.15) else "disagrees with (kept: it was given)"
        level = NOTE if not given or consistent(prior, rmap, 0.15) else PROBLEM
        return [
            Finding(
                "model",
                f"the one-ring model of ring {tuple(prior.ring)} {text} the identification "
                f"(shift {rmap.ring_shift_nm_per_mA2()[prior.ring]:.4f} nm/mA^2, line width "
                f"{rmap.cold_fwhm_nm * 1e3:.0f} pm)",
                level=level,
            )
        ]
    was = (
        "could not be made"
        if prior is None
        else (
            f"of ring {tuple(prior.ring)} (gamma = {prior.gamma_nm_per_mA2:.4f} nm/mA^2) disagreed with the "
            f"identification (its ring shifts {rmap.ring_shift_nm_per_mA2()[prior.ring]:.4f} nm/mA^2)"
        )
    )
    now = (
        f"made again on ring {tuple(chosen.ring)}, which the identification confirms"
        if chosen.data
        else "made from what the identification measured (die-wide shift per mA^2 and line width)"
    )
    return [Finding("model", f"the one-ring model {was}: {now} (gamma = {chosen.gamma_nm_per_mA2:.4f} nm/mA^2)")]


def bring_up(
    chip: Chip,
    *,
    model: OneRingModel | None = None,
    prior: OneRingModel | None = None,
    tune: bool = True,
    model_tolerance: float = 0.15,
    cold=None,
    code: str = "binary",
    economy: bool = False,
    **plan_options,
) -> BringUp:
    """Model, identification, plan and initialisation of ``chip`` (see the module docstring).

    model : a one-ring model to program with (kept; the findings say if it disagrees with the identification).
    prior : a one-ring model already measured on this chip (e.g. by the preparation's check), used like the one
        step 1 measures: cross-checked and replaced where it disagrees.
    tune : tune the lasers to the plan (False: evaluate the present channels). The findings say what was done.
    cold : (grid, spectra) of every row at zero current already taken (default: measured here, with the model).
    code : the identification's codes, "binary" (2 B + 1 sweeps) or "levels" (1 + P sweeps,
        :mod:`chil.control.bringup.identify.levels`).
    economy : fewer spectra -- the cold sweep (taken here on the identification's grid) serves the model, the
        identification, the verification and the model's re-characterisation, and the initialisation makes
        ``BRINGUP_INIT_ROUNDS`` spectral corrections with no drift check (False: as every spectrum was taken before).
    """
    if code not in ("binary", "levels"):
        raise ValueError(f"unknown identification code {code!r}; allowed: binary, levels")
    start = chip.counters.snapshot()
    findings: list = []
    given = model is not None
    with progress.task("bring-up", total=4) as t:
        if given:
            prior = model
        if cold is None:
            spectra, grid = cold_spectra(chip, identification_grid(chip.channel_wavelengths_nm) if economy else None)
            if prior is None:
                try:
                    prior = build_model(chip, spectra=spectra, grid=grid)
                except (RuntimeError, ValueError) as e:
                    findings.append(Finding("model", f"could not be made on the default ring: {e}", level=PROBLEM))
        else:
            grid, spectra = cold
        width = float(single_dip_linewidth_nm(grid, spectra))
        dips = [1.0 - np.min(s) for s in np.asarray(spectra)]
        t.advance(note="one-ring model")
        probe_model, note = identification_prior(
            chip, prior, grid=grid, cold=spectra, linewidth_nm=width, depth=float(np.median(dips))
        )
        findings += [note] if note is not None else []
        shared = _on_identification_grid(chip, grid, spectra) if economy else None
        rmap = identify(chip, probe_model, cold=shared, code=code)
        t.advance(note=f"identification: {rmap.counters.spectra} spectra")
        plan = make_plan(chip, probe_model, ring_map=rmap, tune=tune, **plan_options)
        if not plan.feasible:  # one misplaced ring can make a plan look impossible: check the doubtful ones
            rmap, plan = _verified(chip, rmap, plan, probe_model, tune, findings, plan_options, shared)
        t.advance(note="plan: " + ("feasible" if plan.feasible else f"{len(plan.unreachable_rings())} ring(s) out"))
        apply_plan(chip, plan)
        chosen, rebuilt = (
            (model, False)
            if model is not None
            else model_for_plan(chip, plan, prior, tolerance=model_tolerance, cold=(grid, spectra) if economy else None)
        )
        findings += _model_findings(prior, chosen, rmap, given)
        findings += _plan_findings(plan, tune, chip.laser_tuning is not None)
        init = _initialised(chip, chosen, plan, economy)
        rmap, plan, init = _aligned(chip, rmap, plan, init, chosen, probe_model, tune, findings, plan_options, economy)
        t.advance(note="initialisation")
    return BringUp(
        model=chosen,
        ring_map=rmap,
        plan=plan,
        init=init,
        calibration=chip.counters.since(start),
        model_rebuilt=rebuilt,
        findings=tuple(findings),
    )


def _initialised(chip: Chip, model: OneRingModel, plan: ChannelPlan, economy: bool) -> InitResult:
    """The initialisation from ``plan``; with ``economy``, right after the identification: no drift check (the cold
    spectra were just taken), ``BRINGUP_INIT_ROUNDS`` spectral corrections, the aligned spectra not recorded."""
    if not economy:
        return initialise(chip, model, plan=plan)
    return initialise(
        chip, model, plan=plan, spectral_rounds=BRINGUP_INIT_ROUNDS, drift_check=False, record_aligned=False
    )


def _verified(chip, rmap, plan, model, tune, findings, plan_options, cold=None):
    """The rings the plan ruled out, and the doubtful rings of their columns, measured again one heater at a time
    (:func:`chil.control.bringup.identify.verify.verify_rings`); the new plan where it rules out fewer rings."""
    from chil.control.bringup.identify.verify import verify_rings

    bad = plan.unreachable_rings()
    cols = {j for _, j in bad}
    doubtful = bad + [tuple(int(v) for v in ij) for ij in np.argwhere(rmap.confidence < 0.5) if ij[1] in cols]
    checked = verify_rings(chip, rmap, doubtful, anywhere=bad, cold=cold)
    again = make_plan(chip, model, ring_map=checked, tune=tune, **plan_options)
    better = len(again.unreachable_rings()) < len(bad)
    findings.append(
        Finding(
            "identification",
            f"{len(set(doubtful))} ring(s) the plan ruled out or doubtful in their columns heated alone: the plan "
            + (f"then rules out {len(again.unreachable_rings())} instead of {len(bad)}" if better else "is unchanged"),
            rings=tuple(sorted(set(doubtful))),
        )
    )
    return (checked, again) if better else (rmap, plan)


def _aligned(chip, rmap, plan, init, model, probe_model, tune, findings, plan_options, economy=False):
    """Rings the plan reaches that the initialisation did not put on their lasers (misplaced by the identification)
    heated alone and looked for over the whole scan; where one is found elsewhere, the plan is made and the chip
    initialised again. Returns (ring map, plan, initialisation)."""
    from chil.control.bringup.cold_check import check_alignment
    from chil.control.bringup.identify.verify import verify_rings

    floor = np.clip(1.0 - np.asarray(rmap.depth, dtype=float), 0.0, 1.0)  # each ring's own dip bottom
    off = sorted({r for f in check_alignment(init, floor) for r in f.rings if plan.reachable[r]})
    if not off:
        return rmap, plan, init
    checked = verify_rings(chip, rmap, off, anywhere=off)
    moved = [r for r in off if not abs(checked.lambda0_nm[r] - rmap.lambda0_nm[r]) < 0.05]
    findings.append(
        Finding(
            "initialisation",
            "not on its laser after the planned initialisation: heated alone and looked for over the whole scan"
            + (f"; found elsewhere: {', '.join(map(str, moved))}, planned and initialised again" if moved else ""),
            rings=tuple(off),
        )
    )
    if not moved:
        return rmap, plan, init
    again = make_plan(chip, probe_model, ring_map=checked, tune=tune, **plan_options)
    apply_plan(chip, again)
    return checked, again, _initialised(chip, model, again, economy)
