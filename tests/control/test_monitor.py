"""Fault injection on the twin and what ChiL does about it (docs/reliability.md)."""

import numpy as np
import pytest

import catalogue
from chil.control import program
from chil.control.result import Outcome, StopReason
from chil.experiments.pipeline import trial_chip
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.twin import faults as F

SHAPE = (4, 4)
METHOD = "chil-fast"


def _run(prep, fault, *, n=8, seed=3, method=METHOD, **options):
    targets = random_targets(np.random.default_rng(seed), (n,) + SHAPE)
    chip = trial_chip(prep, n, seed=seed)
    if fault is not None:
        chip.faults.append(fault)
    res = program(
        chip, targets, prep.model, method=method, p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape), **options
    )
    return res, chip, targets


def _time_at(prep, iteration, **options):
    """Lab time (s) of the chip clock when the fault-free run (same targets, seeds, method) has measured
    ``iteration`` iterates: a fault starting then hits that run at that point, whatever the method's
    averaging costs per iterate."""
    times = []

    def clock(state):
        times.append(clock.chip.counters.lab_time_s)

    targets = random_targets(np.random.default_rng(3), (8,) + SHAPE)
    clock.chip = trial_chip(prep, 8, seed=3)
    program(
        clock.chip,
        targets,
        prep.model,
        method=METHOD,
        p0_mA2=np.broadcast_to(prep.init.p_mA2, targets.shape),
        callback=clock,
        **options,
    )
    return times[iteration - 1]


def _iteration_s(prep):
    p = prep.chip.params
    return p.settle_time_s + p.cols * p.integration_time_s * p.n_average


def _rings(res, ring):
    return [k for k in res.flagged_rings if k[1:] == ring]


def test_open_heater_dissipates_nothing(paper_prepared):
    chip = trial_chip(paper_prepared, 2, seed=0)
    chip.faults.append(F.OpenHeater([(1, 2)], shape=SHAPE))
    assert np.all(chip.applied_controls()[:, 1, 2] == 0)
    assert np.all(chip.applied_controls()[:, 0, 0] == chip.controls()[:, 0, 0])


def test_dead_heater_other_rings_reach_9_bits_and_dead_ring_is_named(paper_prepared):
    dead = (3, 0)
    res, chip, targets = _run(paper_prepared, F.OpenHeater([dead], shape=SHAPE), n=10)
    others = np.ones(SHAPE, bool)
    others[dead] = False
    assert bit_precision(res.weights[:, others], targets[:, others], axis=None) >= 9.0
    assert bit_precision(chip.true_weights()[:, others], targets[:, others], axis=None) >= 9.0
    assert len(_rings(res, dead)) == 10  # named in every trial
    assert sum("no response" in res.flagged_rings[k] for k in _rings(res, dead)) >= 8
    assert res.outcome is Outcome.FAULT and str((0,) + dead) in res.message
    assert not np.any(res.healthy[:, 3, 0]) and res.bits_healthy >= 9.0


def test_dead_ring_shadowing_its_neighbour_does_not_derail_the_rest():
    """Ring (2, 3) of the fault matrix's chip sits at its zero-current resonance on laser 2: dead, it
    shadows channel 2 of row 2, so ring (2, 2) cannot reach high targets (optics). The other rows keep
    converging (the default method holds a ring whose channel another dip shadows, and leaves the
    readings of a ring that did not respond to its heater out of its crosstalk fit), and the dead ring
    is named in every trial."""
    prep = catalogue.prepared("paper-s0")
    dead = (2, 3)
    res, chip, targets = _run(prep, F.OpenHeater([dead], shape=SHAPE), n=20, seed=11)
    others = np.ones(SHAPE, bool)
    others[2] = False  # row 2 shares the shadowed bus waveguide
    assert bit_precision(res.weights[:, others], targets[:, others], axis=None) >= 9.0
    assert bit_precision(chip.true_weights()[:, others], targets[:, others], axis=None) >= 9.0
    assert len(_rings(res, dead)) == 20


def test_stuck_heater_is_flagged_and_not_driven(paper_prepared):
    ring = (2, 1)
    res, chip, _ = _run(paper_prepared, F.StuckHeater([ring], shape=SHAPE, p_mA2=30.0))
    assert len(_rings(res, ring)) >= 6
    # a ring flagged as not responding goes back to its initial control
    for k in _rings(res, ring):
        if "no response" in res.flagged_rings[k]:
            assert res.p_mA2[k] == pytest.approx(paper_prepared.init.p_mA2[ring], rel=1e-6)


def test_nan_and_inf_readings_never_reach_a_setpoint(paper_prepared):
    for value in (np.nan, np.inf):
        seen: list = []
        res, _, _ = _run(
            paper_prepared,
            F.BadReadings(rows=[0], value=value),
            callback=lambda s, seen=seen: seen.append(s.p_mA2.copy()),
        )
        assert all(np.all(np.isfinite(p)) for p in seen)
        assert all(np.all(p >= 0) and np.all(p <= paper_prepared.chip.limits.p_max_mA2) for p in seen)
        assert all("NaN/inf" in res.flagged_rings.get((t, 0, j), "") for t in range(8) for j in range(4))
        assert res.outcome is Outcome.FAULT
        assert res.bits_healthy >= 9.0  # rows 1-3 keep converging


