"""Cosine and sine of a ring's round-trip phase, rotated by the temperature's small share.

A reading at controls p and temperature offset dT sees ring k at the round-trip phase

    theta_k = 2 pi (lambda0_k + gamma_k H_k(p)) / FSR_k  +  2 pi (dlambda/dT)_k dT / FSR_k
            = theta_heat_k + x_k,

with H = X p the crosstalk heating. Every reading at one setting shares theta_heat (its cosine and sine are
computed once per setting, :meth:`chil.twin.bank.WeightBank.heater_phase`); only x, a few milliradians
for the temperature wander of a reading, changes from reading to reading. ``rotated`` turns the cached
pair by x with the angle-addition formula and the Taylor series of cos x and sin x (Horner form), which
for |x| <= ``SERIES_MAX_RAD`` are exact to below 1e-17; a ring further away (a temperature ramp of
several kelvin) takes ``numpy.cos``/``numpy.sin`` of its whole phase. Both ways are evaluated entry by
entry, so a batch of readings gives the same numbers as the readings one by one.

Against ``numpy.cos(theta_heat + x)`` the results differ by about 1e-13: the rounding of theta (~650 rad)
to a double, which the rotation avoids.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SERIES_MAX_RAD", "rotated"]

#: Largest |x| (rad) rotated by the series; the next terms are below 3e-20 (cos) and 1e-22 (sin) there.
SERIES_MAX_RAD = 0.05
_COS = tuple((-1) ** k / math.factorial(2 * k) for k in range(5))  # 1 - x^2/2 + ... + x^8/8!
_SIN = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(5))  # 1 - x^2/3! + ... + x^8/9! (times x)


def _series(coefficients, x2) -> np.ndarray:
    out = np.full(x2.shape, coefficients[-1])
    for c in coefficients[-2::-1]:
        out *= x2
        out += c
    return out


def rotated(*, cos_rad, sin_rad, by_rad, theta_rad=None) -> tuple[np.ndarray, np.ndarray]:
    """(cos(a + x), sin(a + x)) from cos a = ``cos_rad``, sin a = ``sin_rad`` and x = ``by_rad`` (broadcast).

    Entries with |x| > SERIES_MAX_RAD are computed directly from the angle a + x, which needs a:
    ``theta_rad`` (same shape as the result); without it every x must be small.
    """
    x = np.asarray(by_rad, dtype=float)
    shape = np.broadcast_shapes(np.shape(cos_rad), x.shape)
    x = np.broadcast_to(x, shape)
    x2 = x * x
    cx, sx = _series(_COS, x2), _series(_SIN, x2)
    sx *= x
    cos_out = cos_rad * cx - sin_rad * sx
    sin_out = sin_rad * cx + cos_rad * sx
    far = np.abs(x) > SERIES_MAX_RAD
    if far.any():
        if theta_rad is None:
            raise ValueError(f"a rotation by more than {SERIES_MAX_RAD} rad needs the angle itself (theta_rad)")
        angle = np.broadcast_to(theta_rad, shape)[far] + x[far]
        cos_out[far], sin_out[far] = np.cos(angle), np.sin(angle)
    return cos_out, sin_out
