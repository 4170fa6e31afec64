"""The one driver: loop, callback, verification reading, stop rule, per-trial freezing, warm starts."""

from dataclasses import replace

import numpy as np
import pytest

import catalogue
from chil.control import StopReason, StopRule, program
from chil.control.method import Ask, select_trials
from chil.control.result import Outcome
from chil.control.stop import IterateFacts, decide, stopped, summary
from chil.experiments.pipeline import trial_chip
from chil.experiments.targets import random_targets


def test_callback_sees_every_iterate_and_can_stop(paper_prepared):
    chip = catalogue.make("paper")
    prep = paper_prepared
    target = random_targets(np.random.default_rng(7), (4, 4))
    seen = []
    res = program(
        chip,
        target,
        prep.model,
        method="chil",
        p0_mA2=prep.init.p_mA2,
        callback=lambda state: seen.append(state.k) or state.k >= 3,
    )
    assert res.stop_reason is StopReason.STOPPED and seen == [1, 2, 3]
    assert len(res.history) == 3
    assert res.counters.readings == 4 * (3 + 1)  # 3 iterations + the final verification reading


@pytest.mark.parametrize("method", ["chil-fast", "chil", "finite-difference", "dither"])
def test_every_trial_stops_on_its_own_and_stays_frozen(paper_prepared, method):
    targets = random_targets(np.random.default_rng(21), (4, 4, 4))
    chip = trial_chip(paper_prepared, 4, seed=21)
    res = program(
        chip,
        targets,
        paper_prepared.model,
        method=method,
        p0_mA2=np.broadcast_to(paper_prepared.init.p_mA2, targets.shape),
        target_bits=8.0,
        max_iterations=40,
    )
    assert all(s is StopReason.TARGET_REACHED for s in res.trial_stop_reason)
    p = res.history.p_mA2
    for t, k in enumerate(res.iterations):
        assert np.all(p[k:, t] == p[k, t])  # a stopped trial's controls never move again
    assert res.reached_per_trial().tolist() == (res.bits_per_trial() >= 8.0).tolist()  # the verification reading


def test_verification_reading_is_taken_at_the_final_controls(paper_prepared):
    chip = catalogue.make("paper")
    target = random_targets(np.random.default_rng(9), (4, 4))
    res = program(chip, target, paper_prepared.model, method="chil", p0_mA2=paper_prepared.init.p_mA2, target_bits=9.0)
    assert np.array_equal(chip.controls(), res.p_mA2)
    assert not np.array_equal(res.weights, res.history.weights[-1])  # a new reading, not the last iterate
    assert np.max(np.abs(res.weights - chip.true_weights())) < 0.01


def test_a_reading_already_taken_is_the_first_iterate(paper_prepared):
    chip = catalogue.make("paper")
    chip.set_controls(paper_prepared.init.p_mA2)
    from chil.control import read_weights

    w0 = read_weights(chip)
    before = chip.counters.readings
    target = np.full((4, 4), 0.5)
    res = program(chip, target, paper_prepared.model, method="chil", w0=w0, max_iterations=2, verify=False)
    np.testing.assert_array_equal(res.history.weights[0], w0)
    assert chip.counters.readings - before == 2 * 4  # two further iterates, no verification reading


def test_stop_rule_order_and_status_precedence():
    rule = StopRule(target_bits=9.0, patience=2, max_iterations=5)
    r = np.array([1e-4, 0.01, 0.01, 0.01, 0.01, np.nan])  # reached, stalled, not yet stalled, at the limit, ...
    running = np.full(r.shape, StopReason.RUNNING, dtype=object)
    facts = IterateFacts(
        rmse=r,
        best_rmse=np.array([1.0, 0.0099, 0.0099, 1.0, 0.0099, 1.0]),
        since_best=np.array([0, 1, 0, 0, 1, 0]),
        k=5,
        suspect=np.array([False, False, False, False, True, False]),  # ... stalled but re-measuring, no reading
        one_shot=False,
        elapsed_s=0.0,
        next_cost_s=0.0,
    )
    st = decide(rule, running, facts)
    assert list(st) == [StopReason.TARGET_REACHED, StopReason.NO_PROGRESS] + [StopReason.MAX_ITERATIONS] * 4
    st = decide(StopRule(patience=50), running, replace(facts, k=0))
    assert list(st) == [StopReason.RUNNING] * 5 + [StopReason.NO_READINGS]  # no usable reading: cannot go on
    assert list(decide(rule, st, facts))[-1] is StopReason.NO_READINGS  # a decided reason is never rewritten
    over = decide(
        StopRule(max_lab_time_s=1.0),
        running[:1],
        replace(
            facts,
            rmse=r[:1] * 0 + 0.01,
            k=0,
            elapsed_s=0.5,
            next_cost_s=0.6,
            best_rmse=np.ones(1),
            since_best=np.zeros(1, int),
            suspect=np.zeros(1, bool),
        ),
    )
    assert list(over) == [StopReason.TIME_LIMIT]
    done = np.array([StopReason.RUNNING, StopReason.NO_READINGS], dtype=object)
    assert list(stopped(done)) == [StopReason.STOPPED, StopReason.NO_READINGS]
    reasons = (StopReason.TARGET_REACHED, StopReason.NO_PROGRESS)
    assert summary(reasons, (Outcome.REACHED, Outcome.FAULT)) == (StopReason.NO_PROGRESS, Outcome.FAULT)
    assert summary((StopReason.TARGET_REACHED,) * 2, (Outcome.REACHED,) * 2) == (
        StopReason.TARGET_REACHED,
        Outcome.REACHED,
    )
    with pytest.raises(ValueError, match="patience must be >= 1"):
        StopRule(patience=0)


def test_time_limit_ends_before_the_budget(paper_prepared):
    chip = catalogue.make("paper")
    start = chip.counters.lab_time_s
    res = program(
        chip,
        np.full((4, 4), 0.5),
        paper_prepared.model,
        method="chil",
        p0_mA2=paper_prepared.init.p_mA2,
        max_lab_time_s=0.05,
        patience=100,
    )
    assert res.stop_reason is StopReason.TIME_LIMIT and chip.counters.lab_time_s - start <= 0.05 + 1e-9


def test_select_trials_merges_state_fields_per_trial():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class S:
        p: np.ndarray
        n: int

    old, new = S(np.zeros((3, 2, 2)), 1), S(np.ones((3, 2, 2)), 2)
    out = select_trials(np.array([True, False, True]), new, old)
    assert out.n == 2 and out.p[:, 0, 0].tolist() == [1.0, 0.0, 1.0]
    assert isinstance(Ask(p_mA2=np.zeros((2, 2))).probe, bool)


def test_an_error_whose_safe_state_fails_too_keeps_both():
    """The exception that ended the run is raised; the failed safe state is a note on it, not a replacement."""
    import pytest

    from chil.control.driver import safe_on_error

    class DeadLink:
        def safe_state(self):
            raise TimeoutError("smu2 did not answer")

    with pytest.raises(RuntimeError, match="the reading failed") as info:
        with safe_on_error(DeadLink()):
            raise RuntimeError("the reading failed")
    assert any("safe state failed too (TimeoutError: smu2 did not answer)" in n for n in info.value.__notes__)
