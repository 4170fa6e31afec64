"""Fig. 3: temperature robustness (paper section 3.2) and the sweep beyond the paper's range.

* (a) weight-current tuning curve of one ring at 22 degC and at +-2 degC, measured
  through the chip interface (the ring's own laser, every other heater off);
* (b) precision vs temperature offset: ChiL on the 4x4 bank with its one-ring model and
  initialisation from 22 degC, and a LUT built at 22 degC on a 2x1 bank;
* (c-d) recovery of a programmed 4x4 bank from a +2 degC and a -2 degC step;
* the same sweep to +-5 degC per preset, with the feasible fraction of the targets.

ChiL starts from the 22 degC initialisation currents in two ways: as they are
(``chil``, the paper's procedure), or after one drift compensation (``chil+realign``:
one spectrum per row, every resonance moved back onto its laser with the model's gamma,
two rounds; the model is not rebuilt). Records follow the ``fig3.json`` schema:
method, rows, cols, delta_T_C, bits, feasible_fraction (+ details).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from chil.control import program
from chil.control.feasibility import diagnose
from chil.control.methods.lut import build_lut
from chil.control.tracking.track import compensate_drift, correct, model_gradient, reference_dips
from chil.experiments.pipeline import run_lut_trials, trial_chip, twin_of
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.session import Session, prepare
from chil.twin import TwinChip, make_twin
from chil.twin.ambient import ConstantTemperature, StepTemperature
from chil.twin.params import paper_4x4
from chil.twin.presets import preset

__all__ = [
    "Fig3Config",
    "tuning_curves",
    "chil_at_offset",
    "lut_at_offset",
    "recovery",
    "run_fig3",
    "LUT_2X1",
    "CHIL_METHODS",
]

CHIL_METHODS = ("chil", "chil+realign")


def LUT_2X1(**overrides):
    """The paper's 2x1 LUT bank: the first column of two rows."""
    return paper_4x4(rows=2, cols=1, wavelengths_nm=(1542.2,), radius_um=(20.0,), **overrides)


@dataclass(frozen=True)
class Fig3Config:
    """Sizes of the Fig. 3 run (``quick`` shrinks every one of them)."""

    offsets_C: tuple = tuple(np.round(np.arange(-2.0, 2.01, 0.5), 2))
    n_targets: int = 100
    repeats: int = 3
    wide_offsets_C: tuple = tuple(float(v) for v in range(-5, 6))
    wide_presets: tuple = (("paper-4x4", 100), ("gen-8x8", 30), ("gen-16x16", 10))
    recovery_seeds: int = 20
    recovery_steps_C: tuple = (2.0, -2.0)
    seed: int = 0
    chil_options: tuple = ()  # (name, value) pairs passed to the paper's rule in the sweeps, e.g. (("health", False),)

    @classmethod
    def quick(cls, seed: int = 0, **kw) -> Fig3Config:
        return cls(
            offsets_C=(-2.0, -1.0, 0.0, 1.0, 2.0),
            n_targets=20,
            repeats=1,
            wide_offsets_C=(-5.0, -3.0, 3.0, 5.0),
            wide_presets=(("paper-4x4", 20),),
            recovery_seeds=5,
            seed=seed,
            **kw,
        )


# ---------------------------------------------------------------------------------------- (a)
def tuning_curves(
    prep: Session, *, offsets_C=(-2.0, 0.0, 2.0), ring=None, n_points: int = 121, n_average: int = 16, seed: int = 0
) -> dict:
    """Measured weight vs heater current (mA) of one ring at each offset (K = degC of offset)."""
    bank = twin_of(prep).bank
    ring = tuple(prep.model.ring) if ring is None else tuple(ring)
    i, j = ring
    i_max = float(np.sqrt(prep.chip.limits.p_max_mA2[i, j]))
    current = np.linspace(0.0, min(i_max, 8.0), n_points)
    x = np.zeros(bank.shape[1])
    x[j] = 1.0
    curves = {}
    for k, dT in enumerate(offsets_C):
        chip = TwinChip(bank, np.random.default_rng([seed, k]), ambient=ConstantTemperature(float(dT)))
        w = []
        for c in current:
            p = np.zeros(bank.shape)
            p[i, j] = c**2
            chip.set_controls(p)
            w.append(float(chip.measure(x, n_average=n_average)[i]))
        curves[float(dT)] = np.asarray(w)
    return {"ring": ring, "current_mA": current, "weights": curves}


