"""The lookup-table baseline (Supplementary 6): k N readings, one shot, crosstalk-blind."""

import numpy as np

import catalogue
from chil.control import StopReason, program
from chil.control.methods.lut import build_lut
from chil.experiments.pipeline import run_lut_trials
from chil.experiments.targets import random_targets


def test_lut_uses_k_times_n_readings_and_ignores_crosstalk(paper_prepared):
    prep = paper_prepared
    lut = build_lut(catalogue.make("paper"), prep.model, k=50)  # same chip (seed), fresh bench
    assert lut.counters.readings == 50 * 16
    targets = random_targets(np.random.default_rng(5), (10, 4, 4))
    res, _ = run_lut_trials(prep, targets, seed=5, lut=lut)
    assert res.stop_reason is StopReason.ONE_SHOT and res.method == "lut"
    assert res.bits < 4.0  # crosstalk-blind: far worse than ChiL at 16 rings
    quiet = catalogue.prepared("paper-2x1")
    res2, _ = run_lut_trials(quiet, random_targets(np.random.default_rng(6), (10, 2, 1)), seed=6)
    assert res2.bits > res.bits + 2  # much better with 2 rings


def test_lut_programming_applies_its_table_once(paper_prepared):
    chip = catalogue.make("paper")
    lut = build_lut(chip, paper_prepared.model, k=10)
    res = program(chip, np.full((4, 4), 0.5), paper_prepared.model, method="lut", calibration_data=lut)
    assert res.counters.control_updates == 1 and res.counters.readings == 4
    assert res.calibration.readings == lut.counters.readings and not res.reached
