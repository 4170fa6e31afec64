"""Real-valued MVM on the bank: linear-scaling algebra, signed split, tiling, accuracy."""

import numpy as np
import pytest

from chil.apps.mvm import (
    PhotonicMatrix,
    TransmissionRange,
    linear_scaling,
    measure_range,
    split_signed,
    stretch,
    tile_slices,
    to_transmission,
)
from chil.experiments.pipeline import trial_chip
from chil.metrics import bits_from_rmse


def test_linear_scaling_maps_range_onto_minus_one_one():
    k, b = linear_scaling(t_min=0.05, t_max=0.87)
    assert k * 0.05 + b == pytest.approx(-1.0)
    assert k * 0.87 + b == pytest.approx(1.0)
    w = np.linspace(-1, 1, 11)
    t = to_transmission(w, k=k, b=b)
    assert t.min() == pytest.approx(0.05) and t.max() == pytest.approx(0.87)


@pytest.mark.parametrize("bad", [(0.5, 0.5), (-0.1, 0.9), (0.2, 1.2), (0.9, 0.1)])
def test_linear_scaling_rejects_bad_range(bad):
    with pytest.raises(ValueError, match="t_min"):
        linear_scaling(t_min=bad[0], t_max=bad[1])


def test_to_transmission_rejects_weights_outside_unit_range():
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        to_transmission(np.array([1.5]), k=2.0, b=-1.0)


def test_bias_term_is_b_times_sum_of_inputs_for_every_output(rng):
    """W x = k T x + b sum(x): exact algebra with an ideal (noise-free) bank, not k y + b x."""
    k, b = linear_scaling(t_min=0.1, t_max=0.9)
    w = rng.uniform(-1, 1, (3, 5))
    x = rng.uniform(0, 1, 5)
    t = to_transmission(w, k=k, b=b)
    y_hat = stretch(t @ x, x.sum(), k=k, b=b)
    np.testing.assert_allclose(y_hat, w @ x, atol=1e-12)
    # the element-wise shorthand k y + b x is wrong whenever the inputs differ
    assert not np.allclose(k * (t @ x)[:3] + b * x[:3], w @ x)


def test_split_signed_reconstructs_and_is_non_negative(rng):
    x = rng.normal(size=(4, 7))
    pos, neg = split_signed(x)
    assert np.all(pos >= 0) and np.all(neg >= 0)
    np.testing.assert_array_equal(pos - neg, x)
    assert np.all((pos == 0) | (neg == 0))


def test_tile_slices_cover_the_matrix_once():
    cover = np.zeros((10, 7), int)
    tiles = tile_slices((10, 7), rows=4, cols=4)
    for rs, cs in tiles:
        assert rs.stop - rs.start <= 4 and cs.stop - cs.start <= 4
        cover[rs, cs] += 1
    assert len(tiles) == 3 * 2 and np.all(cover == 1)


class _IdealChip:
    """A noise-free stand-in with the Chip's measure/set_controls surface, weights = controls."""

    def __init__(self, rows, cols):
        from chil.chip import Counters

        self.rows, self.cols, self.batch_shape, self.counters = rows, cols, (), Counters()
        self.p = np.zeros((rows, cols))

    @property
    def control_shape(self):
        return (self.rows, self.cols)

    def set_controls(self, p):
        self.p = np.asarray(p, float)
        self.counters.control_updates += 1

    def controls(self):
        return self.p.copy()

    def measure(self, x, *, n_average=None):
        assert np.all(x >= 0) and np.all(x <= 1)
        self.counters.readings += 1
        self.averaging = getattr(self, "averaging", []) + [n_average]
        return self.p @ x


def _ideal_matrix(a, rows, cols, t_range, scaling="paper"):
    """PhotonicMatrix on the ideal chip with each tile's controls = its exact transmissions."""
    from chil.apps.mvm import _Tile, tile_mapping

    chip = _IdealChip(rows, cols)
    scale = np.max(np.abs(a))
    tiles = []
    for rs, cs in tile_slices(a.shape, rows=rows, cols=cols):
        gain, offset = tile_mapping(a[rs, cs], t_range=t_range, scaling=scaling, matrix_scale=scale)
        t = np.full((rows, cols), 0.5 * (t_range.t_min + t_range.t_max))
        t[: rs.stop - rs.start, : cs.stop - cs.start] = (a[rs, cs] - offset) / gain
        tiles.append(_Tile(rs, cs, t, None, t, np.asarray(gain), np.asarray(offset)))
    from chil.chip import Counters

    return PhotonicMatrix(
        chip, a, scaling=scaling, t_range=t_range, tiles=tiles, n_average=None, programming=Counters()
    ), chip