# ---------------------------------------------------------------------------------------- (b)
def _start(chip: TwinChip, prep: Session, method: str) -> None:
    if method == "chil+realign":
        compensate_drift(chip, prep.model, chip.channel_wavelengths_nm)
    elif method != "chil":
        raise ValueError(f"unknown ChiL start {method!r}; allowed: {', '.join(CHIL_METHODS)}")


def chil_at_offset(prep: Session, targets, *, delta_T_C: float, method: str = "chil", seed: int = 0, **options) -> dict:
    """ChiL on every target at a constant offset, from the 22 degC model and initialisation."""
    chip = trial_chip(prep, len(targets), seed=seed, ambient=ConstantTemperature(float(delta_T_C)))
    start = chip.counters.snapshot()
    _start(chip, prep, method)
    res = program(chip, targets, prep.model, method="chil", **options)
    report = diagnose(res, prep.model, chip.limits)
    feasible = report.feasible
    bits_feasible = (
        float(bit_precision(res.weights[feasible], res.target[feasible], axis=None)) if np.any(feasible) else None
    )
    it9 = res.iterations_to(9.0)
    return {
        "method": method,
        "rows": chip.rows,
        "cols": chip.cols,
        "delta_T_C": float(delta_T_C),
        "bits": res.bits,
        "feasible_fraction": report.feasible_fraction,
        "bits_feasible": bits_feasible,
        "true_bits": float(bit_precision(chip.true_weights(), res.target, axis=None)),
        "median_trial_bits": float(np.median(res.bits_per_trial())),
        "median_iterations": float(np.median(res.iterations)),
        "reached_9bit_fraction": float(np.mean(it9 >= 0)),
        "infeasible_rings": report.counts(),
        "n_trials": len(targets),
        "lab_time_s": chip.counters.since(start).lab_time_s,
        "examples": [d.as_dict() for d in report.rings[:3]],
    }


def lut_at_offset(prep: Session, lut, targets, *, delta_T_C: float, seed: int = 0) -> dict:
    """LUT (built at 22 degC) applied at a constant offset."""
    res, chip = run_lut_trials(prep, targets, seed=seed, lut=lut, ambient=ConstantTemperature(float(delta_T_C)))
    report = diagnose(res, prep.model, chip.limits)
    return {
        "method": "lut",
        "rows": chip.rows,
        "cols": chip.cols,
        "delta_T_C": float(delta_T_C),
        "bits": res.bits,
        "feasible_fraction": report.feasible_fraction,
        "true_bits": float(bit_precision(chip.true_weights(), res.target, axis=None)),
        "median_trial_bits": float(np.median(res.bits_per_trial())),
        "n_trials": len(targets),
        "lut_readings": lut.counters.readings,
    }


