"""The steps of :func:`chil.prepare`: the one-ring model, the bring-up when a plan is asked for, and the
initialisation, in as few spectra as the chip needs.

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

import time
from dataclasses import dataclass, field

from chil.chip import Chip
from chil.control.bringup.initialise import InitResult, _grid, initialise, initialise_tracked, zero_current_resonances
from chil.control.bringup.plan.channel_plan import ChannelPlan
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel

__all__ = ["PREPARATIONS", "BRINGUPS", "Steps", "prepare_steps", "uses_tracked_initialisation"]

#: The preparations without a plan.
PREPARATIONS = ("fast", "paper")

#: The bring-ups :func:`prepare_steps` knows: none, identification and a plan at the present lasers, or with
#: the lasers tuned to the plan.
BRINGUPS = ("none", "fixed", "auto")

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
    prepared, and per part the CPU seconds of this process and the chip's counters (``cost``: "model",
    "init", "model_counters", "init_counters"; only for a preparation without a plan)."""

    model: OneRingModel
    init: InitResult
    plan: ChannelPlan | None
    how: str
    cost: dict = field(default_factory=dict)


def prepare_steps(
    chip: Chip, *, bringup="none", plan=None, model=None, preparation="fast", spectral_rounds: int = 4
) -> Steps:
    """The steps of :func:`chil.prepare` (see it for the arguments)."""
    if preparation not in PREPARATIONS:
        raise ValueError(f"unknown preparation {preparation!r}; allowed: {', '.join(PREPARATIONS)}")
    if bringup not in BRINGUPS:
        raise ValueError(f"unknown bring-up {bringup!r}; allowed: {', '.join(BRINGUPS)}")
    if plan is not None and bringup != "none":
        raise ValueError(f"give a channel plan or a bring-up ({bringup!r}) that makes one, not both")
    if bringup != "none":
        from chil.control.bringup.bring_up import bring_up

        up = bring_up(chip, model=model, tune=bringup == "auto")
        return Steps(model=up.model, init=up.init, plan=up.plan, how=f"bring-up {bringup}")
    if plan is None:
        return _without_plan(chip, model=model, preparation=preparation, spectral_rounds=spectral_rounds)
    if not isinstance(plan, ChannelPlan):
        plan = ChannelPlan.load(plan)
    from chil.control.bringup.bring_up import model_for_plan
    from chil.control.bringup.plan.make_plan import apply_plan

    apply_plan(chip, plan)
    model = model_for_plan(chip, plan)[0] if model is None else model
    init = initialise(chip, model, spectral_rounds=spectral_rounds, plan=plan)
    return Steps(model=model, init=init, plan=plan, how="plan file")


def _without_plan(chip: Chip, *, model, preparation: str, spectral_rounds: int) -> Steps:
    """The one-ring model (unless given) and the initialisation at the present channels."""
    c0 = chip.counters.snapshot()
    t0 = time.process_time()
    if preparation == "paper":
        model = build_model(chip) if model is None else model
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise(chip, model, spectral_rounds=spectral_rounds)
    elif uses_tracked_initialisation(chip):
        model = build_model(chip) if model is None else model
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise_tracked(chip, model, rounds=spectral_rounds)
    else:
        grid = _grid(chip)
        _, cold = zero_current_resonances(chip, grid)
        model = build_model(chip, spectra=cold, grid=grid) if model is None else model
        t1, c1 = time.process_time(), chip.counters.snapshot()
        init = initialise(
            chip,
            model,
            spectral_rounds=spectral_rounds,
            cold=(grid, cold),
            record_aligned=False,
            check_by_reading=True,
        )
    cost = {
        "model": t1 - t0,
        "init": time.process_time() - t1,
        "model_counters": c1.since(c0),
        "init_counters": chip.counters.since(c1),
    }
    return Steps(model=model, init=init, plan=None, how=preparation, cost=cost)
