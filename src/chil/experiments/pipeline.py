"""The standard pipeline on a twin: one-ring model -> initialisation -> programming trials.

Model building and initialisation run once per chip, on an unbatched twin; the trials
then run in lock-step on a batched twin that shares the same fabricated bank (same
chip, independent noise per trial), so a Monte-Carlo study over hundreds of targets
is a handful of vectorised evaluations per iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Counters
from chil.control import (
    DEFAULT_METHOD,
    InitResult,
    OneRingModel,
    build_lut,
    build_model,
    get_method,
    initialise,
    program,
)
from chil.control.bringup.plan.make_plan import ChannelPlan, apply_plan
from chil.control.bringup.preparation import prepare_chip
from chil.control.result import ProgramResult
from chil.metrics import bit_precision
from chil.twin import BankParams, TwinChip, make_twin

__all__ = [
    "Prepared",
    "prepare",
    "prepare_on",
    "trial_chip",
    "run_trials",
    "run_chil_trials",
    "run_lut_trials",
    "true_bits",
]


@dataclass
class Prepared:
    """A characterised, initialised twin: the starting point of every experiment."""

    chip: TwinChip  # or any Chip for prepare_on
    model: OneRingModel
    init: InitResult
    calibration: Counters  # model building + initialisation (+ identification and plan)
    plan: ChannelPlan | None = None  # the channel plan applied to the chip, if one was made or given


#: What ``prepare_on(plan=...)`` accepts besides a ChannelPlan or a plan file.
PLAN_MODES = ("none", "auto", "fixed")


def prepare(
    params: BankParams,
    *,
    seed: int = 0,
    model: OneRingModel | None = None,
    ambient=None,
    spectral_rounds: int = 4,
    plan=None,
    preparation: str = "paper",
) -> Prepared:
    """Fabricate (seed), build the one-ring model (unless given) and initialise from a cold chip: the
    reproduction pipeline, with the paper's preparation by default (``preparation``: see
    :mod:`chil.control.bringup.preparation`)."""
    chip = make_twin(params, seed=seed, ambient=ambient)
    return prepare_on(chip, model=model, spectral_rounds=spectral_rounds, plan=plan, preparation=preparation)


def prepare_on(
    chip,
    *,
    model: OneRingModel | None = None,
    spectral_rounds: int = 4,
    plan=None,
    preparation: str = "fast",
) -> Prepared:
    """Model (unless given) and initialisation on any Chip (twin or bench), through its interface only:
    what ``chil program`` runs before programming.

    preparation : "fast" (the default: one cold spectrum per row for the model and the
        initialisation, readings instead of spectra where a reading shows the rings near their
        lasers) or "paper" (Supplementary 4-5 as the paper's figures use them); see
        :mod:`chil.control.bringup.preparation`. Ignored with a plan (bring-up has its own).

    plan : None or "none" (initialise at the present channels, rings assigned to dips by the
        paper's procedure); "auto" (bring-up: identify every ring, choose and set the channel
        wavelengths, :func:`chil.control.bringup.bring_up.bring_up`); "fixed" (identify and plan at the present
        lasers); a :class:`ChannelPlan` or the path of a plan file written by ``chil plan`` (applied to
        the lasers, then every ring initialised from its identified resonance). Pass ``prepared.plan``
        to :func:`chil.control.program` so that the run reports the rings the plan ruled out.
    """
    start = chip.counters.snapshot()
    if isinstance(plan, str) and plan in PLAN_MODES:
        if plan != "none":
            from chil.control.bringup.bring_up import bring_up

            up = bring_up(chip, model=model, tune=plan == "auto")
            return Prepared(
                chip=chip, model=up.model, init=up.init, calibration=chip.counters.since(start), plan=up.plan
            )
        plan = None
    if plan is not None and not isinstance(plan, ChannelPlan):
        plan = ChannelPlan.load(plan)
    if plan is not None:
        from chil.control.bringup.bring_up import model_for_plan

        apply_plan(chip, plan)
        model = model_for_plan(chip, plan)[0] if model is None else model
    if plan is None:
        model, init, _ = prepare_chip(chip, model=model, preparation=preparation, spectral_rounds=spectral_rounds)
        return Prepared(chip=chip, model=model, init=init, calibration=chip.counters.since(start))
    model = build_model(chip) if model is None else model
    init = initialise(chip, model, spectral_rounds=spectral_rounds, plan=plan)
    return Prepared(chip=chip, model=model, init=init, calibration=chip.counters.since(start), plan=plan)


def trial_chip(prep: Prepared, batch: int, *, seed: int, ambient=None) -> TwinChip:
    """A batched twin on the same fabricated bank, controls at the initialisation point."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7919]))
    chip = TwinChip(prep.chip.bank, rng, batch=batch, ambient=ambient if ambient is not None else prep.chip.ambient)
    chip.start_clock_at(prep.chip.counters.lab_time_s)
    chip.set_controls(np.broadcast_to(prep.init.p_mA2, chip.control_shape))
    return chip


def run_trials(
    prep: Prepared,
    targets: np.ndarray,
    *,
    method: str = DEFAULT_METHOD,
    seed: int,
    ambient=None,
    calibration_data=None,
    **options,
) -> tuple[ProgramResult, TwinChip]:
    """Program every target of ``targets`` (B, rows, cols) with ``method`` from the initialisation controls.

    A calibrated method (a lookup table) is calibrated once, on the unbatched characterisation chip,
    unless ``calibration_data`` is given; model building and initialisation are reported as the
    calibration of the other methods.
    """
    spec = get_method(method)
    if spec.calibrate is not None and calibration_data is None:
        calibration_data = spec.calibrate(prep.chip, prep.model)
    chip = trial_chip(prep, len(targets), seed=seed, ambient=ambient)
    res = program(
        chip,
        targets,
        prep.model,
        method=method,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        calibration=None if spec.calibrate is not None else prep.calibration,
        calibration_data=calibration_data,
        plan=prep.plan,
        **options,
    )
    return res, chip


def run_chil_trials(prep: Prepared, targets: np.ndarray, *, seed: int, ambient=None, **options):
    """The paper's rule on every target (``run_trials(..., method="chil")``)."""
    return run_trials(prep, targets, method="chil", seed=seed, ambient=ambient, **options)


def run_lut_trials(prep: Prepared, targets: np.ndarray, *, seed: int, k: int = 50, lut=None, ambient=None):
    """LUT programming of every target (the table built once, on the unbatched chip, unless given)."""
    lut = build_lut(prep.chip, prep.model, k=k) if lut is None else lut
    return run_trials(prep, targets, method="lut", seed=seed, ambient=ambient, calibration_data=lut)


def true_bits(chip: TwinChip, result: ProgramResult) -> float:
    """Precision of the noise-free weights at the final controls (twin only), pooled over trials."""
    return float(bit_precision(chip.true_weights(result.p_mA2), result.target, axis=None))
