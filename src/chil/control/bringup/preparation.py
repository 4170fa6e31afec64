"""The steps of :func:`chil.prepare`: the one-ring model, the bring-up where the chip needs it, and the
initialisation, in as few spectra as the chip needs.

The bring-up (:data:`BRINGUPS`): ``"check"`` (the default of :func:`chil.prepare` and of ``--plan`` on the command
line) decides from what the preparation measures anyway whether the chip needs ring identification and a channel
plan (:mod:`chil.control.bringup.cold_check`: the cold spectra and the one-ring model before anything is heated,
the initialisation after it) and brings it up where it does -- with the lasers tuned to the plan where they are
tunable, at their present channels otherwise (the plan then names the rings they cannot reach); ``"none"``
never does (the paper's procedure, which its reproductions use), ``"auto"`` / ``"fixed"`` always do.

Nothing a chip does escapes as an exception: a model that cannot be made, a ring that cannot be reached, an
identification or a plan that fails become :class:`chil.control.bringup.findings.Finding` s of the steps
(``Steps.findings``), and the preparation goes on with what is left (another model, the preparation without a
plan, or -- when nothing could be measured -- the paper's design values at zero current). Instrument errors of a
bench (an open heater its source reports, a timeout) are hardware and propagate.

Two preparations, both through the chip interface only:

* ``"paper"`` -- Supplementary 4-5 as chil reproduces them: the one-ring model (its own cold sweep and
  readings, :func:`chil.control.model.build.build_model`), then the initialisation (cold spectra of every
  row, up to ``spectral_rounds`` spectral corrections, the paper's rule to W = 0, and the spectra of
  the aligned bank for the record). The paper's figures use it.
* ``"fast"`` (the default of ``chil program`` and :func:`chil.prepare`) -- the
  same physics with fewer spectra: one cold spectrum per row serves both the model and the
  initialisation; after the first spectral correction, one reading before each further one checks
  whether every ring is already near its laser (:data:`chil.control.bringup.initialise.ALIGNED_WEIGHT`), and
  if so the readings-only W = 0 alignment takes over; the aligned bank's spectra are not taken.
  Banks of more than 64 rings, where the heaters' common-mode crosstalk moves every ring at once,
  use the tracked initialisation (:func:`chil.control.bringup.initialise.initialise_tracked`) instead.

On the paper's 4 x 4 twin (0.5 s per row spectrum, ASE + OSA) the fast preparation takes 12 spectra
fewer than the paper's and most of the lab time to 9 bits goes away (docs/performance.md); the
precision reached is the same.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from chil import progress
from chil.chip import Chip, Counters
from chil.control.bringup.cold_check import check_alignment, check_cold
from chil.control.bringup.dip_corrector import row_spectra
from chil.control.bringup.findings import PROBLEM, Finding, as_reasons
from chil.control.bringup.initialise import InitResult, _grid, initialise, initialise_tracked, zero_current_resonances
from chil.control.bringup.plan.channel_plan import ChannelPlan
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel

__all__ = ["PREPARATIONS", "BRINGUPS", "DEFAULT_BRINGUP", "Steps", "prepare_steps", "uses_tracked_initialisation"]

#: The preparations without a plan.
PREPARATIONS = ("fast", "paper")

#: The bring-ups :func:`prepare_steps` knows: decide from the chip (the default), none, identification and a plan
#: at the present lasers, or with the lasers tuned to the plan.
BRINGUPS = ("check", "none", "fixed", "auto")

#: What :func:`chil.prepare` and ``--plan`` do unless told otherwise.
DEFAULT_BRINGUP = "check"

#: Banks with more rings than this use the tracked initialisation in the fast preparation: below it the
#: initialisation with the reading check is as fast and holds up better under fabrication spread (the
#: 8 x 8 yield sweep of docs/bring-up.md), above it the common-mode crosstalk of the die needs tracking.
TRACKED_ABOVE_RINGS = 64


def uses_tracked_initialisation(chip: Chip) -> bool:
    """Whether the fast preparation initialises ``chip`` with the tracked procedure (large banks)."""
    return chip.rows * chip.cols > TRACKED_ABOVE_RINGS


@dataclass(frozen=True)
class Steps:
    """What the preparation's steps produced: the model, the initialisation, the plan (or None), how it was
    prepared, per part the CPU seconds of this process and the chip's counters (``cost``: "model", "init",
    "model_counters", "init_counters"; only for a preparation without a plan), and the findings (what was
    checked, decided and went wrong, :class:`chil.control.bringup.findings.Finding`)."""

    model: OneRingModel
    init: InitResult
    plan: ChannelPlan | None
    how: str
    cost: dict = field(default_factory=dict)
    findings: tuple = ()


def measurement_error(e: BaseException) -> bool:
    """Whether ``e`` is something a chip's measurement led to (a ring that cannot be characterised, a plan that
    does not exist, a write a limit refused), which the preparation turns into a finding -- not an instrument's
    error (a bench's, PyVISA's, pymeasure's), which is hardware and propagates."""
    if not isinstance(e, (RuntimeError, ValueError)):
        return False
    return not any(
        c.__module__.startswith(("chil.bench", "pyvisa", "pymeasure")) for c in type(e).__mro__ if c is not type(e)
    ) and not type(e).__module__.startswith(("chil.bench", "pyvisa", "pymeasure"))


def prepare_steps(
    chip: Chip, *, bringup=DEFAULT_BRINGUP, plan=None, model=None, preparation="fast", spectral_rounds: int = 4, **up
) -> Steps:
    """The steps of :func:`chil.prepare` (see it for the arguments); ``up``: options of every bring-up
    (:func:`chil.control.bringup.bring_up.bring_up`'s ``code``, ``economy``)."""
    if preparation not in PREPARATIONS:
        raise ValueError(f"unknown preparation {preparation!r}; allowed: {', '.join(PREPARATIONS)}")
    if bringup not in BRINGUPS:
        raise ValueError(f"unknown bring-up {bringup!r}; allowed: {', '.join(BRINGUPS)}")
    if plan is not None and bringup not in ("check", "none"):
        raise ValueError(f"give a channel plan or a bring-up ({bringup!r}) that makes one, not both")
    if plan is not None:
        return _with_plan_file(chip, plan, model=model, spectral_rounds=spectral_rounds)
    if bringup in ("fixed", "auto"):
        return _bring_up(
            chip, model=model, prior=None, tune=bringup == "auto", findings=[], how=f"bring-up {bringup}", **up
        )
    if bringup == "none":
        try:
            return _unchecked(chip, model=model, preparation=preparation, spectral_rounds=spectral_rounds)
        except (RuntimeError, ValueError) as e:
            if not measurement_error(e):
                raise
            failed = _failed("preparation without a plan", e, advice="use --plan check or auto (bringup='auto')")
        return _last_resort(chip, model, [failed])
    return _checked(chip, model=model, preparation=preparation, spectral_rounds=spectral_rounds, **up)


def _failed(step: str, e: BaseException, *, advice: str = "") -> Finding:
    return Finding(step, f"failed: {e}", advice=advice, level=PROBLEM)


def _with_plan_file(chip: Chip, plan, *, model, spectral_rounds: int) -> Steps:
    """The plan (a :class:`ChannelPlan` or its file) applied, the model cross-checked, the planned initialisation."""
    from chil.control.bringup.bring_up import model_for_plan
    from chil.control.bringup.plan.make_plan import apply_plan

    if not isinstance(plan, ChannelPlan):
        plan = ChannelPlan.load(plan)
    apply_plan(chip, plan)
    model = model_for_plan(chip, plan)[0] if model is None else model
    init = initialise(chip, model, spectral_rounds=spectral_rounds, plan=plan)
    return Steps(model=model, init=init, plan=plan, how="plan file")


def _try_model(chip: Chip, grid, cold, findings: list, *, ring=None) -> OneRingModel | None:
    """The one-ring model (of ``ring``, default: the default ring) from the cold spectra already taken, or None (with
    a finding) when its ring cannot be characterised."""
    try:
        return build_model(chip, spectra=cold, grid=grid, ring=ring)
    except (RuntimeError, ValueError) as e:
        if not measurement_error(e):
            raise
        findings.append(_failed("model", e, advice="the rings are identified and the model made on one they confirm"))
        return None


def _cold_and_model(chip: Chip, model, findings: list):
    """One cold sweep of every row, the one-ring model from it (unless given) and :func:`check_cold`; returns
    (grid, cold spectra, model or None, the check, (CPU s, counters) at the start and after the model)."""
    t0, c0 = time.process_time(), chip.counters.snapshot()
    grid = _grid(chip)
    chip.set_controls(np.zeros(chip.control_shape))
    cold = row_spectra(chip, grid)
    measured = model if model is not None else _try_model(chip, grid, cold, findings)
    since = (t0, c0, time.process_time(), chip.counters.snapshot())
    return grid, cold, measured, check_cold(chip, grid, cold, measured), since


def _checked(chip: Chip, *, model, preparation: str, spectral_rounds: int, **up) -> Steps:
    """Decide from the cold spectra and the initialisation whether ``chip`` needs a bring-up, and do it where it does
    (see the module docstring)."""
    findings: list = []
    reasons: list = []  # what calls for a bring-up: problems where none follows, its reasons where one does
    with progress.task("preparation", total=3) as t:
        grid, cold, measured, check, since = _cold_and_model(chip, model, reasons)
        findings += check.unfixable
        reasons += check.findings
        t.advance(note="cold spectra and one-ring model: " + ("bring-up needed" if check.needs_bringup else "checked"))
        if not check.needs_bringup and measured is not None:
            try:
                steps = _without_plan(
                    chip,
                    model=measured,
                    preparation=preparation,
                    spectral_rounds=spectral_rounds,
                    cold=(grid, cold, check.lambda0_nm),
                    since=since,
                )
            except (RuntimeError, ValueError) as e:
                if not measurement_error(e):
                    raise
                reasons.append(_failed("initialisation", e))
                steps = None
            t.advance(note="initialisation")
            if steps is not None:
                problems = _alignment_problems(chip, steps.init, check.floor, grid, cold, findings)
                if not problems:
                    return dataclasses.replace(steps, how=f"check: {preparation}", findings=tuple(reasons + findings))
                reasons += problems
        tune = chip.laser_tuning is not None
        findings = list(as_reasons(reasons, "bring-up")) + findings
        findings.append(
            Finding(
                "bring-up",
                "rings identified and channels planned "
                + ("with the lasers tuned to the plan" if tune else "at the present lasers (they are not tunable)"),
            )
        )
        t.advance(note="bring-up")
    return _bring_up(
        chip,
        model=model,
        prior=measured,
        tune=tune,
        findings=findings,
        how=f"check: bring-up {'auto' if tune else 'fixed'}",
        fallback=(measured, preparation, spectral_rounds),
        cold=(grid, cold),
        **up,
    )


def _unchecked(chip: Chip, *, model, preparation: str, spectral_rounds: int) -> Steps:
    """``bringup="none"``: the preparation without a plan whatever the chip; the fast preparation also says what the
    checks of :func:`_checked` see (nothing more is measured), as problems, for the user to decide. Where the
    default ring cannot be characterised, up to three other rings are tried before the paper's design values."""
    findings: list = []
    if preparation != "fast":
        return _without_plan(chip, model=model, preparation=preparation, spectral_rounds=spectral_rounds)
    grid, cold, measured, check, since = _cold_and_model(chip, model, findings)
    for ring in _other_model_rings(chip, grid, cold) if measured is None else ():
        measured = _try_model(chip, grid, cold, findings, ring=ring)
        if measured is not None:
            findings.append(Finding("model", f"made on ring {ring} instead", rings=(ring,)))
            check = check_cold(chip, grid, cold, measured)
            break
    advice = "use --plan check or auto (bringup='check' or 'auto')"
    findings = [dataclasses.replace(f, advice=advice) if f.problem else f for f in findings]
    if measured is None:
        return _last_resort(chip, None, findings + list(check.unfixable))
    taken = (grid, cold, check.lambda0_nm)
    steps = _without_plan(
        chip, model=measured, preparation=preparation, spectral_rounds=spectral_rounds, cold=taken, since=since
    )
    told = [f for f in check.findings if f.problem] + list(check_alignment(steps.init, check.floor))
    told = [dataclasses.replace(f, advice=advice) for f in told]
    return dataclasses.replace(steps, findings=tuple(findings) + tuple(check.unfixable) + tuple(told))


def _other_model_rings(chip: Chip, grid, cold, n: int = 3) -> list:
    """Rings to characterise when the default one cannot be: of every row, the ring whose laser has the most room
    to the reddest dip blue of it (a ring whose resonance is far from its laser cannot reach it), best first."""
    from chil.control.model.spectra import find_dips

    lasers = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    out = []
    for i, s in enumerate(np.asarray(cold)):
        dips = np.sort(find_dips(grid, s))
        for j in range(chip.cols - 1, -1, -1):
            blue = dips[dips < lasers[j]]
            if blue.size:
                out.append((float(lasers[j] - blue[-1]), (i, j)))
                break
    gamma_reach = 0.5 * float(np.min(chip.limits.p_max_mA2)) * OneRingModel.paper().gamma_nm_per_mA2
    ok = sorted((abs(d - 0.5 * gamma_reach), r) for d, r in out if 0.05 < d)
    return [r for _, r in ok[:n]]


def _alignment_problems(chip: Chip, init: InitResult, floor, grid, cold, findings: list) -> list:
    """The initialisation's problems that call for a bring-up (:func:`check_alignment`); rings whose heater moves no
    dip of their row at all are hardware (a finding of their own, and no bring-up for them)."""
    from chil.control.bringup.heater_check import heaters_move_dips

    problems = list(check_alignment(init, floor))
    suspects = sorted({r for f in problems for r in f.rings})
    if not suspects:
        return []
    moved = heaters_move_dips(chip, suspects, grid=grid)
    dead = tuple(r for r, ok in moved.items() if not ok)
    if dead:
        findings.append(
            Finding(
                "initialisation",
                "its heater moved no dip of its row anywhere in the scan (open or stuck heater): a hardware fault",
                rings=dead,
                advice="check the heater's wiring and its source",
                level=PROBLEM,
            )
        )
    left = [dataclasses.replace(f, rings=tuple(r for r in f.rings if r not in dead)) for f in problems]
    left = [f for f in left if f.rings]
    if not left and dead:
        chip.set_controls(np.broadcast_to(init.p_mA2, chip.control_shape))  # back where the initialisation left it
    return left


def _bring_up(
    chip: Chip, *, model, prior, tune: bool, findings: list, how: str, fallback=None, cold=None, **up
) -> Steps:
    """The bring-up (:func:`chil.control.bringup.bring_up.bring_up`); where it fails, the preparation without a
    plan, and where that fails too, :func:`_last_resort`."""
    from chil.control.bringup.bring_up import bring_up

    try:
        done = bring_up(chip, model=model, prior=prior, tune=tune, cold=cold, **up)
        return Steps(model=done.model, init=done.init, plan=done.plan, how=how, findings=(*findings, *done.findings))
    except (RuntimeError, ValueError) as e:
        if not measurement_error(e):
            raise
        findings.append(_failed("bring-up", e, advice="the chip is prepared without a plan"))
    measured, preparation, rounds = fallback if fallback is not None else (model, "fast", 4)
    try:
        steps = _without_plan(
            chip, model=model if model is not None else measured, preparation=preparation, spectral_rounds=rounds
        )
        return dataclasses.replace(steps, how=how + " failed: " + steps.how, findings=tuple(findings))
    except (RuntimeError, ValueError) as e:
        if not measurement_error(e):
            raise
        findings.append(_failed("preparation without a plan", e))
    return _last_resort(chip, model if model is not None else measured, findings)


def _last_resort(chip: Chip, model, findings: list) -> Steps:
    """Nothing could be measured well enough: the given model (else the paper's design values) and every heater at
    0, so that programming runs and its result names what went wrong."""
    if model is None:
        model = OneRingModel.paper()
        findings.append(
            Finding("model", "no ring could be characterised: the paper's design values are used", level=PROBLEM)
        )
    chip.set_controls(np.zeros(chip.control_shape))
    empty = np.empty((0, 0))
    init = InitResult(
        p_mA2=np.zeros((chip.rows, chip.cols)),
        lambda0_nm=np.full((chip.rows, chip.cols), np.nan),
        chil=None,
        wavelength_nm=np.empty(0),
        spectra_cold=empty,
        spectra_aligned=empty,
        counters=Counters(),
    )
    findings.append(
        Finding(
            "initialisation",
            "not initialised: every heater at 0",
            advice="use --plan auto (bringup='auto'); check the light and the heaters",
            level=PROBLEM,
        )
    )
    return Steps(model=model, init=init, plan=None, how="failed", findings=tuple(findings))


def _without_plan(chip: Chip, *, model, preparation: str, spectral_rounds: int, cold=None, since=None) -> Steps:
    """The one-ring model (unless given) and the initialisation at the present channels.

    cold : (grid, spectra[, the resonances check_cold assigned]) of every row at zero current already taken (the
    fast and the tracked initialisation use them); since : (CPU seconds, counters) when the preparation began, if the
    model and the cold spectra were measured before this call (their cost is then counted from there).
    """
    c0, t0 = (chip.counters.snapshot(), time.process_time()) if since is None else (since[1], since[0])
    if preparation == "paper":
        model = build_model(chip) if model is None else model
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise(chip, model, spectral_rounds=spectral_rounds)
    elif uses_tracked_initialisation(chip):
        model = (
            build_model(chip, spectra=None if cold is None else cold[1], grid=None if cold is None else cold[0])
            if model is None
            else model
        )
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise_tracked(chip, model, rounds=spectral_rounds, cold=cold)
    else:
        grid, spectra = (_grid(chip), None) if cold is None else cold[:2]
        if spectra is None:
            _, spectra = zero_current_resonances(chip, grid)
        model = build_model(chip, spectra=spectra, grid=grid) if model is None else model
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise(
            chip,
            model,
            spectral_rounds=spectral_rounds,
            cold=(grid, spectra),
            record_aligned=False,
            check_by_reading=True,
        )
    if since is not None and len(since) > 2:  # the model was measured before this call
        t1, c1 = since[2], since[3]
    cost = {
        "model": t1 - t0,
        "init": time.process_time() - t1,
        "model_counters": c1.since(c0),
        "init_counters": chip.counters.since(c1),
    }
    return Steps(model=model, init=init, plan=None, how=preparation, cost=cost)
