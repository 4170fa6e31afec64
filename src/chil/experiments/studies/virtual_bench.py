"""The whole pipeline over PyVISA sockets on the virtual bench, for every example bench file.

Each bench file's instruments are served on 127.0.0.1 (``chil.bench.server.VirtualBenchServer``,
emulated on the twin named in its ``[virtual]`` table); ``BenchChip`` talks to them through
pymeasure and PyVISA (pyvisa-py) exactly as to real instruments. One-ring model,
initialisation, then the default method on random targets; lab time is the wall time spent
in interface calls (the emulators answer at once, so the bench file's settle and dwell times
are what it measures).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from chil.control import DEFAULT_METHOD
from chil.experiments.studies import Study
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.session import prepare

EXAMPLES = Path(__file__).resolve().parents[4] / "examples"


def _one_file(path: Path, *, targets: int, seed: int) -> dict:
    from chil.bench import BenchChip, load_bench
    from chil.bench.server import VirtualBenchServer
    from chil.bench.virtual import VirtualBench, virtual_twin

    config = load_bench(path)
    vb = VirtualBench(config, virtual_twin(config))
    t0 = time.perf_counter()
    scratch = tempfile.TemporaryDirectory()  # the bench's own run record: not the study's, not the working folder
    record = str(Path(scratch.name) / "bench-run.json")
    with (
        scratch,
        VirtualBenchServer(vb) as server,
        BenchChip(config.with_addresses(server.addresses), record_path=record) as chip,
    ):
        prep = prepare(chip)  # what `chil program --bench` runs first
        calibration = chip.counters.snapshot()
        trips0 = chip.message_stats()["total"]["queries"]
        goal = random_targets(np.random.default_rng([seed, 1]), (targets, config.rows, config.cols))
        measured, true, iterations = [], [], []
        for target in goal:
            res = prep.program(target)
            measured.append(res.weights)
            true.append(vb.twin.true_weights())
            iterations.append(int(res.iterations_to(9.0)))
        programming = chip.counters.since(calibration)
        trips = chip.message_stats()["total"]["queries"] - trips0
    return {
        "bench_file": path.name,
        "rings": config.rows * config.cols,
        "method": DEFAULT_METHOD,
        "bits": float(bit_precision(np.stack(measured), goal, axis=None)),
        "true_bits": float(bit_precision(np.stack(true), goal, axis=None)),
        "median_iterations_to_9bit": float(np.median(iterations)),
        "calibration_lab_time_s": calibration.lab_time_s,
        "programming_lab_time_s_per_target": programming.lab_time_s / targets,
        "scpi_round_trips_per_target": trips / targets,
        "wall_s": time.perf_counter() - t0,
        "limit_violations": len(vb.violations),
        "max_step_mA": vb.max_step_mA,
    }


def run(*, targets: int, seed: int, files: tuple) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    paths = sorted(EXAMPLES.glob("*.toml")) if not files else [EXAMPLES / f for f in files]
    return [_one_file(p, targets=targets, seed=seed) for p in paths]


STUDY = Study(
    "virtual-bench",
    "model, initialisation and the default method over PyVISA on the virtual bench, per example file",
    run,
    options={"targets": 3, "seed": 0, "files": ()},
    columns=(
        ("bench_file", "bench file", ""),
        ("rings", "rings", "d"),
        ("method", "method", ""),
        ("bits", "measured bits", ".2f"),
        ("true_bits", "true bits", ".2f"),
        ("median_iterations_to_9bit", "median iterations to 9 bit", "g"),
        ("calibration_lab_time_s", "calibration lab time (s)", ".2f"),
        ("programming_lab_time_s_per_target", "programming lab time per target (s)", ".2f"),
        ("scpi_round_trips_per_target", "SCPI round trips per target", ".0f"),
        ("limit_violations", "limit violations", "d"),
    ),
)
