"""Fig. 2 of the paper on the twin: ChiL versus lookup tables, precision and convergence.

Blocks (each computed with its own seeded random streams and saved atomically in
``OUT/blocks`` so an interrupted run resumes where it stopped and gives the same result):

* ``two-ring``: Fig. 2c-d, the 2 rings of column 0 (a 2x1 sub-bank), a 10 x 10 grid of
  target pairs evenly spread over [0.05, 0.95], each programmed 5 times;
* ``size-RxC``: Fig. 2e-f, sub-banks 2x1, 2x2, 4x2, 4x4 of the same fabricated chip,
  100 random targets x 3; Fig. 2g-i use the 4x4 histories.

Every block runs the paper's ChiL rule (the figure's method), the default method
(chil-fast, for comparison) and the lookup table. Convergence is recorded on both
statistics (:mod:`chil.experiments.convergence`): the paper's (precision of the RMSE
averaged over the experiments, Fig. 2i) and the median per-trial iteration.

The one-ring model is built once on the full 4x4 chip and used unchanged for every
sub-bank; each sub-bank is initialised from a cold chip and gets its own k N lookup table.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from chil.control import DEFAULT_METHOD, program
from chil.control.bringup.initialise import initialise
from chil.control.methods.lut import build_lut
from chil.control.model.build import build_model
from chil.experiments.convergence import convergence_statistics
from chil.experiments.targets import TARGET_HIGH, TARGET_LOW, random_targets
from chil.metrics import bit_precision
from chil.progress import task
from chil.records import Checkpoint, atomic_write_json, to_jsonable
from chil.twin import TwinChip, make_twin
from chil.twin.params import paper_4x4, parse_param

__all__ = ["Fig2Config", "run_fig2", "SIZES", "PAPER"]

SIZES = ((2, 1), (2, 2), (4, 2), (4, 4))

#: The paper's reported values (main text, Fig. 2e and Table 1).
PAPER = {"chil_bits_2": 9.4, "lut_bits_2": 5.4, "lut_bits_16": 1.5, "chil_bits_16": 9.1, "iterations_to_9bit_16": 10}


@dataclass(frozen=True)
class Fig2Config:
    """Settings of ``chil reproduce fig2``: seed, targets per size, repeats, the two-ring grid."""

    seed: int = 0
    n_targets: int = 100
    repeats: int = 3
    grid: int = 10  # two-ring: grid x grid target pairs
    two_ring_repeats: int = 5
    k_lut: int = 50
    max_iterations: int = 50
    params: tuple = ()  # NAME=VALUE overrides

    @classmethod
    def quick(cls, seed: int = 0, params: tuple = ()) -> Fig2Config:
        return cls(seed=seed, n_targets=20, repeats=1, grid=5, two_ring_repeats=1, params=params)


def _rng(cfg: Fig2Config, *stream) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([cfg.seed, *stream]))


def _pooled_bits(w, t) -> float:
    return float(bit_precision(w, t, axis=None))


#: Methods of every block: the paper's rule, the default method, the lookup table (Supplementary 6).
METHODS = ("chil", DEFAULT_METHOD, "lut")


def _program_block(cfg: Fig2Config, bank, model, targets, stream: int) -> tuple[dict, dict]:
    """Initialise a (sub-)bank, build its LUT, run every method of ``METHODS`` on every target."""
    chip = TwinChip(bank, _rng(cfg, stream, 0))
    init = initialise(chip, model)
    lut = build_lut(chip, model, k=cfg.k_lut)
    arrays = {
        "targets": targets,
        "p_init": init.p_mA2,
        "lut_p": lut.p_mA2,
        "lut_w": lut.w,
        "aligned_spectra": init.spectra_aligned,
        "wavelength_nm": init.wavelength_nm,
        "lasers_nm": chip.channel_wavelengths_nm,
    }
    meta = {"rows": bank.shape[0], "cols": bank.shape[1], "n_trials": len(targets)}
    for q, method in enumerate(METHODS):
        trials = TwinChip(bank, _rng(cfg, stream, 1 + q), batch=len(targets))
        trials.start_clock_at(chip.counters.lab_time_s)
        trials.set_controls(np.broadcast_to(init.p_mA2, trials.control_shape))
        key = method.replace("-", "_")
        stats = {}
        if method == "lut":
            res = program(trials, targets, model, method="lut", calibration_data=lut)
        else:
            res = program(
                trials,
                targets,
                model,
                method=method,
                p0_mA2=np.broadcast_to(init.p_mA2, targets.shape),
                max_iterations=cfg.max_iterations,
            )
            arrays.update(
                {
                    f"{key}_history_p": res.history.p_mA2,
                    f"{key}_history_w": res.history.weights,
                    f"{key}_history_rmse": res.history.rmse,
                    f"{key}_iterations": res.iterations,
                }
            )
            stats = convergence_statistics(res)
        true_w = trials.true_weights(res.p_mA2)
        arrays[f"{key}_w"] = res.weights
        arrays[f"{key}_true_w"] = true_w
        meta[method] = {
            "bits": _pooled_bits(res.weights, targets),
            "true_bits": _pooled_bits(true_w, targets),
            "iterations_to_9bit": stats.get("iterations_to_9bit_median"),
            "iterations_to_9bit_mean_rmse": stats.get("iterations_to_9bit_mean_rmse"),
            "bits_mean_rmse": stats.get("bits_mean_rmse"),
            "iterations_median": float(np.median(res.iterations)),
            "readings_per_trial": res.counters.readings,
            "calibration_measurements": (init.counters.measurements if method != "lut" else lut.counters.measurements),
            "lab_time_s_per_trial": res.counters.lab_time_s,
            "outcome": res.outcome.name,
            "stop_reason": res.stop_reason.name,
            "message": res.message,
        }
    meta["init_measurements"] = init.counters.measurements
    return arrays, meta


def _two_ring_targets(cfg: Fig2Config) -> np.ndarray:
    g = np.linspace(TARGET_LOW, TARGET_HIGH, cfg.grid)
    pairs = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2, 1)
    return np.repeat(pairs, cfg.two_ring_repeats, axis=0)


def run_fig2(out, *, config: Fig2Config | None = None, resume: bool = False, progress=None) -> dict:
    """Run (or resume) every block, write the panels and ``OUT/fig2.json``; return the JSON dict."""
    cfg = config or Fig2Config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run_file = out / "run.json"
    run_meta = {"command": "reproduce fig2", "config": to_jsonable(asdict(cfg)), "schema": "chil.run/1"}
    if resume and run_file.is_file():
        import json

        previous = json.loads(run_file.read_text())
        if previous.get("config") != to_jsonable(run_meta["config"]):  # JSON holds tuples as lists
            raise ValueError(
                f"{run_file}: the folder holds a run with a different configuration; "
                "resume with the same options or use a new --out folder"
            )
    atomic_write_json(run_file, run_meta | {"complete": False})
    ckpt = Checkpoint(out / "blocks")
    params = paper_4x4(**dict(parse_param(p) for p in cfg.params))
    full_chip = make_twin(params, seed=cfg.seed)
    model = build_model(full_chip)
    jobs: list[tuple[str, int, int, Any, int]] = [("two-ring", 2, 1, lambda: _two_ring_targets(cfg), 1)]
    for q, (m, n) in enumerate(SIZES):
        jobs.append(
            (
                f"size-{m}x{n}",
                m,
                n,
                lambda m=m, n=n, q=q: np.repeat(
                    random_targets(_rng(cfg, 50 + q), (cfg.n_targets, m, n)), cfg.repeats, axis=0
                ),
                10 + q,
            )
        )
    blocks = {}
    with task("Fig. 2 blocks", total=len(jobs)) as t:
        for key, m, n, make_targets, stream in jobs:
            if progress:
                progress(key)
            if not (resume and ckpt.has(key)):
                ckpt.save(key, *_program_block(cfg, full_chip.bank.sub_bank(m, n), model, make_targets(), stream))
            blocks[key] = ckpt.load(key)
            t.advance(note=key)
    result = _assemble(cfg, model, blocks)
    from chil.experiments.figures.fig2_plots import write_panels

    result["panels"] = write_panels(out, blocks, result)
    atomic_write_json(out / "fig2.json", result)
    atomic_write_json(run_file, run_meta | {"complete": True})
    return result


def _assemble(cfg: Fig2Config, model, blocks) -> dict:
    records = []
    for m, n in SIZES:
        meta = blocks[f"size-{m}x{n}"][1]
        for method in METHODS:
            r = meta[method]
            records.append(
                {
                    "rows": m,
                    "cols": n,
                    "method": method,
                    "bits": r["bits"],
                    "true_bits": r["true_bits"],
                    "iterations_to_9bit": r["iterations_to_9bit"],
                    "iterations_to_9bit_mean_rmse": r["iterations_to_9bit_mean_rmse"],
                    "n_trials": meta["n_trials"],
                    "readings_per_trial": r["readings_per_trial"],
                    "calibration_measurements": r["calibration_measurements"],
                }
            )
    two = blocks["two-ring"][1]
    return {
        "records": records,
        "two_ring": {
            method: {k: two[method][k] for k in ("bits", "true_bits", "iterations_to_9bit")} for method in METHODS
        },
        "convergence_4x4": {method: blocks["size-4x4"][1][method]["bits_mean_rmse"] for method in METHODS[:2]},
        "model": {
            "ring": list(model.ring),
            "gamma_nm_per_mA2": model.gamma_nm_per_mA2,
            "g_min_per_mA2": model.g_min_per_mA2,
            "g_max_per_mA2": model.g_max_per_mA2,
        },
        "paper": PAPER,
        "config": asdict(cfg),
        "command": "chil reproduce fig2" + (" --quick" if cfg.n_targets < 100 else "") + f" --seed {cfg.seed}",
    }
