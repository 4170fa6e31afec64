"""Through-port spectra of rows of rings on a uniform wavelength grid, without a cosine per ring and sample.

A row's through port is the product of its rings' transmissions (:func:`chil.physics.ring.through_power`),

    T(lambda_k) = prod_i (b_i - c_i cos phi_ik) / (d_i - c_i cos phi_ik),
    phi_ik = 2 pi (lambda_k - lambda_res,i) / FSR_i,

with b = (r2 a)^2 + r1^2, c = 2 r1 r2 a, d = 1 + (r1 r2 a)^2. On a uniform grid lambda_k = start + k step the phase
is linear in k, phi_ik = alpha_i + k beta_i, and with k = q B + s the angle-addition formula gives the denominator

    d_i - c_i cos phi_ik = d_i - c_i cos(alpha_i + qB beta_i) cos(s beta_i) + c_i sin(alpha_i + qB beta_i) sin(s beta_i)

from tables of about 2 sqrt(L) cosines and sines per ring for L samples instead of L (themselves built the same
way from about 4 L^(1/4)); the numerator is the denominator less d_i - b_i. The result equals the direct
evaluation to rounding: both are within about 1e-12 of a long-double evaluation (each rounds the phase of a
wavelength some ten free spectral ranges from its ring's resonance).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["uniform_step_nm", "through_product_on_grid"]

#: Samples per chunk of the product (rows x samples): the chunk's few arrays stay in the processor's cache.
CHUNK_SAMPLES = 2**15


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
    tables = (d - ((r2 * a) ** 2 + r1**2), d, c[..., None] * cos_q, c[..., None] * sin_q, cos_s, sin_s)
    out = np.empty((res.shape[0], blocks, block))
    rows = max(1, CHUNK_SAMPLES // (blocks * block))
    buffers = np.empty((2, min(rows, res.shape[0]), blocks, block))  # one allocation for every chunk
    for lo in range(0, res.shape[0], rows):
        part = out[lo : lo + rows]
        _chunk_product(part, [v[lo : lo + rows] for v in tables], buffers[:, : part.shape[0]])
    return out.reshape(res.shape[0], -1)[:, : int(points)].reshape(*lead, int(points))


def _chunk_product(out, tables, buffers) -> None:
    """The product over rings of (den - e) / den, written into ``out`` (rows, blocks, block), ring by ring;
    ``buffers`` (2, rows, blocks, block) the working space."""
    e, d, c_cos_q, c_sin_q, cos_s, sin_s = tables
    den, work = buffers
    out[...] = 1.0
    for i in range(e.shape[1]):
        np.multiply(c_sin_q[:, i, :, None], sin_s[:, i, None, :], out=den)
        den += d[:, i, None, None]
        np.multiply(c_cos_q[:, i, :, None], cos_s[:, i, None, :], out=work)
        den -= work  # d - c cos phi
        np.subtract(den, e[:, i, None, None], out=work)  # b - c cos phi
        work /= den
        out *= work
