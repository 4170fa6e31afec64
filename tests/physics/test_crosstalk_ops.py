"""O(N log N) crosstalk against the dense matrix, fast weights against the reference formula, large banks."""

import numpy as np
import pytest

from chil.physics.crosstalk_ops import GridCrosstalk, floor_heating_factor
from chil.physics.thermal import crosstalk_matrix
from chil.twin import generated_bank, paper_4x4
from chil.twin.bank import WeightBank
from chil.twin.layout import DENSE_CROSSTALK_MAX_RINGS, ring_positions_um


@pytest.mark.parametrize("rows,cols", [(1, 1), (4, 4), (3, 7), (8, 8)])
def test_grid_crosstalk_matches_dense_matrix(rows, cols):
    p = (
        generated_bank(rows=rows, cols=cols)
        if cols > 4
        else paper_4x4().with_overrides(
            rows=rows,
            cols=cols,
            wavelengths_nm=paper_4x4().wavelengths_nm[:cols],
            radius_um=paper_4x4().radius_um[:cols],
        )
    )
    pos = ring_positions_um(rows=rows, cols=cols, pitch_x_um=p.pitch_x_um, pitch_y_um=p.pitch_y_um)
    dense = crosstalk_matrix(
        positions_um=pos,
        short_fraction=p.crosstalk_short_fraction,
        short_length_um=p.crosstalk_short_length_um,
        floor_fraction=p.crosstalk_floor_fraction,
        floor_length_um=p.crosstalk_floor_length_um,
        scale=p.crosstalk_scale,
    )
    op = GridCrosstalk.from_params(p)
    np.testing.assert_allclose(op.to_dense(), dense, rtol=0, atol=1e-15)
    x = np.random.default_rng(0).uniform(0, 80, (5, rows * cols))
    np.testing.assert_allclose(op.apply(x), x @ dense.T, rtol=0, atol=1e-9)


def test_grid_crosstalk_rejects_wrong_length_and_huge_dense():
    op = GridCrosstalk.from_params(generated_bank(rows=100, cols=50))
    with pytest.raises(ValueError, match="rings"):
        op.apply(np.zeros(10))
    with pytest.raises(ValueError, match="dense"):
        op.to_dense()


def test_fast_weights_match_reference_formula():
    bank = WeightBank.fabricate(generated_bank(rows=6, cols=8), np.random.default_rng(4))
    p = np.random.default_rng(5).uniform(0, 60, (3, 6, 8))
    ref = np.prod(bank._through(bank.channel_nm, bank.resonance_nm(p, 0.7)), axis=-2)
    np.testing.assert_allclose(bank.weights(p, 0.7), ref, rtol=0, atol=1e-9)


def test_large_bank_uses_the_grid_operator_and_runs():
    rows, cols = DENSE_CROSSTALK_MAX_RINGS // 16 * 2, 16  # twice the dense limit
    bank = WeightBank.fabricate(generated_bank(rows=rows, cols=cols), np.random.default_rng(0))
    assert isinstance(bank.crosstalk, GridCrosstalk)
    w = bank.weights(np.full(bank.shape, 5.0))
    assert w.shape == (rows, cols) and np.all((w >= 0) & (w <= 1))
    f = floor_heating_factor(bank.crosstalk)
    assert 0 < f["min"] <= f["mean"] <= f["max"]  # interior rings feel more of the floor than edge rings


def test_generator_channel_plan_fits_one_fsr_with_guard():
    for rows, cols in [(8, 8), (64, 16)]:
        p = generated_bank(rows=rows, cols=cols)
        bank = WeightBank.fabricate(p, np.random.default_rng(0))
        span = p.wavelengths_nm[-1] - p.wavelengths_nm[0]
        assert np.all(bank.fsr_nm > span + 1.5)
        assert p.total_power_budget_mW >= 62.5 * rows * cols * 0.999


def test_iteration_cost_reports_time_and_memory():
    from chil.experiments.scale import iteration_cost

    info = iteration_cost(8, 8, repeats=1)
    assert info["rings"] == 64 and info["crosstalk"] == "DenseCrosstalk"
    assert info["iteration_cpu_s"] > 0 and info["iteration_peak_MB"] > 0
