"""One ring's tuning curve from power-meter readings: where its resonance crosses its laser, how wide, how deep.

The one-ring model (Supplementary 4) needs the ring's tuning efficiency gamma (nm/mA^2) and the
shape of its weight-vs-P curve. The paper takes gamma from 16 broadband spectra while the heater
is swept; but one cold spectrum already gives the distance Delta = laser - resonance at P = 0
(nm) and the dip's width, and the power meter gives the P at which the resonance reaches the
laser, P_res: gamma = Delta / P_res. Readings cost milliseconds, a spectrum half a second.

``tuning_curve`` finds P_res in three moves, with the ring's own laser and every other heater off:

1. P doubles from ``p_first_mA2`` until the ring's weight falls ``enter_dip`` below its P = 0 value
   (the far tail of the dip, a few line widths from resonance; single readings); the Lorentzian
   tail there gives the remaining detuning and a first gamma;
2. ``n_fine`` readings across the predicted dip (P_res +- 1.5 line widths in P);
3. a Lorentzian in P, w = b (1 - A / (1 + (2 (P - P_res) / FWHM_P)^2)), fitted to every reading
   (scipy.optimize.least_squares), and one more reading at the fitted P_res for the dip's depth.

Pure readings through the chip interface; nothing here knows the chip's physics.
"""

from __future__ import annotations

import numpy as np

from chil.chip import Chip

__all__ = ["tuning_curve", "lorentzian_in_p", "fit_lorentzian_in_p"]


def lorentzian_in_p(p_mA2, *, p_res_mA2: float, fwhm_mA2: float, depth: float, baseline: float) -> np.ndarray:
    """Through-port weight of a ring tuned by P: a Lorentzian dip at P_res of width FWHM_P (mA^2)."""
    u = 2.0 * (np.asarray(p_mA2, dtype=float) - p_res_mA2) / fwhm_mA2
    return baseline * (1.0 - depth / (1.0 + u**2))


def fit_lorentzian_in_p(p_mA2, w, *, guess: dict) -> dict:
    """Least-squares Lorentzian (``lorentzian_in_p``) through readings (P, w), starting from ``guess``."""
    from scipy.optimize import least_squares

    p, w = np.asarray(p_mA2, dtype=float), np.asarray(w, dtype=float)
    x0 = [guess["p_res_mA2"], guess["fwhm_mA2"], guess["depth"], guess["baseline"]]
    lo = [p.min(), 1e-3 * x0[1], 0.05, 0.5]
    hi = [p.max(), 1e3 * x0[1], 1.0, 1.5]
    x0 = np.clip(x0, np.add(lo, 1e-12), np.subtract(hi, 1e-12))

    def residual(x):
        return lorentzian_in_p(p, p_res_mA2=x[0], fwhm_mA2=x[1], depth=x[2], baseline=x[3]) - w

    sol = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac")
    keys = ("p_res_mA2", "fwhm_mA2", "depth", "baseline")
    return {**dict(zip(keys, (float(v) for v in sol.x), strict=True)), "rms": float(np.sqrt(np.mean(sol.fun**2)))}


def _reader(chip: Chip, ring: tuple, n_average: int):
    i, j = ring
    x = np.zeros(chip.cols)
    x[j] = 1.0
    p = np.zeros(chip.control_shape)
    readings: list[tuple[float, float]] = []

    def read(value: float, n: int = n_average) -> float:
        p[..., i, j] = value
        chip.set_controls(p)
        w = float(np.asarray(chip.measure(x, n_average=n))[..., i].ravel()[0])
        readings.append((float(value), w))
        return w

    return read, readings


def _sorted(readings) -> tuple[np.ndarray, np.ndarray]:
    p, w = (np.asarray(v) for v in zip(*sorted(set(readings)), strict=True))
    return p, w


