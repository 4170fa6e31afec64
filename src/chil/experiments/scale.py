"""Compute cost and precision of programming at scale, against ring count.

``iteration_cost``: one iteration is what the bench loop does: apply the controls, read the
weights with identity inputs (``cols`` readings, each a full noisy evaluation of the bank on
the twin, crosstalk included), the health monitor's check, and one step of a programming
method. The twin's share (the readings) and the controller's share (monitor + method) are
timed apart: on a bench the readings are the instrument's, not the computer's. Above
``chil.twin.layout.DENSE_CROSSTALK_MAX_RINGS`` rings the twin applies crosstalk with the
O(N log N) :class:`chil.physics.crosstalk_ops.GridCrosstalk`, so no N x N array exists; the
controller's crosstalk operator (:mod:`chil.control.methods.chil_fast.coupling`) is O(N log N) too. Memory is
the peak of Python allocations during one iteration (``tracemalloc``), plus the size of the
fabricated bank's arrays.

``scale_precision``: the paper's rule, the line-shape method and the default method on a
generated bank (``compare.compare_params``) from a cold chip, with the cost of preparing it.
"""

from __future__ import annotations

import re
import time
import tracemalloc

import numpy as np

from chil.control import DEFAULT_METHOD, get_method
from chil.control.method import Problem
from chil.control.model.one_ring import OneRingModel
from chil.control.monitor import HealthConfig, HealthMonitor
from chil.control.weights import read_weights
from chil.metrics import bit_precision
from chil.physics.crosstalk_ops import floor_heating_factor
from chil.twin import generated_bank, make_twin

__all__ = ["iteration_cost", "scale_precision", "scale_precision_planned", "SCALE_BANKS", "SCALE_METHODS"]

#: Banks of the scale study: rings -> (rows, cols). 65 536 rings = 4096 rows of the 16-channel plan.
SCALE_BANKS = {16: (4, 4), 1024: (64, 16), 8192: (512, 16), 65536: (4096, 16)}

#: Methods of the scale study: the paper's rule, the line-shape method (the default before the crosstalk
#: Jacobian) and the default method.
SCALE_METHODS = ("chil", "chil-lineshape", DEFAULT_METHOD)


def _start_controls(rng, rows, cols, params) -> np.ndarray:
    """Random controls of a programmed bank (5-25 mA^2), scaled into the heater budget."""
    budget = params.total_power_budget_mW / (rows * cols * 25 * params.heater_resistance_ohm * 1e-3)
    return rng.uniform(5.0, 25.0, (rows, cols)) * min(1.0, budget)


def iteration_cost(
    rows: int, cols: int, *, seed: int = 0, repeats: int = 3, method: str = DEFAULT_METHOD, **overrides
) -> dict:
    """CPU and wall time of one iteration of ``method`` (median of ``repeats`` after two warm-up
    iterations), split into the twin's readings and the controller (monitor + method), and the peak
    memory of one more iteration."""
    params = generated_bank(rows=rows, cols=cols, **overrides)
    t0 = time.process_time()
    chip = make_twin(params, seed=seed)
    build_cpu = time.process_time() - t0
    rng = np.random.default_rng(seed)
    target = rng.uniform(0.05, 0.95, (rows, cols))
    model = OneRingModel.paper()
    m = get_method(method).make()
    problem = Problem(target=target, model=model, limits=chip.limits, channels_nm=chip.channel_wavelengths_nm)
    monitor = HealthMonitor(HealthConfig(), g_min_per_mA2=model.g_min_per_mA2, limits=chip.limits, target=target)
    p = _start_controls(rng, rows, cols, params)
    state, ms = m.init(problem, p), monitor.init(p)
    walls, twin_cpu, ctrl_cpu, peak = [], [], [], 0
    for r in range(repeats + 3):
        last = r == repeats + 2
        if last:
            tracemalloc.start()
        w0, c0 = time.perf_counter(), time.process_time()
        ask = m.ask(problem, state)
        chip.set_controls(ask.p_mA2)
        w = read_weights(chip, n_average=ask.n_average)
        c1 = time.process_time()
        obs = monitor.observe(ms, ask.p_mA2, w, active=np.ones((), bool), expected=ask.expected)
        ms = obs.state
        state = m.tell(problem, state, ask.p_mA2, np.where(obs.usable, obs.weights, np.nan))
        c2 = time.process_time()
        if last:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        elif r >= 2:  # the first two iterations have no crosstalk fit yet
            walls.append(time.perf_counter() - w0)
            twin_cpu.append(c1 - c0)
            ctrl_cpu.append(c2 - c1)
    bank = chip.bank
    fields = ("lambda0_nm", "fsr_nm", "r1", "r2", "a", "gamma_nm_per_mA2", "dlambda_dT_nm_per_K", "positions_um")
    bank_bytes = sum(np.asarray(getattr(bank, f)).nbytes for f in fields)
    xt = type(bank.crosstalk).__name__
    info = {
        "rings": rows * cols,
        "rows": rows,
        "cols": cols,
        "method": method,
        "crosstalk": xt,
        "iteration_wall_s": float(np.median(walls)),
        "twin_cpu_s": float(np.median(twin_cpu)),
        "controller_cpu_s": float(np.median(ctrl_cpu)),
        "iteration_cpu_s": float(np.median(np.add(twin_cpu, ctrl_cpu))),
        "iteration_peak_MB": peak / 1e6,
        "bank_MB": bank_bytes / 1e6,
        "build_cpu_s": build_cpu,
    }
    if xt == "GridCrosstalk":
        info["floor_heating"] = floor_heating_factor(bank.crosstalk)
    return info


