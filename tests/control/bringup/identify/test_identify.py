"""Ring identification by the chip: coded heater patterns, not assignment by order or nearest laser."""

import numpy as np
import pytest

import catalogue
from chil.control.bringup.identify.identify import RingMap, column_codes, identification_grid, identify, probe_patterns
from chil.control.bringup.identify.levels import level_codes
from chil.control.bringup.initialise import zero_current_resonances
from chil.control.model.build import build_model
from chil.twin import make_twin, paper_4x4
from chil.twin.faults import OpenHeater


def _err_mod_fsr(est, truth, fsr):
    e = np.asarray(est) - truth
    return (e + fsr / 2) % fsr - fsr / 2


def _nearest_laser(chip, grid=None):
    """Each ring gets the cold dip of its row nearest its own laser (the assumption issue 13 measured)."""
    from chil.control.model.spectra import find_dips

    grid = identification_grid(chip.channel_wavelengths_nm) if grid is None else grid
    chip.set_controls(np.zeros(chip.control_shape))
    spectra = np.asarray(chip.read_spectra(grid))
    out = np.zeros((chip.rows, chip.cols))
    for i, s in enumerate(spectra):
        dips = find_dips(grid, s)
        out[i] = [dips[np.argmin(np.abs(dips - lam))] for lam in chip.channel_wavelengths_nm]
    return out


