"""Measuring the one-ring model (Supplementary 4) on one ring of a chip: ``build_model``.

``build_model`` characterises ONE ring through the chip interface. Two procedures:

``procedure="readings"`` (default): one cold sweep of every row's spectrum (one sweep on a bench
that measures every row at once, ``chip.read_spectra``) gives the ring's distance from its laser
at P = 0 and its dip's width; the power meter then finds the P at which the resonance reaches
the laser (:func:`chil.control.model.tuning_curve.tuning_curve`: a doubling search into the dip's tail,
a dozen readings across the dip, a Lorentzian fit), so gamma = (laser - resonance) / P_res, and
the fitted dip gives [G_min, G_max]. One spectrum and about 25 readings.

``procedure="paper"``: as published,

1. tuning efficiency gamma: broadband row spectra while sweeping the ring's heater,
   the ring's resonance tracked from spectrum to spectrum, and a linear fit of
   resonance wavelength against P = I^2 (16 spectra);
2. gradient range [G_min, G_max]: the weight-vs-P tuning curve with the ring's own
   laser, finite differences (0.5 mA^2 steps).

In both, G_max is the steepest slope of the left branch and G_min the slope where the left
branch crosses ``w_high`` (0.9, which reproduces the paper's [0.02, 0.22] per mA^2 for a
Q = 10 000 ring). The result is used unchanged for every ring of the chip.
"""

from __future__ import annotations

import numpy as np

from chil.chip import Chip
from chil.control.model.lineshape import LORENTZ_MAX_SLOPE, scan_grid
from chil.control.model.one_ring import OneRingModel
from chil.control.model.spectra import dip_widths_nm, find_dips, robust_line_fit, track_dip
from chil.control.model.tuning_curve import tuning_curve

__all__ = ["build_model", "PROCEDURES"]


def measure_tuning_efficiency(chip: Chip, ring: tuple, *, p_sweep_mA2=None) -> dict:
    """Resonance of ``ring`` versus P from broadband row spectra; linear fit gives gamma."""
    i, j = ring
    p_max = float(chip.limits.p_max_mA2[i, j])
    p_sweep = np.linspace(0.0, 0.6 * p_max, 16) if p_sweep_mA2 is None else np.asarray(p_sweep_mA2, float)
    grid = scan_grid(chip.channel_wavelengths_nm)
    p = np.zeros(chip.control_shape)
    taken = []
    for value in p_sweep:
        p[..., i, j] = value
        chip.set_controls(p)
        taken.append(chip.read_spectrum(i, grid))
    spectra = np.asarray(taken)
    if spectra.ndim == 3:  # batched twin: use the first trial
        spectra = spectra[:, 0]
    res = track_dip(grid, spectra)
    ok = np.isfinite(res)
    if ok.sum() < 3:
        raise RuntimeError(f"could not track the resonance of ring {ring} in its row spectra")
    slope, intercept, _ = robust_line_fit(p_sweep, res)
    chip.set_controls(np.zeros(chip.control_shape))
    return {
        "p_mA2": p_sweep,
        "resonance_nm": res,
        "gamma_nm_per_mA2": float(slope),
        "resonance0_nm": float(intercept),
        "wavelength_nm": grid,
        "spectra": spectra,
    }


def measure_gradient_range(
    chip: Chip, ring: tuple, *, p_end_mA2: float, step_mA2: float = 0.5, n_average: int = 16, w_high: float = 0.9
) -> dict:
    """Weight-vs-P tuning curve of ``ring`` with its own laser; finite-difference slopes."""
    i, j = ring
    p_grid = np.arange(0.0, p_end_mA2 + step_mA2 / 2, step_mA2)
    x = np.zeros(chip.cols)
    x[j] = 1.0
    p = np.zeros(chip.control_shape)
    read = []
    for value in p_grid:
        p[..., i, j] = value
        chip.set_controls(p)
        y = chip.measure(x, n_average=n_average)
        read.append(np.asarray(y)[..., i].ravel()[0])
    chip.set_controls(np.zeros(chip.control_shape))
    w = np.asarray(read)
    slope = np.gradient(w, p_grid)
    bottom = int(np.argmin(w))
    if bottom < 3:
        raise RuntimeError(
            f"ring {ring} is already at or past resonance at P = 0 (weight minimum at the first sweep point); "
            "characterise a ring whose zero-current resonance is blue of its laser"
        )
    left = slice(0, bottom + 1)
    g_max = float(np.max(np.abs(slope[left])))
    w_left, s_left = w[left], np.abs(slope[left])
    above = np.nonzero(w_left >= w_high)[0]
    if len(above):
        k = above[-1]  # last point of the left branch still above w_high
        k1 = min(k + 1, bottom)
        g_min = float(np.interp(w_high, [w_left[k1], w_left[k]], [s_left[k1], s_left[k]]))
    else:
        g_min = float(s_left[0])
    return {
        "tuning_p_mA2": p_grid,
        "tuning_w": w,
        "tuning_slope_per_mA2": slope,
        "g_min_per_mA2": g_min,
        "g_max_per_mA2": g_max,
    }


