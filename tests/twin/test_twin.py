"""The twin: bank physics, chip interface, limits, clock, parameters."""

import numpy as np
import pytest

import catalogue
from chil.chip import LimitError
from chil.twin import WeightBank, generated_bank, make_twin, paper_4x4, parse_param, preset


def test_same_seed_same_chip_different_seed_different_chip():
    a, b, c = (make_twin(paper_4x4(), seed=s).bank for s in (4, 4, 5))
    np.testing.assert_array_equal(a.lambda0_nm, b.lambda0_nm)
    assert not np.allclose(a.lambda0_nm, c.lambda0_nm)


def test_resonance_shift_is_linear_in_p_without_crosstalk():
    bank = make_twin(paper_4x4(crosstalk_scale=0.0), seed=1).bank
    p = np.zeros((4, 4))
    shifts = []
    for v in (0.0, 10.0, 20.0, 40.0):
        p[1, 2] = v
        shifts.append(bank.resonance_nm(p)[1, 2] - bank.lambda0_nm[1, 2])
    np.testing.assert_allclose(shifts, bank.gamma_nm_per_mA2[1, 2] * np.array([0, 10, 20, 40]), rtol=1e-12)


def test_heating_one_ring_red_shifts_its_neighbours_less():
    bank = make_twin(paper_4x4(), seed=1).bank
    p = np.zeros((4, 4))
    p[0, 0] = 50.0
    shift = bank.resonance_nm(p) - bank.lambda0_nm
    assert shift[0, 0] > 10 * shift[0, 1] > 0
    assert shift[0, 1] > shift[0, 3] > 0  # decays with distance


def test_weights_include_the_other_rings_tails():
    bank = make_twin(paper_4x4(), seed=1).bank
    p = (bank.channel_nm - bank.lambda0_nm) / bank.gamma_nm_per_mA2  # roughly on resonance
    w = bank.weights(np.clip(p, 0, None))
    assert np.all((w >= 0) & (w <= 1))
    res = bank.resonance_nm(p)
    alone = bank._through(bank.channel_nm, res)  # (m, ring, channel)
    np.testing.assert_allclose(w, np.prod(alone, axis=-2))
    assert np.all(w <= np.einsum("ijj->ij", alone) + 1e-12)


def test_temperature_red_shifts_every_ring():
    bank = make_twin(paper_4x4(), seed=1).bank
    d = bank.resonance_nm(np.zeros((4, 4)), 2.0) - bank.resonance_nm(np.zeros((4, 4)), 0.0)
    np.testing.assert_allclose(d, 2.0 * bank.dlambda_dT_nm_per_K)
    assert np.all(np.abs(d - 0.16) < 0.01)


def test_zero_current_resonances_sit_blue_of_their_lasers():
    for seed in range(5):
        bank = make_twin(generated_bank(rows=8, cols=8), seed=seed).bank
        assert np.all(bank.lambda0_nm < bank.channel_nm)


def test_batched_twin_evaluates_independent_trials():
    chip = catalogue.make("paper", batch=3)
    chip.set_controls(np.zeros((3, 4, 4)))
    y = chip.measure(np.eye(4)[0])
    assert y.shape == (3, 4)
    assert not np.allclose(y[0], y[1])  # independent noise


def test_limits_are_refused_before_anything_is_applied():
    chip = catalogue.make("paper")
    p = np.full((4, 4), 5.0)
    chip.set_controls(p)
    before = chip.counters.snapshot()
    bad = p.copy()
    bad[2, 1] = chip.params.p_max_mA2 * 1.5
    with pytest.raises(LimitError, match=r"ring \(2, 1\) exceeds its limit"):
        chip.set_controls(bad)
    bad[2, 1] = np.nan
    with pytest.raises(LimitError, match="NaN"):
        chip.set_controls(bad)
    with pytest.raises(LimitError, match="budget"):
        make_twin(paper_4x4(total_power_budget_mW=100.0), seed=1).set_controls(np.full((4, 4), 20.0))
    np.testing.assert_array_equal(chip.controls(), p)
    assert chip.counters.control_updates == before.control_updates


def test_bench_clock_charges_settle_integration_and_sweep_time():
    chip = catalogue.make("paper")
    pr = chip.params
    chip.set_controls(np.zeros((4, 4)))
    chip.measure(np.eye(4)[0], n_average=4)
    chip.read_spectrum(0, np.linspace(1540, 1545, 11))
    expected = pr.settle_time_s + 4 * pr.integration_time_s + pr.spectrum_time_s
    assert chip.counters.lab_time_s == pytest.approx(expected)
    assert (chip.counters.readings, chip.counters.spectra, chip.counters.control_updates) == (1, 1, 1)


