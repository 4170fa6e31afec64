"""A tiled product read in one measure_sequence call equals the same product read call by call."""

import copy

import numpy as np
import pytest

from chil.apps.mvm import PhotonicMatrix, TransmissionRange, _Tile, tile_slices
from chil.chip import Counters
from chil.twin import make_twin, paper_4x4


class CallByCall:
    """A chip without measure_sequence: set_controls and measure one call after the other (as a bench)."""

    def __init__(self, chip):
        self._chip = chip

    def __getattr__(self, name):
        if name == "measure_sequence":
            raise AttributeError(name)
        return getattr(self._chip, name)


def _matrix(chip, n, seed):
    """A PhotonicMatrix of an n x n matrix with random stored tile controls (no programming run)."""
    rng = np.random.default_rng(seed)
    bshape = tuple(chip.batch_shape)
    a = rng.uniform(-1, 1, bshape + (n, n))
    tiles = []
    for rs, cs in tile_slices((n, n), rows=chip.rows, cols=chip.cols):
        p = rng.uniform(0, 20, chip.control_shape)
        gain, offset = rng.uniform(1, 3, bshape), rng.uniform(-1, 0, bshape)
        tiles.append(_Tile(rs, cs, p, None, np.full(chip.control_shape, 0.5), gain, offset))
    t_range = TransmissionRange(0.05, 0.9, True, 0.0)
    return PhotonicMatrix(chip, a, scaling="fit", t_range=t_range, tiles=tiles, n_average=None, programming=Counters())


@pytest.mark.parametrize("batch,n", [(None, 6), (3, 8), (2, 5)])
def test_sequence_product_equals_the_call_by_call_product(batch, n):
    chip = make_twin(paper_4x4(), seed=2, batch=batch)
    chip.set_controls(np.zeros(chip.control_shape))
    twin = copy.deepcopy(chip)
    fast, slow = _matrix(twin, n, seed=3), _matrix(CallByCall(chip), n, seed=3)
    x = np.random.default_rng(4).uniform(-1, 1, (n, 5))
    x[:, 1] = np.abs(x[:, 1])  # a column with no negative part: its negative passes are skipped
    x[:4, 2] = 0.0  # a zero slice: no pass at all for the tiles of those columns
    for m in (fast, slow):
        m.matvec(x[:, 0])
    y_fast = fast.matmat(x, n_average=[1, 4, None, 2, 1])
    y_slow = slow.matmat(x, n_average=[1, 4, None, 2, 1])
    np.testing.assert_array_equal(y_fast, y_slow)
    assert fast.passes == slow.passes and twin.counters == chip.counters
    assert np.all(y_fast[..., 2] != 0) and np.abs(y_fast).max() > 0.1  # the other tiles still read column 2
