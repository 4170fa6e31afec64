"""Lab time to 9 bits on paper-4x4: where the calibration's time goes, and a prototype that spends spectra, not time.

Run:  python -m tools.benchmarks.calibration_budget [--targets 8] [--out docs/data/benchmarks/calibration_budget.json]

Every pipeline characterises one chip (one-ring model), initialises it, then programs ``targets``
random targets one after the other from the initialisation (the default method, stopped at 9
measured bits; its verification reading included), through the chip interface only. Lab time
is the twin's clock with its documented instrument times (``chil params``: 0.5 s per spectrum
sweep, 10 ms settle per heater update, 1 ms per reading and averaged reading); the independent
chip (tests/independent_chip.py) has its own clock (1 s per sweep of every row, 20 ms settle, 2 ms
per reading). Pipelines:

* ``before``: main before issue 15: the paper's model procedure (16 spectra) and ``initialise``;
* ``readings-model``: today's default, ``build_model(procedure="readings")`` (one cold sweep, ~22
  readings) and ``initialise``;
* ``prototype``: the readings model, then the PROTOTYPE initialisation below, which reuses the
  model's cold sweep: P = (laser - lambda0) / gamma, ONE sweep at those controls, the crosstalk and
  the rings' tuning efficiencies fitted to the resonance shifts it shows (``chil.control.methods.chil_fast.coupling``),
  a coupled correction step, then the W = 0 alignment by readings (the paper's rule), and no
  aligned-spectra sweep at the end (a diagnostic, not needed to program);
* ``prototype+coupling``: the same, and the crosstalk the initialisation measured is handed to the
  default method (``StartHint.coupling``), so that its first step already compensates it;
* ``default``: what ``chil program`` runs now, :func:`chil.prepare` (one cold
  sweep for the model and the initialisation, readings instead of spectral rounds where a reading
  shows the rings near their lasers, no aligned-spectra sweep).

Each on the twin with one row per sweep (the paper's ASE + OSA, ``spectrum_rows_per_sweep=1``) and
with every row in one sweep (a swept laser and a multiport meter, ``spectrum_rows_per_sweep=4``), on
the independent chip, and (``--virtual-bench``) over PyVISA on the virtual bench of
examples/paper-bench.toml, where lab time is the wall time spent in interface calls. The prototype
lives here, not in ``chil.control.bringup.initialise`` (owned by the bring-up work); docs/performance.md lists
what the initialisation would have to change.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from chil import prepare
from chil.chip import Counters
from chil.control import program
from chil.control.bringup.initialise import InitResult, assign_resonances, initialise
from chil.control.driver import drive
from chil.control.method import Problem, StartHint
from chil.control.methods.chil import Chil
from chil.control.methods.chil_fast.chil_fast import ChilFast
from chil.control.methods.chil_fast.coupling import fit_coupling, gain_sums, ring_gains, solve_coupled
from chil.control.model.build import build_model, cold_spectra
from chil.control.model.lineshape import scan_grid
from chil.control.model.spectra import dip_widths_nm, find_dips
from chil.control.stop import StopRule
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.records import atomic_write_json
from chil.twin import make_twin, paper_4x4
from tools.benchmarks import command_line


def _resonances(grid, spectra, lasers) -> np.ndarray:
    rows = []
    for s in spectra:
        dips = find_dips(grid, s)
        rows.append(assign_resonances(dips, lasers, dip_widths_nm(grid, s, dips)))
    return np.stack(rows)


def prototype_initialise(chip, model, *, spectra, grid, max_iterations: int = 20, align: str = "chil"):
    """The prototype initialisation (module docstring): one sweep beyond the model's cold one, then readings.

    Returns (InitResult, the crosstalk fitted to the sweep's resonance shifts: a ``Coupling``)."""
    start = chip.counters.snapshot()
    lasers = chip.channel_wavelengths_nm
    gamma = model.gamma_nm_per_mA2
    lam0 = _resonances(grid, spectra, lasers)
    p1 = chip.limits.clip((lasers - lam0) / gamma)
    chip.set_controls(p1)
    lam1 = _resonances(grid, np.asarray(chip.read_spectra(grid)), lasers)
    # the resonance shifts of that one step: crosstalk and every ring's efficiency (nm/mA^2)
    pair = (p1, lam1 - lam0, np.full(p1.shape, 1.0 / (0.002 * model.gamma_nm_per_mA2 / model.g_max_per_mA2) ** 2))
    coupling = fit_coupling([pair], prior_gain=gamma)
    gains = ring_gains(*gain_sums(*pair, coupling), coupling, prior_mA2=1.0)
    p2 = chip.limits.clip(p1 + solve_coupled(lasers - lam1, gains, coupling, tol=1e-6))
    problem = Problem(target=np.zeros(chip.control_shape), model=model, limits=chip.limits, channels_nm=lasers)
    method = Chil() if align == "chil" else ChilFast()
    aligned = drive(chip, method, problem, p0_mA2=p2, stop_rule=StopRule(max_iterations=max_iterations, patience=6))
    chip.set_controls(aligned.p_mA2)
    return InitResult(
        p_mA2=aligned.p_mA2,
        lambda0_nm=lam0,
        chil=aligned,
        wavelength_nm=grid,
        spectra_cold=spectra,
        spectra_aligned=np.empty((0, grid.size)),
        counters=chip.counters.since(start),
    ), coupling


def _program_targets(chip, model, p_init, targets, true_weights, hint=None) -> dict:
    """Each target from the initialisation, stopped at 9 measured bits; per-target lab time and iterations."""
    times, iterations, readings, true = [], [], [], []
    for t in targets:
        c0 = chip.counters.snapshot()
        res = program(chip, t, model, p0_mA2=p_init, target_bits=9.0, hint=hint)
        c = chip.counters.since(c0)
        times.append(c.lab_time_s)
        readings.append(c.readings)
        iterations.append(int(res.iterations_to(9.0)))
        true.append(true_weights(res.p_mA2))
    return {
        "median_iterations_to_9bit": float(np.median(iterations)),
        "reached_9bit": float(np.mean(np.array(iterations) >= 0)),
        "median_lab_time_s": float(np.median(times)),
        "median_readings": float(np.median(readings)),
        "true_bits": float(bit_precision(np.stack(true), targets, axis=None)),
    }


def _part(c: Counters) -> dict:
    return {
        "spectra": c.spectra,
        "readings": c.readings,
        "control_updates": c.control_updates,
        "lab_time_s": c.lab_time_s,
    }


def run_pipeline(chip, pipeline: str, targets, true_weights) -> dict:
    if pipeline == "default":
        return _run_default(chip, targets, true_weights)
    c0 = chip.counters.snapshot()
    procedure = "paper" if pipeline == "before" else "readings"
    spectra, grid = (None, None)
    proto = pipeline.startswith("prototype")
    if proto:
        spectra, grid = cold_spectra(chip, scan_grid(chip.channel_wavelengths_nm))
    model = build_model(chip, procedure=procedure, spectra=spectra, grid=grid)
    c1 = chip.counters.snapshot()
    hint = None
    if proto:
        init, coupling = prototype_initialise(chip, model, spectra=spectra, grid=grid)
        if pipeline == "prototype+coupling":  # the initialisation's crosstalk handed to the first step
            hint = StartHint(coupling=coupling)
    else:
        init = initialise(chip, model)
    c2 = chip.counters.snapshot()
    prog = _program_targets(chip, model, init.p_mA2, targets, true_weights, hint=hint)
    out = {
        "pipeline": pipeline,
        "model": _part(c1.since(c0)),
        "init": _part(c2.since(c1)),
        "init_bits": float(init.bits),
        **prog,
    }
    out["total_lab_time_s"] = out["model"]["lab_time_s"] + out["init"]["lab_time_s"] + prog["median_lab_time_s"]
    return out


def _run_default(chip, targets, true_weights) -> dict:
    """What ``chil program`` runs: :func:`chil.prepare` (the fast preparation)."""
    session = prepare(chip)
    model, init, cost = session.model, session.init, session.cost
    if "model_counters" not in cost:  # brought up: identification, plan and initialisation are one part
        cost = {"model_counters": Counters(), "init_counters": session.calibration}
    prog = _program_targets(chip, model, init.p_mA2, targets, true_weights)
    out = {
        "pipeline": "default",
        "preparation": session.preparation,
        "model": _part(cost["model_counters"]),
        "init": _part(cost["init_counters"]),
        "init_bits": float(init.bits),
        **prog,
    }
    out["total_lab_time_s"] = out["model"]["lab_time_s"] + out["init"]["lab_time_s"] + prog["median_lab_time_s"]
    return out


def chips(seed: int):
    from tests.independent_chip import make_independent

    yield (
        "twin paper-4x4, 1 row per sweep (ASE + OSA)",
        lambda: make_twin(paper_4x4(spectrum_rows_per_sweep=1), seed=seed),
    )
    yield (
        "twin paper-4x4, every row per sweep (swept laser + multiport meter)",
        lambda: make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=seed),
    )
    yield "independent 4x4 (every row per sweep, 1 s)", lambda: make_independent(4, 4, seed=seed)