def tuning_curve(
    chip: Chip,
    ring: tuple,
    *,
    detuning0_nm: float,
    fwhm_nm: float,
    depth0: float = 0.9,
    n_average: int = 16,
    p_first_mA2: float = 0.5,
    enter_dip: float = 0.02,
    n_fine: int = 13,
    rounds: int = 3,
) -> dict:
    """P_res, width and depth of ``ring``'s dip in P from readings (module docstring).

    detuning0_nm : laser - resonance of the ring at P = 0 (nm, > 0: the resonance is blue of its laser),
        fwhm_nm and depth0 : the dip's width (nm) and depth there, all from a cold spectrum. Up to ``rounds``
        fine sweeps, each centred on the last fit, until the fitted P_res lies inside the sampled range.
    Returns the fit (p_res_mA2, fwhm_mA2, depth, baseline, rms), gamma_nm_per_mA2 = detuning0 / P_res,
    and every reading (tuning_p_mA2, tuning_w, sorted by P). Raises RuntimeError when the resonance
    does not reach the laser within the heater's limit.
    """
    if not detuning0_nm > 0:
        raise RuntimeError(
            f"ring {ring}: its cold resonance is not blue of its laser (laser - resonance = "
            f"{detuning0_nm:.4g} nm); characterise a ring whose zero-current resonance is blue of it"
        )
    p_max = float(chip.limits.p_max_mA2[ring])
    read, readings = _reader(chip, ring, n_average)
    interrupted = False
    try:
        base = read(0.0)
        value, w = p_first_mA2, base
        while True:
            w = read(min(value, p_max), 1)  # a 2 % dip stands far above one reading's noise
            if w < (1.0 - enter_dip) * base or value >= p_max:
                break
            value *= 2.0
        if w >= (1.0 - enter_dip) * base:
            raise RuntimeError(f"ring {ring}: its resonance did not reach its laser up to P = {p_max:.4g} mA^2")
        # the ring's own tail already dims its laser at P = 0 (the cold spectrum says how much): the dip's baseline
        tail0 = 1.0 - depth0 / (1.0 + (2.0 * detuning0_nm / fwhm_nm) ** 2)
        baseline = base / tail0
        # far-tail detuning at the first reading in the dip (left branch, Lorentzian of the cold width and depth)
        own = float(np.clip(w / baseline, 1.0 - depth0 + 1e-6, 0.999999))
        left_nm = 0.5 * fwhm_nm * np.sqrt(max(depth0 / (1.0 - own) - 1.0, 0.0))
        gamma = max(detuning0_nm - left_nm, 0.05 * detuning0_nm) / min(value, p_max)
        fit = {
            "p_res_mA2": min(detuning0_nm / gamma, p_max),
            "fwhm_mA2": fwhm_nm / gamma,
            "depth": depth0,
            "baseline": baseline,
        }
        for _ in range(int(rounds)):
            centre, width = fit["p_res_mA2"], fit["fwhm_mA2"]
            for v in np.linspace(centre - 1.5 * width, centre + 1.5 * width, n_fine):
                if 0.0 < v <= p_max:
                    read(float(v))
            p, ws = _sorted(readings)
            fit = fit_lorentzian_in_p(p, ws, guess=fit)
            expected_width = fwhm_nm * fit["p_res_mA2"] / detuning0_nm  # the cold width in P at the fitted gamma
            sane = fit["depth"] > 0.3 and 0.3 < fit["fwhm_mA2"] / expected_width < 3.0
            inside = p[p > 0].min() + 0.5 * fit["fwhm_mA2"] < fit["p_res_mA2"] < p.max() - 0.5 * fit["fwhm_mA2"]
            if sane and (inside or fit["p_res_mA2"] >= p_max):
                break
            if not sane:  # start again from the deepest reading so far
                lowest = float(p[int(np.argmin(ws))])
                fit = {
                    "p_res_mA2": lowest,
                    "fwhm_mA2": fwhm_nm * lowest / detuning0_nm,
                    "depth": depth0,
                    "baseline": baseline,
                }
        if 0.0 < fit["p_res_mA2"] <= p_max:
            read(fit["p_res_mA2"])  # the bottom of the dip: the model's depth
            p, ws = _sorted(readings)
            fit = fit_lorentzian_in_p(p, ws, guess=fit)
    except KeyboardInterrupt:  # Ctrl-C / SIGTERM: nothing is sent while it unwinds (the bench's safe state zeroes)
        interrupted = True
        raise
    finally:
        if not interrupted:
            chip.set_controls(np.zeros(chip.control_shape))
    return {**fit, "gamma_nm_per_mA2": detuning0_nm / fit["p_res_mA2"], "tuning_p_mA2": p, "tuning_w": ws}
