"""Where the CPU time of preparing a bank goes (one-ring model + initialisation), today's and the prototype's.

Run:  OMP_NUM_THREADS=1 python -m tools.benchmarks.prepare_profile --rings 1024,65536 \
          --out docs/data/benchmarks/prepare_profile.json

Pipelines: ``before`` (main before issue 15: the paper's model procedure, 16 spectra, and the
initialisation of ``chil compare``: the paper's on paper-4x4, ``initialise_tracked`` on generated banks),
``today`` (the default model procedure, one cold sweep and readings, and the same initialisation) and
``prototype`` (tools/benchmarks/calibration_budget.py's tools/benchmarks/calibration_budget.py's (the
readings model on one cold sweep, one more sweep, the crosstalk fitted to it, the W = 0 alignment by
readings, on a twin that reads every row in one sweep). ``before`` and ``today`` use the twin's default
(one row per sweep). Each runs under cProfile; the record gives the
CPU time of the model and of the initialisation and the cumulative time spent in what they call: the
twin's spectra (``read_spectrum``/``read_spectra``: a resonance evaluation of the whole bank per sweep,
then the row transmissions on the scan grid) and readings (``measure``), dip finding
(``find_dips``, scipy's ``find_peaks`` per row), the alignment's method steps and health checks, and
the crosstalk fit. Cumulative times overlap (a reading inside the alignment counts in both).
"""

import argparse
import cProfile
import json
import pstats
import time

from chil.experiments.scale import SCALE_BANKS
from chil.records import atomic_write_json
from tools.benchmarks import command_line

#: (label, file suffix, function name) of the calls whose cumulative time is reported.
PARTS = (
    ("twin spectra", "twin/twin_chip.py", "read_spectrum"),
    ("twin spectra (multi-row)", "twin/twin_chip.py", "read_spectra"),
    ("twin readings", "twin/twin_chip.py", "measure"),
    ("dip finding", "control/model/spectra.py", "find_dips"),
    ("dip tracking", "control/bringup/initialise.py", "_track"),
    ("resonance assignment", "control/bringup/initialise.py", "assign_resonances"),
    ("W = 0 alignment (drive)", "control/driver.py", "drive"),
    ("paper rule steps", "control/methods/chil.py", "tell"),
    ("health checks", "control/monitor.py", "observe"),
    ("crosstalk fit", "control/methods/chil_fast/coupling.py", "fit_coupling"),
    ("tuning curve (readings model)", "control/model/tuning_curve.py", "tuning_curve"),
)


def _cumulative(stats: pstats.Stats) -> dict:
    out: dict = {}
    for (path, _, name), (_, _, _, cum, _) in stats.stats.items():  # type: ignore[attr-defined]
        for label, suffix, fn in PARTS:
            if name == fn and path.replace("\\", "/").endswith(suffix):
                out[label] = out.get(label, 0.0) + cum
    return out


def profile(label: str, fn) -> dict:
    prof = cProfile.Profile(timer=time.process_time)
    prof.enable()
    result = fn()
    prof.disable()
    stats = pstats.Stats(prof)
    return {"pipeline": label, **result, "parts_cpu_s": _cumulative(stats)}


def today(rows, cols, procedure="readings"):
    from chil.control.bringup.initialise import initialise, initialise_tracked
    from chil.control.model.build import build_model
    from chil.experiments.compare import compare_params
    from chil.twin import make_twin

    chip = make_twin(compare_params(rows, cols), seed=0)
    t0 = time.process_time()
    model = build_model(chip, procedure=procedure)
    t1 = time.process_time()
    init = initialise(chip, model) if rows <= 4 and cols <= 4 else initialise_tracked(chip, model)
    t2 = time.process_time()
    return _costs(chip, init, t0, t1, t2)


def before(rows, cols):
    """The preparation on main before issue 15: the paper's model procedure (16 spectra) and the same initialisation."""
    return today(rows, cols, procedure="paper")


def prototype(rows, cols):
    from chil.control.model.build import build_model, cold_spectra
    from chil.experiments.compare import compare_params
    from chil.twin import make_twin
    from tools.benchmarks.calibration_budget import prototype_initialise

    chip = make_twin(compare_params(rows, cols).with_overrides(spectrum_rows_per_sweep=4096), seed=0)
    t0 = time.process_time()
    spectra, grid = cold_spectra(chip)
    model = build_model(chip, spectra=spectra, grid=grid)
    t1 = time.process_time()
    init, _ = prototype_initialise(chip, model, spectra=spectra, grid=grid)
    t2 = time.process_time()
    return _costs(chip, init, t0, t1, t2)


def _costs(chip, init, t0: float, t1: float, t2: float) -> dict:
    """What one preparation cost: model and initialisation CPU (s, from process times t0 < t1 < t2), the chip's
    spectra, readings and lab time (s), and how well the initialisation placed the rings."""
    c = chip.counters
    return {
        "model_cpu_s": t1 - t0,
        "init_cpu_s": t2 - t1,
        "spectra": c.spectra,
        "readings": c.readings,
        "lab_time_s": c.lab_time_s,
        "init_bits": init.bits,
        "init_flagged_rings": len(init.flagged_rings),
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--rings", default="1024,65536")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from chil.control.model.spectra import find_dips

    find_dips([0.0, 1.0, 2.0], [1.0, 0.5, 1.0])  # import scipy.signal before timing anything
    records = []
    for n in (int(v) for v in args.rings.split(",")):
        r, c = SCALE_BANKS[n]
        for label, fn in (("before", before), ("today", today), ("prototype", prototype)):
            rec = {"rings": n, "rows": r, "cols": c, **profile(label, lambda fn=fn, r=r, c=c: fn(r, c))}
            print(json.dumps(rec), flush=True)
            records.append(rec)
            if args.out:
                atomic_write_json(
                    args.out,
                    {
                        "command": command_line("tools.benchmarks.prepare_profile", env="OMP_NUM_THREADS=1"),
                        "records": records,
                    },
                )
