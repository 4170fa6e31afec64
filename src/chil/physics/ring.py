"""Add-drop microring resonator: pure transfer functions.

All functions are pure, keyword-only, vectorised (numpy broadcasting) and carry
units in their argument names. The formulas are the standard add-drop ring
relations, e.g. W. Bogaerts et al., "Silicon microring resonators",
Laser & Photonics Reviews 6, 47-73 (2012), eqs. (2)-(4) and (7)-(9).

Symbols
-------
r1, r2 : self-coupling (field) coefficients of the input and drop couplers.
a      : single-pass (round-trip) field amplitude transmission, a = exp(-alpha L / 2).
phi    : round-trip phase, phi = 2 pi n_eff L / lambda. Resonance at phi = 2 pi m.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "round_trip_phase",
    "through_power",
    "drop_power",
    "fsr_nm",
    "fwhm_nm",
    "loaded_q",
    "round_trip_amplitude",
    "self_coupling_for_q",
    "resonance_shift_from_radius_nm",
]


def round_trip_phase(*, wavelength_nm, resonance_nm, fsr_nm):
    """Round-trip phase offset from the nearest resonance, in radians.

    Linearised dispersion about the resonance: phi = 2 pi (lambda - lambda_res) / FSR,
    which is exact at every resonance and periodic with the FSR.
    """
    return 2.0 * np.pi * (np.asarray(wavelength_nm) - resonance_nm) / fsr_nm


def _denominator(*, r1, r2, a, cross):
    """1 - 2 r1 r2 a cos(phi) + (r1 r2 a)^2, from ``cross`` = 2 r1 r2 a cos(phi)."""
    return 1.0 - cross + (r1 * r2 * a) ** 2


def through_power(*, r1, r2, a, phi):
    """Through-port power transmission (dimensionless, 0..1) of an add-drop ring."""
    cross = 2.0 * r1 * r2 * a * np.cos(phi)  # shared by numerator and denominator
    num = (r2 * a) ** 2 - cross + r1**2
    return num / _denominator(r1=r1, r2=r2, a=a, cross=cross)


def drop_power(*, r1, r2, a, phi):
    """Drop-port power transmission (dimensionless, 0..1) of an add-drop ring."""
    num = (1.0 - r1**2) * (1.0 - r2**2) * a
    return num / _denominator(r1=r1, r2=r2, a=a, cross=2.0 * r1 * r2 * a * np.cos(phi))


def fsr_nm(*, wavelength_nm, group_index, radius_um):
    """Free spectral range in nm: FSR = lambda^2 / (n_g L), L = 2 pi R."""
    length_nm = 2.0 * np.pi * np.asarray(radius_um) * 1e3
    return np.asarray(wavelength_nm) ** 2 / (group_index * length_nm)


def fwhm_nm(*, r1, r2, a, fsr_nm):
    """Resonance full width at half maximum in nm (Bogaerts 2012, eq. 8)."""
    x = r1 * r2 * a
    return (1.0 - x) * fsr_nm / (np.pi * np.sqrt(x))


def loaded_q(*, wavelength_nm, r1, r2, a, fsr_nm):
    """Loaded quality factor Q = lambda / FWHM (dimensionless)."""
    return np.asarray(wavelength_nm) / fwhm_nm(r1=r1, r2=r2, a=a, fsr_nm=fsr_nm)


def round_trip_amplitude(*, loss_dB_per_cm, radius_um):
    """Round-trip field amplitude a = 10^(-loss L / 20) for a ring of radius R."""
    length_cm = 2.0 * np.pi * np.asarray(radius_um) * 1e-4
    return 10.0 ** (-np.asarray(loss_dB_per_cm) * length_cm / 20.0)


def self_coupling_for_q(*, q_loaded, wavelength_nm, fsr_nm, a):
    """Symmetric self-coupling r = r1 = r2 that gives a loaded Q for round-trip amplitude a.

    Solves (1 - x) / sqrt(x) = pi FWHM / FSR for x = r^2 a, with FWHM = lambda / Q.
    """
    c = np.pi * (np.asarray(wavelength_nm) / np.asarray(q_loaded)) / np.asarray(fsr_nm)
    # (1 - x) = c sqrt(x)  ->  s = sqrt(x) solves s^2 + c s - 1 = 0
    s = (-c + np.sqrt(c**2 + 4.0)) / 2.0
    x = s**2
    r2 = x / np.asarray(a)
    if np.any(r2 >= 1.0):
        raise ValueError(
            "self_coupling_for_q: the requested loaded Q is higher than the intrinsic Q "
            "allowed by the propagation loss; lower q_loaded or loss_dB_per_cm"
        )
    return np.sqrt(r2)


def resonance_shift_from_radius_nm(*, wavelength_nm, delta_radius_um, radius_um, effective_index, group_index):
    """Resonance shift caused by a radius change: d lambda = lambda (dR / R) n_eff / n_g, in nm."""
    return (
        np.asarray(wavelength_nm)
        * (np.asarray(delta_radius_um) / np.asarray(radius_um))
        * effective_index
        / group_index
    )