def test_averaging_reduces_reading_noise():
    chip = catalogue.make("paper")
    chip.set_controls(np.zeros((4, 4)))
    x = np.eye(4)[3]
    single = np.std([chip.measure(x)[0] for _ in range(200)])
    averaged = np.std([chip.measure(x, n_average=16)[0] for _ in range(200)])
    assert averaged < single / 2.5


def test_sub_bank_is_the_same_fabricated_rings():
    bank = catalogue.make("paper").bank
    sub = bank.sub_bank(2, 1)
    assert sub.shape == (2, 1)
    np.testing.assert_array_equal(sub.lambda0_nm, bank.lambda0_nm[:2, :1])
    np.testing.assert_array_equal(sub.crosstalk.matrix, bank.crosstalk.matrix[np.ix_([0, 4], [0, 4])])


def test_param_overrides_and_errors():
    assert parse_param("crosstalk_scale=1.5") == ("crosstalk_scale", 1.5)
    assert parse_param("wavelengths_nm=1,2") == ("wavelengths_nm", (1.0, 2.0))
    with pytest.raises(ValueError, match="unknown parameter 'crosstalk_scal'. Did you mean crosstalk_scale"):
        parse_param("crosstalk_scal=1")
    with pytest.raises(ValueError, match="expects float"):
        parse_param("q_loaded=high")
    with pytest.raises(ValueError, match=r"q_loaded = -5.0  is outside the allowed range"):
        paper_4x4(q_loaded=-5.0)
    with pytest.raises(ValueError, match="wavelengths_nm has 4 entries but cols = 2"):
        paper_4x4(cols=2)
    with pytest.raises(ValueError, match="unknown preset 'paper4x4'"):
        preset("paper4x4")


def test_fabricate_needs_a_generator():
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        WeightBank.fabricate(paper_4x4(), 42)


# ---------------------------------------------------------------------- multi-row spectra
def test_read_spectra_one_row_per_sweep_matches_row_by_row_reads():
    grid = np.linspace(1540.5, 1545.0, 901)
    a, b = catalogue.make("paper"), catalogue.make("paper")
    for chip in (a, b):
        chip.set_controls(np.full((4, 4), 3.0))
    many = a.read_spectra(grid)
    single = np.stack([b.read_spectrum(i, grid) for i in range(4)])
    np.testing.assert_array_equal(many, single)  # same noise stream, same clock
    assert a.counters.spectra == b.counters.spectra == 4
    assert a.counters.lab_time_s == pytest.approx(b.counters.lab_time_s)


def test_read_spectra_charges_one_sweep_when_the_bench_reads_every_row_at_once():
    chip = make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=1)
    chip.set_controls(np.zeros((4, 4)))
    before = chip.counters.snapshot()
    grid = np.linspace(1540.5, 1545.0, 451)
    s = chip.read_spectra(grid)
    cost = chip.counters.since(before)
    assert s.shape == (4, 451) and cost.spectra == 1
    assert cost.lab_time_s == pytest.approx(chip.params.spectrum_time_s)
    exact = np.stack([chip.bank.through_spectrum(i, grid, np.zeros((4, 4))) for i in range(4)])
    assert np.max(np.abs(s - exact)) < 6 * chip.params.osa_noise
    two = make_twin(paper_4x4(spectrum_rows_per_sweep=2), seed=1)
    assert two.read_spectra(grid, rows=[3, 0, 2]).shape == (3, 451) and two.counters.spectra == 2
    batched = make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=1, batch=3)
    assert batched.read_spectra(grid, rows=[1, 2]).shape == (2, 3, 451)
    with pytest.raises(ValueError, match="out of range"):
        chip.read_spectra(grid, rows=[4])


# ---------------------------------------------------------------------- tunable lasers
def test_tuned_lasers_move_the_channels_the_bank_is_evaluated_at():
    chip = make_twin(catalogue.params("paper-2x1").with_overrides(relative_power_noise=0.0), seed=2)
    tuning = chip.laser_tuning
    assert tuning is not None and np.all(tuning.min_nm < chip.channel_wavelengths_nm)
    p = np.zeros((2, 1))
    chip.set_controls(p)
    w_before = chip.measure(np.ones(1))
    # put the channel on ring (0, 0)'s cold resonance: its weight drops to the dip bottom
    new = chip.bank.lambda0_nm[0, :1].copy()
    t0 = chip.counters.lab_time_s
    chip.set_channel_wavelengths(new)
    assert chip.counters.lab_time_s - t0 == pytest.approx(chip.params.laser_settle_time_s)
    np.testing.assert_allclose(chip.channel_wavelengths_nm, new, atol=chip.params.laser_step_nm)
    np.testing.assert_allclose(chip.bank.channel_nm, chip.channel_wavelengths_nm)
    w_after = chip.measure(np.ones(1))
    assert w_after[0] < 0.2 < w_before[0]
    np.testing.assert_allclose(chip.true_weights(p), chip.bank.weights(p, chip.delta_T_K()))
    # a trial chip on the same bank sees the tuned channels
    from chil.twin import TwinChip

    trial = TwinChip(chip.bank, np.random.default_rng(0), batch=2)
    np.testing.assert_allclose(trial.channel_wavelengths_nm, chip.channel_wavelengths_nm)