PIPELINES = ("before", "readings-model", "prototype", "prototype+coupling", "default")


def virtual_bench(seed: int, n_targets: int) -> list[dict]:
    """The pipelines over PyVISA on the virtual bench of examples/paper-bench.toml (lab time = wall time in
    interface calls, the bench file's settle and dwell times; emulators answer at once)."""
    from chil.bench import BenchChip, load_bench
    from chil.bench.server import VirtualBenchServer
    from chil.bench.virtual import VirtualBench, virtual_twin

    config = load_bench(Path(__file__).resolve().parents[2] / "examples" / "paper-bench.toml")
    out = []
    for pipeline in PIPELINES:
        vb = VirtualBench(config, virtual_twin(config, seed=seed))
        scratch = tempfile.TemporaryDirectory()  # the bench's own run record, not the working folder's
        record = str(Path(scratch.name) / "bench-run.json")
        with (
            scratch,
            VirtualBenchServer(vb) as server,
            BenchChip(config.with_addresses(server.addresses), record_path=record) as chip,
        ):
            targets = random_targets(np.random.default_rng([seed, 3]), (n_targets, chip.rows, chip.cols))
            rec = run_pipeline(chip, pipeline, targets, lambda p, vb=vb: vb.twin.true_weights())
        out.append({"chip": "virtual bench, examples/paper-bench.toml (laser sweep)", "seed": seed, **rec})
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=8)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--virtual-bench", action="store_true", help="also on the virtual bench (real wall time)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    records = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for name, make in chips(seed):
            for pipeline in PIPELINES:
                chip = make()
                targets = random_targets(np.random.default_rng([seed, 3]), (args.targets, chip.rows, chip.cols))
                rec = {"chip": name, "seed": seed, **run_pipeline(chip, pipeline, targets, chip.true_weights)}
                print(json.dumps(rec), flush=True)
                records.append(rec)
        if args.virtual_bench:
            for rec in virtual_bench(seed, args.targets):
                print(json.dumps(rec), flush=True)
                records.append(rec)
    if args.out:
        atomic_write_json(
            args.out,
            {
                "schema": "chil.calibration-budget/1",
                "targets": args.targets,
                "command": command_line("tools.benchmarks.calibration_budget"),
                "records": records,
            },
        )
