"""A row of rings as chil-fast sees it (chil_fast/rowshape.py): own dip times the row's other rings' tails."""

import numpy as np
import pytest

from chil.control.methods.chil_fast.rowshape import RowShape
from chil.control.model.lineshape import LineShape


def test_detuning_inverts_the_weight_with_the_tails_of_the_row(rng):
    shape = RowShape(fwhm_nm=0.15, depth=np.full((3, 4), 0.99), channels_nm=np.array([1550.0, 1550.7, 1551.4, 1552.1]))
    d = rng.uniform(0.01, 0.2, (3, 4))
    w = shape.weight(d)
    assert np.all(shape.tails(d) < 1.0) and np.all(shape.tails(d) > 0.9)
    np.testing.assert_allclose(shape.detuning_nm(w, np.ones((3, 4))), d, rtol=1e-4)
    np.testing.assert_allclose(shape.target_detuning_nm(w, d), d, rtol=1e-6)


def test_without_channels_it_is_the_one_ring_model():
    line = LineShape(depth=0.98, fwhm_nm=0.15, gamma_nm_per_mA2=0.025)
    row = RowShape.of(line, np.full((2, 2), 0.98))
    w = np.array([[0.1, 0.5], [0.7, 0.9]])
    np.testing.assert_allclose(row.detuning_nm(w, 1.0), line.detuning_nm(w))
    np.testing.assert_array_equal(row.tails(np.zeros((2, 2))), 1.0)


def test_tails_explain_the_twins_readings_better_than_the_lone_ring(rng):
    from chil import prepare
    from chil.twin import make_twin, paper_4x4

    prep = prepare(make_twin(paper_4x4(q_spread_rel=0.0), seed=3), preparation="paper")  # every ring of one width
    bank = prep.chip.bank
    p = prep.init.p_mA2 - rng.uniform(0.5, 6.0, (4, 4))  # every ring some way up its left branch
    d_true = bank.channel_nm - bank.resonance_nm(p)
    w = bank.weights(p)  # noise-free
    fwhm = 1543.0 / 10_000  # lambda / Q
    lone = RowShape(fwhm_nm=fwhm, depth=np.ones((4, 4)))
    row = RowShape(fwhm_nm=fwhm, depth=np.ones((4, 4)), channels_nm=bank.channel_nm)
    ok = (d_true > 0.02) & (d_true < 0.3)  # on the left branch, off the bottom of the dip
    err_lone = np.abs(lone.detuning_nm(w, 1.0) / d_true - 1)[ok]
    err_row = np.abs(row.detuning_nm(w, 1.0) / d_true - 1)[ok]
    assert ok.sum() >= 4 and np.median(err_row) < 0.5 * np.median(err_lone)


def test_slope_peaks_at_the_lorentzian_maximum():
    row = RowShape(fwhm_nm=0.15, depth=np.ones(3))
    u_max = 1 / np.sqrt(3)
    assert row.slope_per_nm(np.array([0.075 * u_max]))[0] == pytest.approx(0.6495 * 2 / 0.15, rel=1e-3)


def test_a_target_the_neighbours_block_now_is_aimed_with_them_at_their_targets():
    """Ring 0's target 0.66 cannot pass with ring 1's dip 0.08 nm from its channel (tails 0.5): without ``aim``
    the inverse clips to the far tail (a step of ~1 nm); with it, ring 1 at its own target decides the tails."""
    shape = RowShape(fwhm_nm=0.16, depth=np.full((1, 2), 0.998), channels_nm=np.array([1550.0, 1550.5]))
    d_now = np.array([[0.2, 0.42]])  # ring 1's dip at 1550.08 nm, near channel 0
    target = np.array([[0.66, 0.9]])
    assert target[0, 0] / shape.tails(d_now)[0, 0] > 0.995  # blocked where the row is now
    far = shape.target_detuning_nm(target, d_now)
    aimed = shape.target_detuning_nm(target, d_now, aim=np.ones((1, 2)))
    assert far[0, 0] > 1.0 and aimed[0, 0] < 0.2  # a step within the dip, not to its far tail
    np.testing.assert_allclose(aimed[0, 1], far[0, 1])  # a ring its row lets through is aimed as before
    w = shape.weight(aimed)  # self-consistent: the row at those detunings reads close to both targets
    np.testing.assert_allclose(w, target, atol=0.03)