def test_laser_tuning_is_refused_before_anything_is_tuned():
    from chil.chip import LimitError

    chip = catalogue.make("paper")
    before = chip.channel_wavelengths_nm.copy()
    with pytest.raises(LimitError, match="outside its laser's tuning range"):
        chip.set_channel_wavelengths([1400.0, 1542.9, 1543.6, 1544.3])
    with pytest.raises(ValueError, match="increase"):
        chip.set_channel_wavelengths(before[::-1])
    np.testing.assert_array_equal(chip.channel_wavelengths_nm, before)
    fixed = make_twin(paper_4x4(tunable_lasers=0), seed=1)
    assert fixed.laser_tuning is None
    with pytest.raises(LimitError, match="fixed"):
        fixed.set_channel_wavelengths(before + 0.1)
    with pytest.raises(ValueError, match="laser tuning range is empty"):
        paper_4x4(laser_min_nm=1600.0, laser_max_nm=1500.0)


# ---------------------------------------------------------------------- die gradient
def test_die_gradient_adds_a_plane_and_a_bowl_about_the_array_centre():
    from chil.twin.layout import die_gradient_nm, ring_positions_um

    base = generated_bank(rows=8, cols=8, fab_resonance_sigma_nm=0.0)
    flat = make_twin(base, seed=3).bank.lambda0_nm
    tilted = make_twin(base.with_overrides(fab_tilt_nm_per_mm=2.0), seed=3).bank
    d = (tilted.lambda0_nm - flat).ravel()
    pos_mm = (tilted.positions_um - tilted.positions_um.mean(axis=0)) * 1e-3
    coef, *_ = np.linalg.lstsq(np.c_[pos_mm, np.ones(len(d))], d, rcond=None)
    assert np.hypot(coef[0], coef[1]) == pytest.approx(2.0, rel=1e-9)  # |tilt| in nm/mm, direction drawn per die
    assert abs(np.mean(d)) < 1e-12
    # the spread's draws are unchanged by the gradient (it is drawn last)
    spread = paper_4x4(fab_tilt_nm_per_mm=0.5)
    a, b = make_twin(paper_4x4(), seed=5).bank, make_twin(spread, seed=5).bank
    np.testing.assert_allclose(a.gamma_nm_per_mA2, b.gamma_nm_per_mA2)
    assert 0 < np.max(np.abs(a.lambda0_nm - b.lambda0_nm)) < 0.5 * 0.25
    pos = ring_positions_um(rows=3, cols=3, pitch_x_um=1000.0, pitch_y_um=1000.0)
    bow = die_gradient_nm(positions_um=pos, tilt_nm_per_mm=0.0, bow_nm_per_mm2=1.0)
    assert bow[4] == pytest.approx(-np.mean(np.sum((pos - pos.mean(0)) ** 2, 1)) * 1e-6)
    assert bow[0] - bow[4] == pytest.approx(2.0)  # corner at r^2 = 2 mm^2


def test_read_spectra_of_a_large_bank_matches_row_by_row_reads_with_faults_and_drift():
    """The rows of sweeps at the same controls are evaluated together: the clock, temperature and noise stay
    sweep by sweep (a temperature jump in the middle of the read is seen from that sweep on), and a heater fault
    (controls that are not the commanded ones) is evaluated sweep by sweep."""
    from chil.twin.faults import OpenHeater, TemperatureJump

    params = generated_bank(rows=64, cols=16).with_overrides(ambient_wander_K_per_sqrt_s=0.02)
    grid = np.arange(1545.0, 1552.0, 0.004)
    for fault in (
        lambda c: TemperatureJump(jump_K=0.3, start_s=c.counters.lab_time_s + 20.0),
        lambda c: OpenHeater([(40, 3)], shape=c.control_shape),
    ):
        a, b = make_twin(params, seed=7), make_twin(params, seed=7)
        for chip in (a, b):
            chip.set_controls(np.full(chip.control_shape, 4.0))
            chip.faults.append(fault(chip))
        many = a.read_spectra(grid)
        single = np.stack([b.read_spectrum(i, grid) for i in range(a.rows)])
        np.testing.assert_array_equal(many, single)
        assert a.counters.lab_time_s == pytest.approx(b.counters.lab_time_s)