# ---------------------------------------------------------------------------------------- (c-d)
def recovery(
    *,
    step_C: float,
    n_seeds: int,
    first_seed: int = 0,
    params=None,
    max_steps: int = 20,
    eta: float = 0.8,
    rounds: int = 2,
) -> dict:
    """Program a target at 22 degC, step the temperature, and recover; one chip per seed.

    Seeds first_seed, first_seed + 1, ... until ``n_seeds`` chips were prepared (a seed whose
    one-ring model or initialisation fails is listed in ``skipped_seeds`` with the reason).
    Recovery = drift compensation (``rounds`` spectra rounds) + ChiL warm-started with the
    model's slope at the target, on the branch the compensation chose for each ring (a ring
    that cannot go back on its own branch is mirrored onto the other). ``updates_to_9bit``
    counts every heater update after the step, compensation included (-1: never reached
    within ``max_steps``); the median counts those as never. ``infeasible_rings`` lists, per
    seed, the rings the feasibility check found out of reach after the step, with the reason
    (``infeasible_seeds``: the seeds with at least one).
    """
    params = paper_4x4() if params is None else params
    out: dict[str, Any] = {
        "step_C": float(step_C),
        "seeds": [],
        "updates_to_9bit": [],
        "chil_iterations_to_9bit": [],
        "lab_time_to_9bit_s": [],
        "bits_before_step": [],
        "bits_after_step": [],
        "bits_final": [],
        "histories": [],
        "mirrored_rings": [],
        "infeasible_rings": [],
        "skipped_seeds": {},
    }
    s = first_seed - 1
    while len(out["seeds"]) < n_seeds and s < first_seed + 3 * n_seeds:
        s += 1
        try:
            prep = prepare(make_twin(params, seed=int(s)), bringup="none", preparation="paper")
        except RuntimeError as e:
            out["skipped_seeds"][int(s)] = str(e)
            continue
        target = random_targets(np.random.default_rng([int(s), 3]), (params.rows, params.cols))
        chip = trial_chip(prep, 1, seed=int(s))
        res = program(chip, target[None], prep.model, method="chil")
        chip.set_controls(res.p_mA2)
        ref = reference_dips(chip)
        t_step = chip.counters.lab_time_s + 1e-3
        chip.ambient = StepTemperature(after_K=float(step_C), at_s=t_step)
        chip.advance(2e-3)
        w_after = chip.true_weights()
        start = chip.counters.snapshot()
        comp = compensate_drift(chip, prep.model, ref, rounds=rounds)
        grad = model_gradient(prep.model, target[None], sign=comp["branch_sign"])
        c = correct(
            chip,
            target[None],
            prep.model,
            method="chil",
            grad=grad,
            max_steps=max_steps,
            stop_bits=None,
            eta=eta,
            patience=max_steps,
        )
        r = c.result
        report = diagnose(r, prep.model, chip.limits)
        it = int(r.iterations_to(9.0)[0])
        # lab time to 9 bit: compensation + the ChiL iterations up to the first 9-bit reading
        per_iter = r.counters.lab_time_s / max(len(r.history), 1)  # mean cost of one ChiL iteration
        comp_time = chip.counters.since(start).lab_time_s - r.counters.lab_time_s
        out["seeds"].append(int(s))
        out["updates_to_9bit"].append(it + rounds if it >= 0 else -1)
        out["chil_iterations_to_9bit"].append(it)
        out["lab_time_to_9bit_s"].append(comp_time + (it + 1) * per_iter if it >= 0 else None)
        out["bits_before_step"].append(res.bits)
        out["bits_after_step"].append(float(bit_precision(w_after, target[None], axis=None)))
        out["bits_final"].append(r.bits)
        out["histories"].append(r.history.bits[:, 0].tolist())
        out["mirrored_rings"].append(int(np.sum(comp["mirrored"])))
        out["infeasible_rings"].append([d.as_dict() for d in report.rings])
    ok = [u for u in out["updates_to_9bit"] if u >= 0]
    never = np.where(np.asarray(out["updates_to_9bit"]) < 0, np.inf, out["updates_to_9bit"])  # never reached: +inf
    med = float(np.median(never)) if len(never) else np.inf
    out["median_updates_to_9bit"] = med if np.isfinite(med) else None
    out["reached_fraction"] = len(ok) / len(out["seeds"])
    out["infeasible_seeds"] = [
        s
        for s, rings in zip(out["seeds"], out["infeasible_rings"], strict=False)
        if any(d["reason"] != "NOT_CONVERGED" for d in rings)
    ]
    times = [t for t in out["lab_time_to_9bit_s"] if t is not None]
    out["median_lab_time_to_9bit_s"] = float(np.median(times)) if times else None
    return out


