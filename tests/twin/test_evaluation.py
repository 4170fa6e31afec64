"""The twin's fast evaluation against the slow, obvious one: weights, readings, spectra, crosstalk (seeded)."""

import copy

import numpy as np
import pytest

from chil.physics import ring as ringphys
from chil.physics.thermal import crosstalk_matrix
from chil.twin import generated_bank, make_twin, paper_4x4
from chil.twin.layout import DENSE_CROSSTALK_MAX_RINGS, build_crosstalk, ring_positions_um


def _dense(params):
    pos = ring_positions_um(
        rows=params.rows, cols=params.cols, pitch_x_um=params.pitch_x_um, pitch_y_um=params.pitch_y_um
    )
    return crosstalk_matrix(
        positions_um=pos,
        short_fraction=params.crosstalk_short_fraction,
        short_length_um=params.crosstalk_short_length_um,
        floor_fraction=params.crosstalk_floor_fraction,
        floor_length_um=params.crosstalk_floor_length_um,
        scale=params.crosstalk_scale,
    )


def _slow_weights(bank, x_matrix, p, dT):
    """W[i, j] = prod_k T_through(lambda_j; ring (i, k)), ring by ring, from the dense crosstalk matrix."""
    m, n = bank.shape
    heat = x_matrix @ p.ravel()
    w = np.ones((m, n))
    for i in range(m):
        for k in range(n):
            g, dldt = bank.gamma_nm_per_mA2[i, k], bank.dlambda_dT_nm_per_K[i, k]
            res = bank.lambda0_nm[i, k] + dldt * dT + g * heat[i * n + k]
            for j in range(n):
                lam, fsr = bank.channel_nm[j], bank.fsr_nm[i, k]
                phi = ringphys.round_trip_phase(wavelength_nm=lam, resonance_nm=res, fsr_nm=fsr)
                w[i, j] *= ringphys.through_power(r1=bank.r1[i, k], r2=bank.r2[i, k], a=bank.a[i, k], phi=phi)
    return w


@pytest.mark.parametrize("params", [paper_4x4(), generated_bank(rows=3, cols=5)])
def test_weights_equal_the_ring_by_ring_product(params):
    chip = make_twin(params, seed=3, batch=2)
    p = np.random.default_rng(4).uniform(0, 30, chip.control_shape)
    dT = np.array([0.0, 0.4])
    w = chip.bank.weights(p, dT)
    xm = _dense(params)
    for b in range(2):
        np.testing.assert_allclose(w[b], _slow_weights(chip.bank, xm, p[b], dT[b]), rtol=0, atol=1e-11)
        np.testing.assert_array_equal(w[b], chip.bank.weights(p[b], dT[b]))  # batched = trial by trial


def test_weight_columns_are_the_whole_matrix_columns_exactly():
    for params, batch in ((paper_4x4(), None), (generated_bank(rows=80, cols=16), 2)):  # broadcast and per-channel
        chip = make_twin(params, seed=1, batch=batch)
        p = np.random.default_rng(2).uniform(0, 20, chip.control_shape)
        full = chip.bank.weights(p, 0.3)
        for cols in ([0], [params.cols - 1], [1, 3], list(range(params.cols))):
            np.testing.assert_array_equal(chip.bank.weights(p, 0.3, channels=cols), full[..., cols])


def _reading_by_hand(chip, x, n_avg):
    """What one reading must return: the bank's whole weight matrix at this time's temperature, every
    channel's power fluctuation, the detector noise, drawn in this order from a copy of the chip's generator."""
    rng = copy.deepcopy(chip.rng)
    pr = chip.params
    t = chip.counters.lab_time_s
    wander = chip._wander_K
    if t - chip._wander_time_s > 0:
        wander = wander + pr.ambient_wander_K_per_sqrt_s * np.sqrt(t - chip._wander_time_s) * rng.standard_normal(
            chip.batch_shape
        )
    w = chip.bank.weights(chip.controls(), np.asarray(chip.ambient.offset_K(t), dtype=float) + wander)
    fluct = 1.0 + pr.relative_power_noise / np.sqrt(n_avg) * rng.standard_normal(chip.control_shape)
    y = pr.channel_power_mW * np.sum(w * fluct * np.asarray(x)[..., None, :], axis=-1)
    y = y + pr.detector_noise_mW / np.sqrt(n_avg) * rng.standard_normal(y.shape)
    return y / pr.channel_power_mW


@pytest.mark.parametrize("batch", [None, 3])
def test_readings_equal_the_noise_model_computed_by_hand(batch):
    chip = make_twin(paper_4x4(), seed=5, batch=batch)
    chip.set_controls(np.random.default_rng(6).uniform(0, 30, chip.control_shape))
    inputs = [np.eye(4)[2], np.array([0.3, 0.0, 0.9, 0.0]), np.full(4, 0.5), np.zeros(4)]
    if batch:
        inputs.append(np.random.default_rng(7).uniform(0, 1, (batch, 4)) * [1, 0, 1, 0])
    for x in inputs:
        for n_avg in (1, 4):
            expected = _reading_by_hand(chip, x, n_avg)
            np.testing.assert_array_equal(chip.measure(x, n_average=n_avg), expected)


