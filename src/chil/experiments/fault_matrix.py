"""The fault matrix of docs/reliability.md: every injected fault, what ChiL did, measured outcome.

Each scenario programs the same random targets on the paper-4x4 twin (one characterised and
initialised chip, batched trials) with one fault injected after initialisation, and records the
status, the flagged rings and the precision on the healthy rings (measured, and true from the
twin's noise-free weights). Scenarios are saved as :class:`chil.records.Checkpoint` blocks, so an
interrupted run resumes (``chil faults --out DIR --resume`` or ``chil resume DIR``).
"""

from __future__ import annotations

import collections
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from chil.control import DEFAULT_METHOD, program
from chil.experiments.pipeline import trial_chip
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.progress import task
from chil.records import Checkpoint, RunRecord, atomic_write_json, atomic_write_text, to_jsonable
from chil.session import prepare
from chil.twin import faults as F
from chil.twin import make_twin
from chil.twin.params import paper_4x4, parse_param

__all__ = ["FaultMatrixConfig", "SCENARIOS", "run_fault_matrix"]

COMMAND = "faults"


@dataclass(frozen=True)
class FaultMatrixConfig:
    """Settings of ``chil faults``: seed, random targets per scenario, iteration limit, twin overrides."""

    seed: int = 0
    n_targets: int = 50
    max_iterations: int = 30
    params: tuple = ()  # NAME=VALUE overrides of the paper-4x4 twin
    method: str = DEFAULT_METHOD  # the programming method under test (its health monitor is the driver's)


#: Onset of the faults that start during a run: after this many iterates of the method under test (the
#: bench-clock times come from the same run without the fault, so every method is hit at the same point of
#: its own convergence, whatever its averaging costs per iterate).
ONSET_ITERATE = {"coupling-loss": 2, "coupling-loss-late": 6, "temperature-jump": 2, "timeout": 3}


def _clock(prep, targets, cfg: FaultMatrixConfig, stream: int) -> list:
    """Lab time (s) after each iterate of the fault-free run of ``cfg.method`` on ``targets``."""
    chip = trial_chip(prep, len(targets), seed=cfg.seed + 100 * stream)
    times: list = []
    program(
        chip,
        targets,
        prep.model,
        method=cfg.method,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        max_iterations=cfg.max_iterations,
        callback=lambda state: times.append(chip.counters.lab_time_s),
    )
    return times


def _scenarios():
    """name -> (how it is injected, factory(params, onset_s, rng) -> fault or None); ``onset_s`` is the bench
    time at which a fault of ``ONSET_ITERATE`` starts (the trial chip's start time for the others)."""
    shape = (4, 4)
    return {
        "none": ("no fault (reference)", lambda p, t0, rng: None),
        "open-heater": (
            "`OpenHeater([(3, 0)])`: ring (3, 0) dissipates nothing",
            lambda p, t0, rng: F.OpenHeater([(3, 0)], shape=shape),
        ),
        "open-heater-shadow": (
            "`OpenHeater([(2, 3)])`: dead ring whose cold resonance sits near laser 2",
            lambda p, t0, rng: F.OpenHeater([(2, 3)], shape=shape),
        ),
        "stuck-heater": (
            "`StuckHeater([(2, 1)], p_mA2=30)`",
            lambda p, t0, rng: F.StuckHeater([(2, 1)], shape=shape, p_mA2=30.0),
        ),
        "saturation": (
            "`DetectorSaturation(rows=[3])` at 0.6 x the full-transmission power",
            lambda p, t0, rng: F.DetectorSaturation(max_mW=0.6 * p.channel_power_mW, rows=[3]),
        ),
        "nan-row": ("`BadReadings(rows=[0])`: row 0 always reads NaN", lambda p, t0, rng: F.BadReadings(rows=[0])),
        "inf-row": ("`BadReadings(rows=[2], value=inf)`", lambda p, t0, rng: F.BadReadings(rows=[2], value=np.inf)),
        "nan-intermittent": (
            "`BadReadings(rows=[1], probability=0.2)`",
            lambda p, t0, rng: F.BadReadings(rows=[1], probability=0.2, rng=rng),
        ),
        "laser-dropout": (
            "`LaserDropout(channels=[1], probability=0.2)`",
            lambda p, t0, rng: F.LaserDropout(channels=[1], probability=0.2, rng=rng),
        ),
        "coupling-loss": (
            "`CouplingLoss(loss_dB=3)` after the 2nd iterate",
            lambda p, t0, rng: F.CouplingLoss(loss_dB=3.0, start_s=t0),
        ),
        "coupling-loss-late": (
            "`CouplingLoss(loss_dB=3)` after the 6th iterate",
            lambda p, t0, rng: F.CouplingLoss(loss_dB=3.0, start_s=t0),
        ),
        "coupling-loss-at-start": (
            "`CouplingLoss(loss_dB=3)` before the first reading",
            lambda p, t0, rng: F.CouplingLoss(loss_dB=3.0, start_s=0.0),
        ),
        "temperature-jump": (
            "`TemperatureJump(jump_K=-30)` after the 2nd iterate",
            lambda p, t0, rng: F.TemperatureJump(jump_K=-30.0, start_s=t0),
        ),
        "timeout": (
            "`Timeout()` after the 3rd iterate",
            lambda p, t0, rng: F.Timeout(start_s=t0),
        ),
    }


