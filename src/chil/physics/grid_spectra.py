"""Through-port spectra of rows of rings on a uniform wavelength grid, without a cosine per ring and sample.

A row's through port is the product of its rings' transmissions (:func:`chil.physics.ring.through_power`),

    T(lambda_k) = prod_i (b_i - c_i cos phi_ik) / (d_i - c_i cos phi_ik),
    phi_ik = 2 pi (lambda_k - lambda_res,i) / FSR_i,

with b = (r2 a)^2 + r1^2, c = 2 r1 r2 a, d = 1 + (r1 r2 a)^2. On a uniform grid lambda_k = start + k step the phase
is linear in k, phi_ik = alpha_i + k beta_i, and with k = q B + s the angle-addition formula gives the denominator

    d_i - c_i cos phi_ik = d_i - c_i cos(alpha_i + qB beta_i) cos(s beta_i) + c_i sin(alpha_i + qB beta_i) sin(s beta_i)

from tables of about 2 sqrt(L) cosines and sines per ring for L samples instead of L (themselves built the same
way from about 4 L^(1/4)), a product of a (sqrt L, 3) and a (3, sqrt L) matrix per ring; the numerator is the
denominator less d_i - b_i. The result equals the direct
evaluation to rounding: both are within about 1e-12 of a long-double evaluation (each rounds the phase of a
wavelength some ten free spectral ranges from its ring's resonance).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["uniform_step_nm", "through_product_on_grid"]

#: Ring-samples per chunk of the product (rows x rings x samples): a chunk's few arrays stay in the processor's cache.
CHUNK_SAMPLES = 2**17


def uniform_step_nm(wavelength_nm, *, tolerance_nm: float = 1e-9) -> float | None:
    """The step (nm) of a uniform ascending grid of at least two samples, or None when the grid is not one
    (a sample further than ``tolerance_nm`` from start + k step)."""
    wl = np.asarray(wavelength_nm, dtype=float)
    if wl.ndim != 1 or wl.size < 2:
        return None
    step = (wl[-1] - wl[0]) / (wl.size - 1)
    if not step > 0:
        return None
    ideal = wl[0] + step * np.arange(wl.size)
    return float(step) if float(np.max(np.abs(wl - ideal))) <= tolerance_nm else None


def _cis(start, step, count: int):
    """cos and sin of start + j step (…, count), j < count, from about 2 sqrt(count) cosines and sines (the same
    angle addition, one level down)."""
    inner = math.isqrt(max(count - 1, 0)) + 1
    outer = -(-count // inner)
    coarse = start[..., None] + (inner * step)[..., None] * np.arange(outer)
    fine = step[..., None] * np.arange(inner)
    cu, su, cv, sv = (
        np.cos(coarse)[..., None],
        np.sin(coarse)[..., None],
        np.cos(fine)[..., None, :],
        np.sin(fine)[..., None, :],
    )
    shape = start.shape + (outer * inner,)
    return (cu * cv - su * sv).reshape(shape)[..., :count], (su * cv + cu * sv).reshape(shape)[..., :count]


def _angle_tables(alpha, beta, block: int, blocks: int):
    """cos, sin of alpha + q block beta (…, n, blocks) and of s beta (…, n, block)."""
    return _cis(alpha, block * beta, blocks) + _cis(np.zeros_like(beta), beta, block)


def through_product_on_grid(*, r1, r2, a, resonance_nm, fsr_nm, start_nm: float, step_nm: float, points: int):
    """Through-port power (…, points) of rows of rings: the product over the last axis of ``resonance_nm``
    (…, n) of every ring's add-drop through transmission at lambda_k = ``start_nm`` + k ``step_nm`` (nm).

    ``r1``, ``r2``, ``a`` (field coefficients) and ``fsr_nm`` broadcast against ``resonance_nm``.
    """
    res = np.asarray(resonance_nm, dtype=float)
    r1, r2, a, fsr = (np.broadcast_to(np.asarray(v, dtype=float), res.shape) for v in (r1, r2, a, fsr_nm))
    lead, n = res.shape[:-1], res.shape[-1]
    res, r1, r2, a, fsr = (v.reshape(-1, n) for v in (res, r1, r2, a, fsr))
    x = r1 * r2 * a
    c, d = 2.0 * x, 1.0 + x**2
    block = max(1, math.isqrt(max(int(points) - 1, 0)) + 1)
    blocks = -(-int(points) // block)
    cos_q, sin_q, cos_s, sin_s = _angle_tables(
        2.0 * np.pi * (start_nm - res) / fsr, 2.0 * np.pi * step_nm / fsr, block, blocks
    )
    # the denominator of every ring and sample as a product of small matrices: [c sin A_q, -c cos A_q, d] (blocks, 3)
    # times [sin s beta, cos s beta, 1] (3, block), per ring
    left = np.stack([c[..., None] * sin_q, -c[..., None] * cos_q, np.broadcast_to(d[..., None], cos_q.shape)], axis=-1)
    right = np.stack([sin_s, cos_s, np.ones_like(cos_s)], axis=-2)
    e = (d - ((r2 * a) ** 2 + r1**2))[..., None, None]  # d - b: the numerator is den - e
    out = np.empty((res.shape[0], blocks, block))
    rows = max(1, CHUNK_SAMPLES // (n * blocks * block))
    for lo in range(0, res.shape[0], rows):
        den = np.matmul(left[lo : lo + rows], right[lo : lo + rows])  # (rows, n, blocks, block)
        work = den - e[lo : lo + rows]
        work /= den
        np.prod(work, axis=1, out=out[lo : lo + rows])
    return out.reshape(res.shape[0], -1)[:, : int(points)].reshape(*lead, int(points))
