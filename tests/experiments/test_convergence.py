"""The two convergence statistics of Fig. 2i: the paper's (precision of the mean RMSE) and the per-trial median."""

import numpy as np

from chil.chip import Counters
from chil.control import History, Outcome, ProgramResult, StopReason
from chil.experiments.convergence import convergence_statistics, first_iteration, mean_rmse_bits


def _result(rmse):
    rmse = np.asarray(rmse, float)
    k, b = rmse.shape
    z = np.zeros((k, b, 1, 1))
    return ProgramResult(
        method="x",
        outcome=Outcome.NOT_REACHED,
        stop_reason=StopReason.NO_PROGRESS,
        message="",
        target=np.zeros((b, 1, 1)),
        p_mA2=z[-1],
        weights=z[-1],
        history=History(z, z, rmse),
        iterations=np.full(b, k - 1),
        counters=Counters(),
    )


def test_mean_rmse_statistic_differs_from_the_per_trial_median():
    # trial 0 reaches 9 bit (rmse < 2^-9) at iteration 1, trials 1 and 2 at 2, trial 3 never
    good = 2.0**-9.5
    rmse = np.array(
        [[0.1, 0.1, 0.1, 0.1], [good, 0.01, 0.01, 0.05], [good, good, good, 0.05], [good, good, good, 0.05]]
    )
    stats = convergence_statistics(_result(rmse))
    assert stats["iterations_to_9bit_median"] == 2.0  # median over the three trials that get there
    assert stats["iterations_to_9bit_mean_rmse"] is None  # the straggler keeps the mean RMSE above 2^-9
    assert stats["reached_9bit_fraction"] == 0.75
    np.testing.assert_allclose(mean_rmse_bits(rmse), -np.log2(rmse.mean(axis=1)))
    assert first_iteration([1, 8.9, 9.0, 9.5]) == 2 and first_iteration([1, 2]) is None