def test_spectra_of_some_rows_equal_the_whole_bank_evaluation():
    chip = make_twin(generated_bank(rows=6, cols=8), seed=2, batch=2)
    bank = chip.bank
    p = np.random.default_rng(3).uniform(0, 20, chip.control_shape)
    grid = np.linspace(bank.channel_nm[0] - 1.5, bank.channel_nm[-1] + 0.8, 301)
    res = bank.resonance_nm(p, 0.2)  # every ring, then the rows taken
    rows = [4, 1]
    slow = np.stack([np.prod(bank._through(grid, res[:, r], (r, slice(None))), axis=-2) for r in rows], axis=-2)
    np.testing.assert_array_equal(bank.through_spectra(rows, grid, p, 0.2), slow)
    np.testing.assert_array_equal(bank.through_spectrum(4, grid, p, 0.2), slow[:, 0])
    cos_twice = ringphys.through_power(r1=0.98, r2=0.97, a=0.99, phi=np.linspace(-1, 1, 11))
    num = (0.97 * 0.99) ** 2 - 2.0 * 0.98 * 0.97 * 0.99 * np.cos(np.linspace(-1, 1, 11)) + 0.98**2
    den = 1.0 - 2.0 * 0.98 * 0.97 * 0.99 * np.cos(np.linspace(-1, 1, 11)) + (0.98 * 0.97 * 0.99) ** 2
    np.testing.assert_array_equal(cos_twice, num / den)


def test_crosstalk_heat_follows_the_controls_by_value():
    bank = make_twin(paper_4x4(), seed=1).bank
    p = np.zeros((4, 4))
    first = bank.resonance_nm(p)
    p[1, 2] = 30.0  # changed in place: a new evaluation, not the kept one
    second = bank.resonance_nm(p)
    assert second[1, 2] > first[1, 2]
    np.testing.assert_array_equal(bank.crosstalk_heat(p), (p.ravel() @ _dense(bank.params).T).reshape(4, 4))
    with pytest.raises(ValueError, match="read-only"):
        bank.crosstalk_heat(p)[0, 0] = 1.0
    with pytest.raises(ValueError, match="shape"):
        bank.crosstalk_heat(np.zeros((3, 4)))


@pytest.mark.parametrize("pitch", [(50.0, 60.0), (33.3, 47.1), (17.0, 5.5)])
def test_dense_crosstalk_from_the_kernel_image_equals_the_pairwise_matrix(pitch):
    params = generated_bank(rows=11, cols=7, pitch_x_um=pitch[0], pitch_y_um=pitch[1])  # 77 rings: from the image
    pos = ring_positions_um(rows=11, cols=7, pitch_x_um=pitch[0], pitch_y_um=pitch[1])
    np.testing.assert_array_equal(build_crosstalk(params, pos).matrix, _dense(params))


def test_banks_above_the_dense_limit_apply_the_same_kernel_by_fft():
    params = generated_bank(rows=DENSE_CROSSTALK_MAX_RINGS // 16 + 1, cols=16)
    bank = make_twin(params, seed=0).bank
    assert type(bank.crosstalk).__name__ == "GridCrosstalk"
    p = np.random.default_rng(0).uniform(0, 20, params.n_rings)
    np.testing.assert_allclose(bank.crosstalk.apply(p), _dense(params) @ p, rtol=1e-12)


def test_spectra_of_large_banks_on_uniform_grids_equal_the_direct_formula_to_rounding():
    from chil.twin.bank import SERIES_MIN_RINGS

    chip = make_twin(generated_bank(rows=SERIES_MIN_RINGS // 16, cols=16), seed=4)
    bank = chip.bank
    p = np.random.default_rng(5).uniform(0, 20, chip.control_shape)
    grid = np.arange(bank.channel_nm[0] - 1.5, bank.channel_nm[-1] + 0.8, 0.002)
    rows = [0, 17, 63]
    res = bank.resonance_nm(p, 0.3, rows=rows)
    direct = np.stack([np.prod(bank._through(grid, res[k], (r, slice(None))), axis=-2) for k, r in enumerate(rows)])
    fast = bank.through_spectra(rows, grid, p, 0.3)
    np.testing.assert_allclose(fast, direct, rtol=1e-8, atol=1e-11)
    np.testing.assert_array_equal(bank.through_spectrum(17, grid, p, 0.3), fast[1])
    # a grid that is not uniform takes the direct formula, bit for bit
    odd = np.sort(np.random.default_rng(6).uniform(grid[0], grid[-1], 400))
    res_odd = np.stack([np.prod(bank._through(odd, res[k], (r, slice(None))), axis=-2) for k, r in enumerate(rows)])
    np.testing.assert_array_equal(bank.through_spectra(rows, odd, p, 0.3), res_odd)
