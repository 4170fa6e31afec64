"""measure_sequence: many settings and readings in one call, equal to set_controls + measure one by one."""

import numpy as np
import pytest

from chil.chip import LimitError
from chil.twin import generated_bank, make_twin, paper_4x4
from chil.twin.ambient import RampTemperature, StepTemperature, SumTemperature
from chil.twin.faults import TemperatureJump


def _pair(params, batch, seed, ambient=None):
    chips = [make_twin(params, seed=seed, batch=batch, ambient=ambient) for _ in range(2)]
    p0 = np.random.default_rng(seed).uniform(0, 20, chips[0].control_shape)
    for chip in chips:
        chip.set_controls(p0)
        chip.measure(np.eye(chip.cols)[0])
    return chips


def _one_by_one(chip, p, x, n_average, take, apply):
    y = np.zeros(x.shape[:2] + chip.batch_shape + (chip.rows,))
    for k in range(len(p)):
        if apply[k]:
            chip.set_controls(p[k])
        for j in range(x.shape[1]):
            if take[k, j]:
                y[k, j] = chip.measure(x[k, j], n_average=n_average[j])
    return y


CASES = [
    (paper_4x4(), None, False, None),
    (paper_4x4(), 4, False, None),
    (paper_4x4(), 3, True, SumTemperature((RampTemperature(rate_K_per_s=0.1), StepTemperature(after_K=0.2, at_s=0.3)))),
    (paper_4x4(ambient_wander_K_per_sqrt_s=0.0), 2, False, None),
    (generated_bank(rows=8, cols=8), 2, True, None),
    (generated_bank(rows=65, cols=16), None, False, None),  # above the dense limit: the FFT operator
    # the readings' series rotation (1 024 rings and more), with temperatures past its range (chil.twin.phase)
    (
        generated_bank(rows=64, cols=16),
        2,
        True,
        SumTemperature((RampTemperature(rate_K_per_s=50.0), StepTemperature(after_K=1.5, at_s=0.05))),
    ),
]


@pytest.mark.parametrize("params,batch,x_batched,ambient", CASES)
def test_sequence_equals_the_calls_one_by_one(params, batch, x_batched, ambient):
    fast, slow = _pair(params, batch, seed=3, ambient=ambient)
    rng = np.random.default_rng(4)
    k_steps, j_reads = 5, 3
    p = rng.uniform(0, 20, (k_steps,) + fast.control_shape)
    shape = (k_steps, j_reads) + ((batch,) if x_batched else ()) + (fast.cols,)
    x = rng.uniform(0, 1, shape) * (rng.uniform(size=shape) > 0.4)
    x[0, 0] = 0.0
    x[1, 1] = np.eye(fast.cols)[1]  # an identity reading among the others
    take = rng.uniform(size=(k_steps, j_reads)) > 0.3
    apply = np.array([False, True, False, True, True])
    n_avg = [1, None, 8]
    y = fast.measure_sequence(p, x, n_average=n_avg, take=take, apply=apply)
    np.testing.assert_array_equal(y, _one_by_one(slow, p, x, n_avg, take, apply))
    assert fast.counters == slow.counters
    np.testing.assert_array_equal(fast.controls(), slow.controls())
    np.testing.assert_array_equal(fast.measure(np.ones(fast.cols)), slow.measure(np.ones(slow.cols)))  # same state


def test_sequence_with_faults_runs_the_calls_and_refuses_bad_settings_first():
    fast, slow = _pair(paper_4x4(), 2, seed=5)
    for chip in (fast, slow):
        chip.faults.append(TemperatureJump(jump_K=0.5, start_s=chip.counters.lab_time_s + 0.02))
    p = np.random.default_rng(6).uniform(0, 20, (4, 2, 4, 4))
    x = np.random.default_rng(7).uniform(0, 1, (4, 2, 4))
    y = fast.measure_sequence(p, x)
    np.testing.assert_array_equal(y, _one_by_one(slow, p, x, [None, None], np.ones((4, 2), bool), np.ones(4, bool)))
    before = fast.counters.snapshot()
    bad = p.copy()
    bad[2, 1, 0, 0] = fast.params.p_max_mA2 * 2
    with pytest.raises(LimitError):
        fast.measure_sequence(bad, x)
    assert fast.counters == before  # nothing applied, nothing read
    with pytest.raises(ValueError, match="inputs have shape"):
        fast.measure_sequence(p, x[:, :, :3])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        fast.measure_sequence(p, x * 2)