def test_codes_are_balanced_odd_weight_codes_and_cost_grows_like_log_columns():
    for cols in (1, 2, 3, 4, 8, 16, 64, 128):
        codes = column_codes(cols)
        n_bits = codes.shape[0]
        assert n_bits % 2 == 1  # odd: no code is another's complement
        assert np.all(codes.sum(axis=0) == n_bits // 2)  # constant weight, never all zeros
        assert len({tuple(c) for c in codes.T}) == cols  # every column its own code
        assert np.ptp(codes.sum(axis=1)) <= max(1, cols // 10)  # each pattern heats about as many columns
        patterns, probes = probe_patterns(cols, 10.0)
        assert patterns.shape == (2 * n_bits + 1, cols) and np.all(patterns[0] == 0)
        assert n_bits <= np.log2(cols) + 4
    assert column_codes(128).shape[0] == 11  # 23 sweeps identify 128 columns of any number of rows


def test_level_codes_tell_every_column_apart_in_two_patterns_up_to_24_columns():
    for cols in (2, 4, 8, 16, 24, 64):
        codes = level_codes(cols)
        assert len({tuple(c) for c in codes.T}) == cols and np.all(codes.max(axis=0) > 0)  # distinct, never all 0
        assert codes.max() <= 4  # the highest level's probe within 0.8 P_max
        assert codes.shape[0] == (2 if cols <= 24 else 3)
    small = level_codes(8)
    assert np.all(np.count_nonzero(small, axis=0) == 1)  # up to 8 columns: each heated in one pattern only
    assert np.all(small[:, :-1].argmax(axis=0) != small[:, 1:].argmax(axis=0))  # neighbours in different ones


@pytest.mark.parametrize("code", ["binary", "levels"])
def test_identification_gets_every_ring_where_order_and_nearest_laser_assignment_fail(code):
    chip = catalogue.make("paper-spread")
    truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
    model = build_model(chip)
    by_order, _ = zero_current_resonances(chip)
    nearest = _nearest_laser(chip)
    assert np.sum(np.abs(_err_mod_fsr(by_order, truth, fsr)) > 0.1) >= 3  # mis-assigned rings
    assert np.sum(np.abs(_err_mod_fsr(nearest, truth, fsr)) > 0.1) >= 3
    before = chip.counters.snapshot()
    rmap = identify(chip, model, code=code)
    cost = chip.counters.since(before)
    assert np.all(rmap.found)
    assert np.max(np.abs(_err_mod_fsr(rmap.lambda0_nm, truth, fsr))) < 0.05  # every ring right
    if code == "binary":
        assert cost.spectra == 2 * column_codes(chip.cols).shape[0] + 1  # one multi-row sweep per pattern
    else:  # the cold sweep and one sweep per level pattern
        assert cost.spectra == 1 + level_codes(chip.cols).shape[0]
    assert rmap.fsr_estimate_nm == pytest.approx(np.median(fsr), rel=0.01)
    assert np.median(rmap.confidence) > 0.5
    assert rmap.shift_per_mA2_nm == pytest.approx(np.median(chip.bank.gamma_nm_per_mA2), rel=0.08)
    np.testing.assert_array_equal(chip.controls(), np.zeros((4, 4)))  # heaters left at 0


def test_identification_on_the_independent_chip_model():
    chip = catalogue.make_independent("indep-spread")
    truth = chip.fab.lambda0_nm
    fsr = truth**2 / 299792.458 * chip.fab.fsr_thz
    model = build_model(chip)
    by_order, _ = zero_current_resonances(chip)
    assert np.sum(np.abs(_err_mod_fsr(by_order, truth, fsr)) > 0.1) >= 3
    rmap = identify(chip, model)
    assert np.all(rmap.found)
    assert np.max(np.abs(_err_mod_fsr(rmap.lambda0_nm, truth, fsr))) < 0.05
    # its FSR grows as lambda^2 (equal spacing in frequency) and its heaters are slightly superlinear
    assert rmap.fsr_estimate_nm == pytest.approx(np.median(fsr), rel=0.01)


def test_rings_whose_dips_merge_are_told_apart():
    chip = catalogue.make("paper-spread", seed=4)
    truth = chip.bank.lambda0_nm
    gaps = np.abs(truth[:, :, None] - truth[:, None, :]) + np.eye(4)[None] * 9
    i, j, k = np.unravel_index(np.argmin(gaps), gaps.shape)
    assert gaps[i, j, k] < 0.4 * 0.154  # two rings of one row closer than half a line width: one dip
    rmap = identify(chip, build_model(chip))
    err = _err_mod_fsr(rmap.lambda0_nm, truth, chip.bank.fsr_nm)
    assert abs(err[i, j]) < 0.03 and abs(err[i, k]) < 0.03


def test_a_resonance_beyond_the_scan_is_found_one_fsr_away():
    chip = catalogue.make("paper-spread", seed=1)
    truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
    grid = identification_grid(chip.channel_wavelengths_nm, margin_nm=1.6)  # a window of 5.3 nm, FSR 4.5 nm
    outside = (truth < grid[0]) | (truth > grid[-1])
    assert np.any(outside)
    rmap = identify(chip, build_model(chip), grid=grid)
    assert np.all(rmap.found)
    err = _err_mod_fsr(rmap.lambda0_nm, truth, fsr)
    assert np.max(np.abs(err)) < 0.05
    assert np.all(np.abs(np.abs(rmap.lambda0_nm - truth)[outside] - fsr[outside]) < 0.05)  # the next order


def test_a_dip_no_heater_moves_is_reported_not_assigned():
    chip = make_twin(paper_4x4(spectrum_rows_per_sweep=4), seed=1)
    model = build_model(chip)
    chip.faults.append(OpenHeater([(2, 1)], shape=(4, 4)))
    rmap = identify(chip, model)
    assert not rmap.found[2, 1] and rmap.confidence[2, 1] == 0
    assert (2, 1) in rmap.low_confidence()
    assert any(abs(d - chip.bank.lambda0_nm[2, 1]) < 0.05 for d in rmap.unassigned_nm[2])
    others = np.ones((4, 4), bool)
    others[2, 1] = False
    assert np.all(rmap.found[others])


def test_ring_map_round_trips_through_its_dict():
    rmap = identify(catalogue.make("paper-quiet"), build_model(catalogue.make("paper-quiet")))
    import json

    from chil.files import to_jsonable

    back = RingMap.from_dict(json.loads(json.dumps(to_jsonable(rmap.as_dict()))))
    np.testing.assert_allclose(back.lambda0_nm, rmap.lambda0_nm)
    np.testing.assert_allclose(back.ring_crosstalk(), rmap.ring_crosstalk())
    assert back.counters.spectra == rmap.counters.spectra and back.window_nm == rmap.window_nm


def test_a_misplaced_ring_is_found_again_by_heating_it_alone():
    import dataclasses

    from chil.control.bringup.identify.verify import verify_rings

    chip = catalogue.make("paper-spread")
    rmap = identify(chip, build_model(chip))
    lam = rmap.lambda0_nm.copy()
    lam[1, 2] += 0.4  # as if it had been placed on a neighbour's dip
    conf = rmap.confidence.copy()
    conf[1, 2] = 0.2
    wrong = dataclasses.replace(rmap, lambda0_nm=lam, confidence=conf)
    before = chip.counters.snapshot()
    fixed = verify_rings(chip, wrong, [(1, 2), (3, 0)])
    assert chip.counters.since(before).spectra == 2  # the cold sweep and one sweep for both rows
    err = _err_mod_fsr(fixed.lambda0_nm, chip.bank.lambda0_nm, chip.bank.fsr_nm)
    assert abs(err[1, 2]) < 0.05 and abs(err[3, 0]) < 0.05 and fixed.confidence[1, 2] == 0.9
    np.testing.assert_array_equal(chip.controls(), np.zeros((4, 4)))


def test_a_large_die_is_identified_a_block_of_rows_at_a_time_with_the_same_map(monkeypatch):
    """Above IDENTIFY_BLOCK_ROWS rows every block sees the same coded patterns and reads only its own rows:
    the same cold resonances as one pass over every row, the same sweeps per row."""
    import chil.control.bringup.identify.identify as ident

    def run(block_rows):
        monkeypatch.setattr(ident, "IDENTIFY_BLOCK_ROWS", block_rows)
        chip = catalogue.make("gen-8x8")
        model = build_model(chip)
        spectra = chip.counters.spectra
        return identify(chip, model), chip.counters.spectra - spectra, chip

    whole, n_whole, chip = run(64)
    blocks, n_blocks, _ = run(3)  # blocks of 3, 3 and 2 rows
    assert blocks.shape == whole.shape == (8, 8)
    assert n_blocks == n_whole
    truth, fsr = chip.bank.lambda0_nm, chip.bank.fsr_nm
    assert np.all(np.abs(_err_mod_fsr(blocks.lambda0_nm, truth, fsr)) < 0.05)
    np.testing.assert_allclose(blocks.lambda0_nm, whole.lambda0_nm, atol=0.01)
    assert len(blocks.unassigned_nm) == 8
    assert blocks.shift_per_mA2_nm == pytest.approx(whole.shift_per_mA2_nm, rel=0.05)


def test_a_ring_crosstalk_far_from_the_others_is_not_believed():
    """A ring whose dip met another in a coded spectrum can read several times the crosstalk of the others
    (seen at 0.05 nm of spread: 5.5 x, which put a planned ring 0.7 nm short of its laser); the chip's
    fraction stands in for it, while the edge rings' smaller own values are kept."""
    import dataclasses

    chip = catalogue.make("paper-spread")
    rmap = identify(chip, build_model(chip))
    own = np.full(rmap.shape, 0.0092)
    own[0, 0], own[2, 1], own[3, 3] = 0.0078, 0.0509, np.nan
    out = dataclasses.replace(rmap, ring_crosstalk_fraction=own, crosstalk_fraction=0.0091).ring_crosstalk()
    assert out[0, 0] == 0.0078 and out[1, 1] == 0.0092
    assert out[2, 1] == 0.0091 and out[3, 3] == 0.0091