@pytest.mark.parametrize("scaling", ["paper", "fit"])
def test_both_scalings_give_the_exact_product_on_an_ideal_bank(rng, scaling):
    a = rng.uniform(0.2, 1.0, size=(6, 5))  # non-negative, not spanning a symmetric range
    pm, _ = _ideal_matrix(a, 4, 4, TransmissionRange(0.05, 0.9), scaling)
    x = rng.normal(size=(5, 3))
    np.testing.assert_allclose(pm.matmat(x), a @ x, atol=1e-10)


def test_fit_scaling_uses_the_whole_transmission_window(rng):
    from chil.apps.mvm import tile_mapping

    tr = TransmissionRange(0.05, 0.9)
    a = rng.uniform(0.0, 1.0, size=(4, 4))
    gain_fit, off_fit = tile_mapping(a, t_range=tr, scaling="fit")
    t = (a - off_fit) / gain_fit
    assert t.min() == pytest.approx(0.05) and t.max() == pytest.approx(0.9)
    gain_paper, _ = tile_mapping(a, t_range=tr, scaling="paper", matrix_scale=np.max(np.abs(a)))
    # the bank's error in T is multiplied by the gain: about half as large for a non-negative matrix
    assert gain_fit / gain_paper == pytest.approx((a.max() - a.min()) / (2 * a.max()))
    g_const, o_const = tile_mapping(np.full((4, 4), 0.3), t_range=tr, scaling="fit")
    assert g_const > 0 and 0.05 <= (0.3 - o_const) / g_const <= 0.9
    with pytest.raises(ValueError, match="scaling must be one of"):
        tile_mapping(a, t_range=tr, scaling="log")


def test_tiled_signed_product_is_exact_on_an_ideal_bank(rng):
    a = rng.normal(size=(10, 7))
    pm, chip = _ideal_matrix(a, 4, 4, TransmissionRange(0.05, 0.9))
    x = rng.normal(size=(7, 3)) * 5.0
    np.testing.assert_allclose(pm.matmat(x), a @ x, atol=1e-10)
    # 6 tiles x 3 vectors x (positive + negative pass); a tile column with no negative entry skips a pass
    neg_parts = sum(np.any(x[cs, c] < 0) for _, cs in tile_slices(a.shape, rows=4, cols=4) for c in range(3))
    pos_parts = sum(np.any(x[cs, c] > 0) for _, cs in tile_slices(a.shape, rows=4, cols=4) for c in range(3))
    assert pm.passes == neg_parts + pos_parts > 6 * 3
    assert chip.counters.control_updates == 6  # each tile's controls applied once per matmat
    np.testing.assert_allclose(pm.matvec(x[:, 0]), a @ x[:, 0], atol=1e-10)


def test_non_negative_input_needs_one_pass(rng):
    a = rng.normal(size=(4, 4))
    pm, _ = _ideal_matrix(a, 4, 4, TransmissionRange(0.05, 0.9))
    pm.matvec(rng.uniform(0, 1, 4))
    assert pm.passes == 1


def test_matvec_rejects_wrong_shape(rng):
    pm, _ = _ideal_matrix(rng.normal(size=(4, 4)), 4, 4, TransmissionRange(0.05, 0.9))
    with pytest.raises(ValueError, match="shape"):
        pm.matvec(np.ones(5))


@pytest.fixture(scope="module")
def paper_range():
    import catalogue

    prep = catalogue.prepared("paper")
    return prep, measure_range(trial_chip(prep, 1, seed=11), prep.model, p0_mA2=prep.init.p_mA2)


def test_measured_range_is_reachable_on_the_twin(paper_range):
    prep, tr = paper_range
    assert tr.verified
    assert 0 < tr.t_min < tr.t_max < 1 and tr.t_max - tr.t_min > 0.5
    assert tr.worst_error <= 0.01


