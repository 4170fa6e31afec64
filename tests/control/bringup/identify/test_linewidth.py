"""The rings' line width from the cold dips that hold one ring each, where most dips merge (issue 13, item 6)."""

import numpy as np

from chil.control.bringup.identify.decode import cold_linewidth_nm, single_dip_linewidth_nm
from chil.control.bringup.identify.identify import _first_trial, identification_grid, identify
from chil.control.model.build import build_model
from chil.experiments.compare import compare_params
from chil.physics import ring as ringphys
from chil.twin import make_twin


def _true_fwhm(bank) -> float:
    return float(np.median(ringphys.fwhm_nm(r1=bank.r1, r2=bank.r2, a=bank.a, fsr_nm=bank.fsr_nm)))


def test_line_width_from_single_dips_where_most_dips_merge():
    # paper-like 4 x 4 at 0.5 nm of spread, a die where most cold dips hold two or three rings
    chip = make_twin(compare_params(4, 4).with_overrides(fab_resonance_sigma_nm=0.5), seed=5)
    grid = identification_grid(chip.channel_wavelengths_nm)
    cold = _first_trial(chip.read_spectra(grid))
    truth = _true_fwhm(chip.bank)
    assert cold_linewidth_nm(grid, cold) > 1.3 * truth  # the lower quartile of half-depth widths is inflated
    assert abs(single_dip_linewidth_nm(grid, cold) / truth - 1) < 0.08
    rmap = identify(chip, build_model(chip))
    assert abs(rmap.fwhm_nm / truth - 1) < 0.08 and rmap.fwhm_nm == rmap.cold_fwhm_nm


def test_line_width_on_the_independent_model():
    from independent_chip import C_NM_THZ, make_independent

    chip = make_independent(4, 4, seed=2, sigma_nm=0.4, tunable=True)
    grid = identification_grid(chip.channel_wavelengths_nm)
    cold = _first_trial(chip.read_spectra(grid))
    truth = float(np.median(chip.fab.fwhm_thz * chip.fab.lambda0_nm**2 / C_NM_THZ))
    assert abs(single_dip_linewidth_nm(grid, cold) / truth - 1) < 0.08