# ---------------------------------------------------------------------------------------- run
def run_fig3(cfg: Fig3Config, *, log=print) -> dict:
    """Every Fig. 3 experiment; returns the JSON-ready record (figures drawn by the caller)."""
    rng = np.random.default_rng([cfg.seed, 33])
    prep = prepare(make_twin(paper_4x4(), seed=cfg.seed), bringup="none", preparation="paper")
    prep_lut = prepare(make_twin(LUT_2X1(), seed=cfg.seed), bringup="none", preparation="paper")
    lut = build_lut(prep_lut.chip, prep_lut.model, k=50)
    t44 = np.tile(random_targets(rng, (cfg.n_targets, 4, 4)), (cfg.repeats, 1, 1))
    t21 = np.tile(random_targets(rng, (cfg.n_targets, 2, 1)), (cfg.repeats, 1, 1))
    records = []
    for k, dT in enumerate(cfg.offsets_C):
        for method in CHIL_METHODS:
            records.append(
                dict(
                    chil_at_offset(prep, t44, delta_T_C=dT, method=method, seed=cfg.seed + k, **dict(cfg.chil_options)),
                    sweep="paper",
                    preset="paper-4x4",
                )
            )
        records.append(
            dict(lut_at_offset(prep_lut, lut, t21, delta_T_C=dT, seed=cfg.seed + k), sweep="paper", preset="paper-2x1")
        )
        log(f"offset {dT:+.1f} degC: " + ", ".join(f"{r['method']} {r['bits']:.2f} bit" for r in records[-3:]))
    for name, n in cfg.wide_presets:
        p = preset(name)
        wp = prep if name == "paper-4x4" else prepare(make_twin(p, seed=cfg.seed), bringup="none", preparation="paper")
        targets = random_targets(rng, (n, p.rows, p.cols))
        for k, dT in enumerate(cfg.wide_offsets_C):
            for method in CHIL_METHODS:
                r = chil_at_offset(
                    wp, targets, delta_T_C=dT, method=method, seed=cfg.seed + 100 + k, **dict(cfg.chil_options)
                )
                records.append(dict(r, sweep="wide", preset=name))
            log(
                f"{name} {dT:+.1f} degC: "
                + ", ".join(
                    f"{r['method']} {r['bits']:.2f} bit, feasible {r['feasible_fraction']:.2f}" for r in records[-2:]
                )
            )
    rec = [recovery(step_C=s, n_seeds=cfg.recovery_seeds, first_seed=cfg.seed) for s in cfg.recovery_steps_C]
    for r in rec:
        log(
            f"recovery from {r['step_C']:+.1f} degC: median {r['median_updates_to_9bit']} heater updates to 9 bit "
            f"({r['reached_fraction']:.2f} of seeds reached 9 bit; target out of reach after the step: seeds "
            f"{r['infeasible_seeds']}; skipped seeds: {sorted(r['skipped_seeds'])})"
        )
    curves = tuning_curves(prep, seed=cfg.seed)
    return {
        "config": {**cfg.__dict__, "chil_options": dict(cfg.chil_options)},
        "records": records,
        "recovery": rec,
        "feasible_range": feasible_range(records),
        "tuning_curves": curves,
        "model": prep.model.to_json(),
    }


def feasible_range(records, *, min_fraction: float = 1.0) -> dict:
    """Per preset: the offsets (degC) at which every target was feasible (by the realigned ChiL runs)."""
    out: dict[str, Any] = {}
    for r in records:
        if r.get("sweep") != "wide" or r["method"] != "chil+realign":
            continue
        out.setdefault(r["preset"], []).append((r["delta_T_C"], r["feasible_fraction"]))
    res = {}
    for name, pts in out.items():
        ok = [t for t, f in sorted(pts) if f >= min_fraction]
        res[name] = {"all_feasible_C": [min(ok), max(ok)] if ok else None, "fractions": dict(sorted(pts))}
    return res


# ---------------------------------------------------------------------------------------- figures