SCENARIOS = tuple(_scenarios())


def _scenario(prep, targets, name: str, cfg: FaultMatrixConfig, stream: int) -> tuple[dict, dict]:
    how, factory = _scenarios()[name]
    onset = _clock(prep, targets, cfg, stream)[ONSET_ITERATE[name] - 1] + 1e-9 if name in ONSET_ITERATE else None
    chip = trial_chip(prep, len(targets), seed=cfg.seed + 100 * stream)
    t0 = chip.counters.lab_time_s if onset is None else onset
    fault = factory(chip.params, t0, np.random.default_rng([cfg.seed, stream]))
    if fault is not None:
        chip.faults.append(fault)
    res = program(
        chip,
        targets,
        prep.model,
        method=cfg.method,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        max_iterations=cfg.max_iterations,
    )
    healthy = res.healthy if res.healthy is not None else np.ones(targets.shape, bool)
    true_w = chip.true_weights()
    true_healthy = float(bit_precision(true_w[healthy], targets[healthy], axis=None)) if healthy.any() else None
    rings = collections.Counter(tuple(int(i) for i in k[1:]) for k in res.flagged_rings)
    reasons = collections.Counter(v.split(":")[0].split(";")[0] for v in res.flagged_rings.values())
    outcomes = collections.Counter(s.name for s in res.trial_outcome)
    meta = {
        "scenario": name,
        "injected": how,
        "fault": None if fault is None else fault.describe(),
        "outcome": res.outcome.name,
        "stop_reason": res.stop_reason.name,
        "trial_outcome": dict(outcomes),
        "bits": res.bits,
        "bits_healthy": res.bits_healthy,
        "true_bits_healthy": true_healthy,
        "healthy_fraction": float(healthy.mean()),
        "flagged_rings": {str(k): v for k, v in sorted(rings.items())},
        "flag_reasons": dict(reasons),
        "common_mode_trials": len({t for _, t, _, _ in res.common_mode}),
        "median_iterations": float(np.median(res.iterations)),
        "message_example": res.message[:400],
    }
    arrays = {"p_mA2": res.p_mA2, "weights": res.weights, "healthy": healthy, "true_weights": true_w}
    return arrays, meta


def run_fault_matrix(out, *, config: FaultMatrixConfig | None = None, resume: bool = False, progress=None) -> dict:
    """Run (or resume) every scenario; write ``OUT/fault_matrix.json`` and ``OUT/fault_matrix.md``."""
    cfg = config or FaultMatrixConfig()
    out = Path(out)
    run = RunRecord(out)
    if resume and run.path.is_file():
        if run.meta["config"] != to_jsonable(asdict(cfg)):
            raise ValueError(
                f"{run.path}: the folder holds a fault matrix with a different configuration; "
                "resume with the same options or use a new --out folder"
            )
    else:
        run = RunRecord.create(out, command=COMMAND, config=asdict(cfg), seed=cfg.seed)
    ckpt = Checkpoint(out / "blocks")
    params = paper_4x4(**dict(parse_param(p) for p in cfg.params))
    prep = prepare(make_twin(params, seed=cfg.seed), bringup="none", preparation="paper")
    targets = random_targets(np.random.default_rng([cfg.seed, 1]), (cfg.n_targets, 4, 4))
    rows = []
    with task("fault matrix", total=len(SCENARIOS)) as t:
        for stream, name in enumerate(SCENARIOS):
            if progress:
                progress(name)
            if not (resume and ckpt.has(name)):
                ckpt.save(name, *_scenario(prep, targets, name, cfg, stream))
            rows.append(ckpt.load(name)[1])
            run.update(scenarios_done=len(rows))
            t.advance(note=f"{name}: {rows[-1]['outcome']}")
    result = {"config": asdict(cfg), "model": prep.model.to_json(), "scenarios": rows}
    atomic_write_json(out / "fault_matrix.json", result)
    atomic_write_text(out / "fault_matrix.md", markdown_table(rows, cfg))
    run.finish(status="complete")
    return result


def _fmt(v) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.2f}"


def markdown_table(rows: list, cfg: FaultMatrixConfig) -> str:
    """The fault matrix as a Markdown table (one row per scenario), headed by the command that regenerates it."""
    lines = [
        f"Regenerate: `chil faults --out DIR --seed {cfg.seed} --targets {cfg.n_targets}`\n",
        "| scenario | injected | outcomes | measured bits (all) | measured bits (healthy) | true bits (healthy) "
        "| flagged rings (trials) | reasons | common-mode trials |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        flagged = ", ".join(f"{k}: {v}" for k, v in r["flagged_rings"].items()) or "none"
        reasons = ", ".join(f"{k} ({v})" for k, v in r["flag_reasons"].items()) or "-"
        statuses = ", ".join(f"{k} {v}" for k, v in r["trial_outcome"].items())
        lines.append(
            f"| {r['scenario']} | {r['injected']} | {statuses} | {_fmt(r['bits'])} | {_fmt(r['bits_healthy'])} "
            f"| {_fmt(r['true_bits_healthy'])} | {flagged} | {reasons} | {r['common_mode_trials']} |"
        )
    return "\n".join(lines) + "\n"