def test_intermittent_nan_is_tolerated(paper_prepared):
    """20 % NaN readings on one row slow that row down but never derail the run: within half a
    bit of the fault-free run on the same targets, and no NaN ever reaches a control."""
    clean, _, _ = _run(paper_prepared, None)
    res, _, _ = _run(paper_prepared, F.BadReadings(rows=[1], probability=0.2, rng=np.random.default_rng(4)))
    assert res.bits_healthy >= clean.bits_healthy - 0.5
    assert np.all(np.isfinite(res.history.p_mA2))
    assert not np.all(res.history.usable)


def test_saturated_detector_is_flagged_as_frozen_reading(paper_prepared):
    level = 0.6 * paper_prepared.chip.params.channel_power_mW
    res, _, targets = _run(paper_prepared, F.DetectorSaturation(max_mW=level, rows=[3]))
    frozen = [k for k, v in res.flagged_rings.items() if "frozen" in v]
    assert frozen and all(k[1] == 3 for k in frozen)
    assert all(targets[k] > 0.6 for k in frozen)
    assert res.bits_healthy >= 9.0


def test_laser_dropout_is_not_used_as_a_reading(paper_prepared):
    fault = F.LaserDropout(channels=[1], probability=0.2, rng=np.random.default_rng(6))
    res, _, _ = _run(paper_prepared, fault)
    assert not np.all(res.history.usable[:, :, :, 1])
    assert not res.common_mode
    assert res.bits_healthy >= 8.5


def test_coupling_loss_is_one_common_mode_event(paper_prepared):
    start = paper_prepared.chip.counters.lab_time_s + 6 * _iteration_s(paper_prepared)
    res, chip, targets = _run(paper_prepared, F.CouplingLoss(loss_dB=3.0, start_s=start))
    trials = {t for _, t, _, _ in res.common_mode}
    assert trials == {(t,) for t in range(8)}
    assert all(f == pytest.approx(10**-0.3, rel=0.02) for _, _, f, _ in res.common_mode)
    assert not res.flagged_rings and "common-mode change" in res.message
    assert res.bits >= 9.0
    assert bit_precision(chip.true_weights(), targets, axis=None) >= 7.5


def test_coupling_loss_before_the_run_is_diagnosed_as_common_mode(paper_prepared):
    res, _, _ = _run(paper_prepared, F.CouplingLoss(loss_dB=3.0))
    assert res.outcome is Outcome.INFEASIBLE
    assert "common-mode change suspected" in res.message


def test_temperature_jump_beyond_feasible_region(paper_prepared):
    start = _time_at(paper_prepared, 1)  # after the first reading, before the first step is measured
    res, _, _ = _run(paper_prepared, F.TemperatureJump(jump_K=-30.0, start_s=start), max_iterations=20)
    assert res.outcome is Outcome.INFEASIBLE and not res.reached
    assert res.flagged_rings
    assert np.all(res.iterations <= 20)


def test_timeout_ends_with_fault_and_safe_state(paper_prepared):
    start = _time_at(paper_prepared, 3) + 1e-9
    res, chip, _ = _run(paper_prepared, F.Timeout(start_s=start))
    assert res.outcome is Outcome.FAULT and res.stop_reason is StopReason.INSTRUMENT_ERROR and "timeout" in res.message
    assert np.all(chip.controls() == 0)
    assert len(res.history) >= 3


def test_timeout_before_first_reading_raises_after_safe_state(paper_prepared):
    with pytest.raises(F.InstrumentTimeout, match="did not answer"):
        _run(paper_prepared, F.Timeout(start_s=0.0))


def test_lab_time_limit_is_respected(paper_prepared):
    limit = 10 * _iteration_s(paper_prepared)
    res, _, _ = _run(paper_prepared, None, max_lab_time_s=limit)
    assert res.counters.lab_time_s <= limit + 1e-9
    assert res.stop_reason is StopReason.TIME_LIMIT


def test_healthy_chip_flags_nothing(paper_prepared):
    res, _, _ = _run(paper_prepared, None, n=20, seed=11)
    assert not res.flagged_rings and not res.common_mode
    assert res.outcome is not Outcome.FAULT


def test_fault_arguments_are_validated():
    with pytest.raises(ValueError, match="outside the 4 x 4 bank"):
        F.OpenHeater([(4, 0)], shape=SHAPE)
    with pytest.raises(ValueError, match="needs rng"):
        F.BadReadings(rows=[0], probability=0.5)
    with pytest.raises(ValueError, match="positive number of dB"):
        F.CouplingLoss(loss_dB=-3)


def test_faults_act_on_the_virtual_bench_too(tmp_path):
    """The virtual bench is backed by a twin: a fault on ``vb.twin`` is seen through SCPI and flagged."""

    from chil import prepare
    from chil.bench.virtual import virtual_twin
    from tests.bench.benchfiles import local_chip, paper_bench_dict

    chip, vb = local_chip(paper_bench_dict(), record=tmp_path / "run.json")
    prep = prepare(virtual_twin(vb.config))  # same fabricated chip, characterised on a plain twin (fast)
    with chip:
        vb.twin.faults.append(F.OpenHeater([(3, 0)], shape=SHAPE))
        target = random_targets(np.random.default_rng(7), SHAPE)
        res = program(chip, target, prep.model, method="chil", p0_mA2=prep.init.p_mA2, max_iterations=30)
    assert res.outcome is Outcome.FAULT and (3, 0) in res.flagged_rings
    assert vb.violations == []