def test_chip_mvm_error_matches_bank_precision(paper_range):
    """On the twin, signed MVM errors are at the level the programmed precision predicts."""
    prep, tr = paper_range
    rng = np.random.default_rng(3)
    b = 20
    a = rng.uniform(-1, 1, (b, 4, 4))
    chip = trial_chip(prep, b, seed=12)
    pm = PhotonicMatrix.program(chip, a, model=prep.model, p0_mA2=prep.init.p_mA2, t_range=tr)
    bits = pm.tiles[0].result.bits
    x = rng.uniform(-1, 1, (b, 4, 5))
    y, y_dig = pm.matmat(x), np.einsum("bmn,bnk->bmk", a, x)
    err = np.sqrt(np.mean((y - y_dig) ** 2))
    # weight error (in W units) ~ k * 2^-bits; an output sums 4 products: allow a factor 4 of headroom
    assert err < 4 * tr.k * 2.0**-bits * 2
    assert err > 0  # the chip is analog: never exactly the digital result
    assert bits_from_rmse(err / 2) > 6  # relative to the output range of +-2 for |W|,|x| <= 1 in 4 columns


def test_matrix_reapplies_its_controls_after_another_was_programmed(paper_range):
    prep, tr = paper_range
    rng = np.random.default_rng(5)
    chip = trial_chip(prep, 1, seed=13)
    a, other = rng.uniform(-1, 1, (2, 1, 4, 4))
    pm = PhotonicMatrix.program(chip, a, model=prep.model, p0_mA2=prep.init.p_mA2, t_range=tr)
    PhotonicMatrix.program(chip, other, model=prep.model, p0_mA2=prep.init.p_mA2, t_range=tr)
    x = rng.uniform(-1, 1, (1, 4))
    np.testing.assert_allclose(pm.matvec(x), pm.digital(x), atol=0.05)
    np.testing.assert_array_equal(chip.controls(), pm.tiles[0].p_mA2)


def test_correct_takes_out_a_temperature_step(paper_range):
    """A few model-started ChiL steps restore a bank that a 0.01 K step moved, and cost readings."""
    from chil.metrics import bit_precision
    from chil.twin.ambient import StepTemperature

    prep, tr = paper_range
    a = np.random.default_rng(6).uniform(-1, 1, (4, 4, 4))
    chip = trial_chip(prep, 4, seed=14)
    pm = PhotonicMatrix.program(chip, a, model=prep.model, p0_mA2=prep.init.p_mA2, t_range=tr)
    chip.ambient = StepTemperature(after_K=0.01, at_s=chip.time_s)
    target = pm.tiles[0].target
    before = bit_precision(chip.true_weights(), target, axis=None)
    cost = pm.correct(model=prep.model, max_steps=3)
    after = bit_precision(chip.true_weights(), target, axis=None)
    assert before < 8.0 and after > 9.0
    assert cost.readings == 4 * chip.cols  # three steps + the first reading, identity inputs
    np.testing.assert_array_equal(chip.controls(), pm.tiles[0].p_mA2)


def test_matmat_averages_each_column_as_asked(rng):
    a = rng.normal(size=(4, 4))
    pm, chip = _ideal_matrix(a, 4, 4, TransmissionRange(0.05, 0.9))
    x = rng.uniform(0.1, 1, (4, 3))  # non-negative: one pass per column
    np.testing.assert_allclose(pm.matmat(x, n_average=[1, 4, 16]), a @ x, atol=1e-10)
    assert chip.averaging == [1, 4, 16]
    pm.matvec(x[:, 0], n_average=8)
    pm.matvec(x[:, 0])
    assert chip.averaging[-2:] == [8, None]  # None: the matrix's own n_average (the chip's default here)


def test_apps_program_with_the_default_method_and_monitor_reports_the_weights(paper_range):
    from chil.control import DEFAULT_METHOD

    prep, tr = paper_range
    chip = trial_chip(prep, 1, seed=15)
    a = np.random.default_rng(7).uniform(-1, 1, (1, 4, 4))
    pm = PhotonicMatrix.program(chip, a, model=prep.model, p0_mA2=prep.init.p_mA2, t_range=tr)
    assert pm.method == DEFAULT_METHOD and pm.scaling == "fit"
    rep = pm.monitor(model=prep.model, min_bits=-np.inf, n_average=10)
    assert rep["corrected"] == [] and rep["weights"][0].shape == (1, 4, 4)
    np.testing.assert_array_equal(rep["weights"][0], rep["weights_after"][0])
    assert np.all(np.abs(rep["weights"][0] - pm.tiles[0].target) < 0.01)
    rep = pm.monitor(model=prep.model, min_bits=np.inf, n_average=10)  # always corrects
    assert rep["corrected"] == [0] and rep["cost"].readings > chip.cols