def cold_spectra(chip: Chip, grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Every row's through-port spectrum at zero current, from ``chip.read_spectra`` (rows, L); and the grid (nm)."""
    grid = scan_grid(chip.channel_wavelengths_nm) if grid is None else np.asarray(grid, dtype=float)
    chip.set_controls(np.zeros(chip.control_shape))
    s = np.asarray(chip.read_spectra(grid))
    return (s if s.ndim == 2 else s[:, 0]), grid  # a batched twin: the first trial


def default_model_ring(chip: Chip, spectra=None, grid=None) -> tuple:
    """(row, last column) whose zero-current resonance is best separated from its row's others.

    ``spectra``, ``grid``: cold spectra already taken (``cold_spectra``); read here when omitted.
    """
    if spectra is None:
        spectra, grid = cold_spectra(chip, grid)
    gaps = []
    for s in spectra:
        dips = np.sort(find_dips(grid, s))
        if len(dips) != chip.cols:  # merged (aliased) or missing resonances: not a clean row
            gaps.append(-np.inf)
        else:
            gaps.append(dips[-1] - dips[-2] if len(dips) >= 2 else np.inf)
    return (int(np.argmax(gaps)), chip.cols - 1)


def cold_dip(grid, spectrum, laser_nm: float) -> tuple[float, float, float]:
    """The ring's cold resonance, dip width (nm) and depth: the reddest dip blue of its laser in its row's spectrum."""
    grid, spectrum = np.asarray(grid, dtype=float), np.asarray(spectrum, dtype=float)
    dips = np.sort(find_dips(grid, spectrum))
    blue = dips[dips < laser_nm]
    if blue.size == 0:
        raise RuntimeError(f"no resonance blue of the laser at {laser_nm:.4f} nm in the ring's cold row spectrum")
    k = int(np.argmin(np.abs(grid - blue[-1])))
    bottom = float(np.min(spectrum[max(k - 2, 0) : k + 3]))
    return float(blue[-1]), float(dip_widths_nm(grid, spectrum, blue[-1:])[0]), float(np.clip(1 - bottom, 0.3, 1.0))


def _slope_at(w_high: float, *, fwhm_mA2: float, depth: float, baseline: float, p_res_mA2: float) -> float:
    """|dw/dP| (1/mA^2) of the fitted dip where its left branch crosses ``w_high``; at P = 0 when the dip's
    baseline lies below ``w_high`` (the paper procedure's rule: the slope at the first point)."""
    level = w_high / baseline
    u2_zero = (2.0 * p_res_mA2 / fwhm_mA2) ** 2
    u2 = depth / (1.0 - level) - 1.0 if level < 1.0 else u2_zero
    u2 = min(max(u2, 0.0), u2_zero) if level >= 1.0 else max(u2, 0.0)
    u = np.sqrt(u2)
    return float(baseline * depth * 2.0 * u / (1.0 + u2) ** 2 * 2.0 / fwhm_mA2)


def _model_from_readings(chip: Chip, ring, *, w_high, n_average, spectra, grid) -> tuple[dict, dict]:
    """gamma, [G_min, G_max] and the model's data from one cold spectrum and a tuning curve of readings."""
    laser = float(chip.channel_wavelengths_nm[ring[1]])
    lam0, width, depth0 = cold_dip(grid, spectra[ring[0]], laser)
    curve = tuning_curve(chip, ring, detuning0_nm=laser - lam0, fwhm_nm=width, depth0=depth0, n_average=n_average)
    fw, a, b = curve["fwhm_mA2"], curve["depth"], curve["baseline"]
    p, w = curve["tuning_p_mA2"], curve["tuning_w"]
    fit = {
        "gamma_nm_per_mA2": curve["gamma_nm_per_mA2"],
        "g_max_per_mA2": 2.0 * LORENTZ_MAX_SLOPE * a * b / fw,
        "g_min_per_mA2": _slope_at(w_high, fwhm_mA2=fw, depth=a, baseline=b, p_res_mA2=curve["p_res_mA2"]),
    }
    with np.errstate(divide="ignore", invalid="ignore"):  # repeated heater settings give no slope (NaN)
        slope = np.gradient(w, p)
    data = {
        "p_mA2": np.array([0.0, curve["p_res_mA2"]]),
        "resonance_nm": np.array([lam0, laser]),
        "tuning_p_mA2": p,
        "tuning_w": w,
        "tuning_slope_per_mA2": slope,
        "cold_fwhm_nm": np.array(width),
        "fit_fwhm_mA2": np.array(fw),
        "fit_depth": np.array(a),
    }
    return fit, data


def _model_from_spectra(chip: Chip, ring, *, w_high, n_average) -> tuple[dict, dict]:
    """gamma from 16 spectra, [G_min, G_max] from a finite-difference tuning curve (the paper's procedure)."""
    tune = measure_tuning_efficiency(chip, ring)
    gamma = tune["gamma_nm_per_mA2"]
    if not gamma > 0:
        raise RuntimeError(
            f"measured tuning efficiency {gamma:.4g} nm/mA^2 is not positive; check the heater of ring {ring}"
        )
    laser = chip.channel_wavelengths_nm[ring[1]]
    p_res = (laser - tune["resonance0_nm"]) / gamma
    p_end = min(float(chip.limits.p_max_mA2[ring]), max(p_res, 0.0) + 0.5 / gamma)
    grad = measure_gradient_range(chip, ring, p_end_mA2=p_end, n_average=n_average, w_high=w_high)
    data = {k: tune[k] for k in ("p_mA2", "resonance_nm")}
    data.update({k: grad[k] for k in ("tuning_p_mA2", "tuning_w", "tuning_slope_per_mA2")})
    return {
        "gamma_nm_per_mA2": gamma,
        "g_min_per_mA2": grad["g_min_per_mA2"],
        "g_max_per_mA2": grad["g_max_per_mA2"],
    }, data


#: How ``build_model`` characterises its ring (module docstring).
PROCEDURES = ("readings", "paper")


def build_model(
    chip: Chip,
    *,
    ring: tuple | None = None,
    w_high: float = 0.9,
    p_switch_mA2: float = 20.0,
    n_average: int = 16,
    procedure: str = "readings",
    spectra=None,
    grid=None,
) -> OneRingModel:
    """Characterise ONE ring and return the shared model.

    The default ring is in the last column: no ring of a redder column sits near its laser,
    so its tuning curve at zero current on the other rings is free of spectral aliasing. Of
    the last-column rings, the one whose zero-current resonance is farthest from the other
    resonances of a row that shows all its resonances (one cold spectrum per row) is taken,
    so that its dip can be followed from the first heater step.

    procedure : "readings" (default: one cold sweep and about 25 readings) or "paper" (16 spectra and a
        finite-difference tuning curve, Supplementary 4); see the module docstring.
    spectra, grid : cold row spectra (rows, L) already taken at zero current on ``grid`` (nm), e.g. by the
        initialisation; read here when omitted.
    """
    if procedure not in PROCEDURES:
        raise ValueError(f"unknown model procedure {procedure!r}; allowed: {', '.join(PROCEDURES)}")
    if spectra is None and (procedure == "readings" or ring is None):
        spectra, grid = cold_spectra(chip, grid)
    ring = default_model_ring(chip, spectra, grid) if ring is None else tuple(int(v) for v in ring)
    if not (0 <= ring[0] < chip.rows and 0 <= ring[1] < chip.cols):
        raise ValueError(f"ring {ring} is outside the {chip.rows} x {chip.cols} bank")
    if procedure == "readings":
        fit, data = _model_from_readings(chip, ring, w_high=w_high, n_average=n_average, spectra=spectra, grid=grid)
    else:
        fit, data = _model_from_spectra(chip, ring, w_high=w_high, n_average=n_average)
    # the channel plan the model was taken with: where the row's other rings sit spectrally (chil-fast's tails)
    data["channel_wavelengths_nm"] = np.asarray(chip.channel_wavelengths_nm, dtype=float).copy()
    data["procedure"] = np.array(PROCEDURES.index(procedure))
    return OneRingModel(p_switch_mA2=p_switch_mA2, ring=ring, data=data, **fit)