def scale_precision(rows: int, cols: int, *, trials: int = 2, seed: int = 0, methods=SCALE_METHODS) -> dict:
    """``methods`` on a generated rows x cols bank (``compare.compare_params``), from a cold chip.

    Returns measured and true bits, median iterations to 9 bits, calibration cost and CPU time
    (model and initialisation apart), and the true bits over the rings the initialisation aligned
    (rings it flagged excluded).
    """
    from chil.experiments.compare import compare_params
    from chil.experiments.pipeline import run_trials, true_bits
    from chil.experiments.targets import random_targets
    from chil.session import prepare

    t0 = time.process_time()
    prep = prepare(make_twin(compare_params(rows, cols), seed=seed))  # as `chil program` prepares a cold chip
    cpu = prep.cost
    out = {
        "rings": rows * cols,
        "rows": rows,
        "cols": cols,
        "trials": trials,
        "calibration_measurements": prep.calibration.measurements,
        "calibration_spectra": prep.calibration.spectra,
        "calibration_readings": prep.calibration.readings,
        "calibration_lab_time_s": prep.calibration.lab_time_s,
        "prepare_cpu_s": time.process_time() - t0,
        "preparation": prep.preparation,
        "model_cpu_s": cpu.get("model"),  # apart only without a bring-up
        "init_cpu_s": cpu.get("init"),
        "init_bits": prep.init.bits,
    }
    targets = random_targets(np.random.default_rng([seed, 1]), (trials, rows, cols))
    # rings the initialisation could not align (flagged through the chip interface): a bench would map them out
    usable = np.ones((rows, cols), bool)
    for ring in prep.init.flagged_rings:
        usable[tuple(ring[-2:])] = False
    out["init_flagged_rings"] = int((~usable).sum())
    for name in methods:
        t0 = time.process_time()
        res, chip = run_trials(prep, targets, method=name, seed=seed + 1, target_bits=9.0)
        it9 = np.atleast_1d(res.iterations_to(9.0))
        out[name] = {
            "bits": res.bits,
            "true_bits": true_bits(chip, res),
            "median_iterations_to_9bit": float(np.median(it9[it9 >= 0])) if np.any(it9 >= 0) else None,
            "reached_9bit": float(np.mean(it9 >= 0)),
            "median_iterations": float(np.median(res.iterations)),
            "bits_per_iteration": [float(b) for b in np.median(res.history.bits, axis=-1)],
            "readings": res.counters.readings,
            "lab_time_s": res.counters.lab_time_s,
            "cpu_s": time.process_time() - t0,
            "true_bits_usable_rings": float(
                bit_precision(chip.true_weights(res.p_mA2)[..., usable], res.target[..., usable], axis=None)
            ),
        }
    return out


def scale_precision_planned(
    rows: int, cols: int, *, trials: int = 4, seed: int = 0, method: str = DEFAULT_METHOD, **overrides
) -> dict:
    """``method`` on a generated rows x cols bank brought up with a channel plan, as ``chil program --plan
    auto`` does (:func:`chil.prepare` with ``bringup="auto"``): identification, plan, lasers set, initialisation.

    Returns the bring-up's cost (CPU, spectra, lab time), the plan (feasible, the number of rings it ruled
    out and why), and per trial the pooled true precision over every ring and over the rings the plan kept
    (``true_bits_per_trial`` / ``true_bits_planned_per_trial``). ``overrides``: generator parameters on top
    of ``compare.compare_params``.
    """
    from chil.experiments.compare import compare_params
    from chil.experiments.pipeline import run_trials
    from chil.experiments.targets import random_targets
    from chil.session import prepare

    chip = make_twin(compare_params(rows, cols).with_overrides(**overrides), seed=seed)
    t0 = time.process_time()
    prep = prepare(chip, bringup="auto")
    prepare_cpu = time.process_time() - t0
    plan = prep.plan
    assert plan is not None  # bring-up always makes a plan
    kept = np.asarray(plan.reachable, bool)
    reasons: dict[str, int] = {}
    for r in plan.feasibility().unreachable:
        key = re.sub(r"-?\d+(\.\d+)?", "#", r.reason.split(";")[0])  # one kind of reason, numbers left out
        reasons[key] = reasons.get(key, 0) + 1
    targets = random_targets(np.random.default_rng([seed, 1]), (trials, rows, cols))
    t0 = time.process_time()
    res, trial_chip = run_trials(prep, targets, method=method, seed=seed + 1, target_bits=9.0)
    true_w = trial_chip.true_weights(res.p_mA2)
    it9 = np.atleast_1d(res.iterations_to(9.0))
    return {
        "rings": rows * cols,
        "rows": rows,
        "cols": cols,
        "trials": trials,
        "method": method,
        "prepare_cpu_s": prepare_cpu,
        "calibration_spectra": prep.calibration.spectra,
        "calibration_lab_time_s": prep.calibration.lab_time_s,
        "plan_feasible": plan.feasible,
        "plan_unreachable_rings": int((~kept).sum()),
        "plan_unreachable_reasons": reasons,
        "plan_unreachable_first": [list(r) for r in plan.unreachable_rings()[:20]],
        "init_flagged_rings": len(prep.init.flagged_rings),
        "outcome": [s.name for s in res.trial_outcome],
        "bits_measured": res.bits,
        "true_bits_per_trial": [float(bit_precision(w, t, axis=None)) for w, t in zip(true_w, targets, strict=True)],
        "true_bits_planned_per_trial": [
            float(bit_precision(w[kept], t[kept], axis=None)) for w, t in zip(true_w, targets, strict=True)
        ],
        "median_iterations_to_9bit": float(np.median(it9[it9 >= 0])) if np.any(it9 >= 0) else None,
        "median_iterations": float(np.median(res.iterations)),
        "program_cpu_s": time.process_time() - t0,
    }
