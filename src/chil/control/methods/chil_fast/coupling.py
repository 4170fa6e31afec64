"""Thermal coupling between rings, learned from the readings of a programming run.

A ring's resonance moves with its own heater and, through thermal crosstalk, with every
other heater of the die. In the detuning space of the one-ring model (``d`` = laser -
resonance in nm, :class:`chil.control.model.lineshape.LineShape`) a step of the controls by dP
moves the detunings by

    -dd_i = a_i (dP_i + sum_k K_ik dP_k),

with a_i the ring's tuning efficiency as the model sees it (nm/mA^2) and K the crosstalk. The
controller never knows K; it learns it from what every step did to every ring. Two pieces of
physics keep the unknowns few, so that one step of a large bank determines them:

* the crosstalk of a heater depends on the offset between two rings on the die's regular grid,
  not on which rings they are (translation invariance), and decays with distance;
* near rings couple individually; far rings act through their sum: K is a table of
  ``near`` offsets (Chebyshev distance 1 on the grid, symmetric) plus a coefficient per shell
  of Chebyshev distance (1, 2], (2, 4], (4, 8], ... that multiplies the sum of dP over the shell.

So K dP is a sum of a handful of features of dP (``coupling_features``), each O(N) to
compute (shifts and box sums by cumulative sums), and K is fitted by least squares over every
ring and every step so far (``fit_coupling``): N equations per step for about 2 log2(size)
unknowns. The per-ring efficiencies a_i follow from the same steps once K is known
(``ring_gains``). ``solve_coupled`` inverts a (I + K) for the step that gives every ring the
detuning change it needs (conjugate gradients; K is symmetric), with rings held at a heater
limit taken out of the solve.

Arrays are (…, rows, cols); leading dimensions are independent trials, each with its own fit.
Nothing here sees a chip.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.fft

__all__ = [
    "NEAR_OFFSETS",
    "robust_pair",
    "shell_radii",
    "n_features",
    "is_coarse",
    "coupling_features",
    "kernel_image",
    "Coupling",
    "normal_equations",
    "solve_normal_equations",
    "fit_coupling",
    "gain_sums",
    "ring_gains",
    "solve_coupled",
]

#: Symmetric nearest-neighbour offsets (row, col) on the grid, each with its own coefficient.
NEAR_OFFSETS = ((0, 1), (1, 0), (1, 1), (1, -1))


def shell_radii(rows: int, cols: int) -> tuple[int, ...]:
    """Outer Chebyshev radii of the far shells, 2, 4, 8, ... until the whole grid is covered."""
    radii, r, extent = [], 2, max(rows, cols) - 1
    while extent > 1 and r // 2 < extent:
        radii.append(r)
        r *= 2
    return tuple(radii)


def _shift_pair_into(out, x, di: int, dj: int) -> None:
    """out = x[i + di, j + dj] + x[i - di, j - dj] over the last two axes (zero outside the grid)."""
    out[...] = 0.0
    rows, cols = x.shape[-2:]
    for a, b in ((di, dj), (-di, -dj)):
        if abs(a) >= rows or abs(b) >= cols:
            continue
        src_r = slice(max(a, 0), rows + min(a, 0))
        dst_r = slice(max(-a, 0), rows + min(-a, 0))
        src_c = slice(max(b, 0), cols + min(b, 0))
        dst_c = slice(max(-b, 0), cols + min(-b, 0))
        out[..., dst_r, dst_c] += x[..., src_r, src_c]


def _box_sums_into(out, x, radii) -> None:
    """For each radius r = radii[k], out[k] = the sum of x over the (2r + 1) x (2r + 1) box around every ring
    (clipped to the grid).

    One integral image, then four gathers per radius: O(N) per radius.
    """
    rows, cols = x.shape[-2:]
    c = np.zeros(x.shape[:-2] + (rows + 1, cols + 1))
    np.cumsum(np.cumsum(x, axis=-2), axis=-1, out=c[..., 1:, 1:])
    i, j = np.arange(rows), np.arange(cols)
    for k, r in enumerate(radii):
        lo_i, hi_i = np.maximum(i - r, 0), np.minimum(i + r + 1, rows)
        lo_j, hi_j = np.maximum(j - r, 0), np.minimum(j + r + 1, cols)
        band = np.take(c, hi_i, axis=-2) - np.take(c, lo_i, axis=-2)  # (…, rows, cols + 1)
        if r >= cols - 1:  # every column in the box: the row band's total, the same subtraction
            out[k] = (band[..., cols] - band[..., 0])[..., None]
        else:
            np.subtract(np.take(band, hi_j, axis=-1), np.take(band, lo_j, axis=-1), out=out[k])


def n_features(rows: int, cols: int, *, coarse: bool) -> int:
    """Number of crosstalk coefficients: 2 when ``coarse``, else the near offsets plus the far shells."""
    return 2 if coarse else len(NEAR_OFFSETS) + len(shell_radii(rows, cols))


def is_coarse(rows: int, cols: int, *, rings_per_coefficient: int = 8) -> bool:
    """Too few rings to fit every coefficient from one step: one near and one far coefficient only."""
    return rows * cols < rings_per_coefficient * n_features(rows, cols, coarse=False)


def coupling_features(x, *, coarse: bool = False) -> np.ndarray:
    """The features of K x: (M, …, rows, cols), near offsets first, then the far shells (see module docstring).

    ``coarse``: two features only, the sum over the 8 nearest rings and the sum over all others.
    """
    x = np.asarray(x, dtype=float)
    out = np.empty((n_features(*x.shape[-2:], coarse=coarse),) + x.shape)
    _features_into(out, x, coarse=coarse)
    return out


def _features_into(out, x, *, coarse: bool) -> None:
    """:func:`coupling_features` of ``x`` written into ``out`` (M, …, rows, cols), which may be a view."""
    rows, cols = x.shape[-2:]
    if coarse:
        _box_sums_into(out, x, (1, max(rows, cols)))
        out[1] -= out[0]  # whole - near1
        out[0] -= x
        return
    for m, (di, dj) in enumerate(NEAR_OFFSETS):
        _shift_pair_into(out[m], x, di, dj)
    far, radii = out[len(NEAR_OFFSETS) :], shell_radii(rows, cols)
    if not radii:
        return
    near1 = np.empty(x.shape)
    _box_sums_into(near1[None], x, (1,))
    _box_sums_into(far, x, radii)
    for k in range(len(radii) - 1, 0, -1):  # shell k: box k minus box k - 1
        far[k] -= far[k - 1]
    far[0] -= near1


def kernel_image(coef, rows: int, cols: int, *, coarse: bool) -> np.ndarray:
    """The crosstalk as an image (…, 2 rows - 1, 2 cols - 1): entry [rows - 1 + di, cols - 1 + dj] couples two
    rings di rows and dj columns apart (0 at the centre), from the coefficients ``coef`` (…, M)."""
    coef = np.asarray(coef, dtype=float)
    padded = np.concatenate([coef, np.zeros(coef.shape[:-1] + (1,))], axis=-1)  # index -1 -> 0
    return padded[..., _kernel_index(rows, cols, coarse)]


@functools.lru_cache(maxsize=16)
def _kernel_index(rows: int, cols: int, coarse: bool) -> np.ndarray:
    """Which coefficient couples each offset of the kernel image (-1: none); built once per bank shape."""
    di = np.arange(-(rows - 1), rows)[:, None]
    dj = np.arange(-(cols - 1), cols)[None, :]
    cheb = np.maximum(np.abs(di), np.abs(dj))
    index = np.full(cheb.shape, -1)
    if coarse:
        index = np.where(cheb == 1, 0, np.where(cheb > 1, 1, -1))
    else:
        for m, (a, b) in enumerate(NEAR_OFFSETS):
            index = np.where(((di == a) & (dj == b)) | ((di == -a) & (dj == -b)), m, index)
        lo = 1
        for k, r in enumerate(shell_radii(rows, cols)):
            index = np.where((cheb > lo) & (cheb <= r), len(NEAR_OFFSETS) + k, index)
            lo = r
    index.setflags(write=False)
    return index


@dataclass(frozen=True)
class Coupling:
    """A learned crosstalk operator: K x = sum_m coef[…, m] feature_m(x); ``gain`` the common a (nm/mA^2).

    K is applied as a 2-D convolution of the control grid with :func:`kernel_image` by zero-padded real
    FFTs: O(N log N) per product, whatever the number of coefficients.
    """

    coef: np.ndarray  # (…, M)
    gain: np.ndarray  # (…,)
    coarse: bool = False

    def _fft(self, rows: int, cols: int):
        key = (rows, cols)
        cache = self.__dict__.setdefault("_kernel_fft", {})
        if key not in cache:
            shape = (scipy.fft.next_fast_len(2 * rows - 1, real=True), scipy.fft.next_fast_len(2 * cols - 1, real=True))
            image = kernel_image(self.coef, rows, cols, coarse=self.coarse)
            wrapped = np.zeros(image.shape[:-2] + shape)
            ii = np.arange(-(rows - 1), rows) % shape[0]
            jj = np.arange(-(cols - 1), cols) % shape[1]
            wrapped[..., ii[:, None], jj[None, :]] = image
            cache[key] = (shape, scipy.fft.rfft2(wrapped))
        return cache[key]

    def apply(self, x) -> np.ndarray:
        """K x for controls x (…, rows, cols) in mA^2."""
        x = np.asarray(x, dtype=float)
        if not np.any(self.coef) or not np.any(x):
            return np.zeros(np.broadcast_shapes(x.shape, self.coef.shape[:-1] + (1, 1)))
        rows, cols = x.shape[-2:]
        shape, k_hat = self._fft(rows, cols)
        out = scipy.fft.irfft2(scipy.fft.rfft2(x, s=shape) * k_hat, s=shape)
        return out[..., :rows, :cols]

    @classmethod
    def none(cls, trials: tuple, shape: tuple, gain: float) -> Coupling:
        """No crosstalk known yet, for a bank of ``shape`` = (rows, cols)."""
        coarse = is_coarse(*shape)
        return cls(
            coef=np.zeros(trials + (n_features(*shape, coarse=coarse),)),
            gain=np.full(trials, float(gain)),
            coarse=coarse,
        )


def normal_equations(dp, dd, weight, *, coarse: bool) -> tuple[np.ndarray, np.ndarray]:
    """One step's contribution (G (…, M + 1, M + 1), h (…, M + 1)) to the fit of :func:`fit_coupling`;
    the contributions of several steps add up."""
    dp = np.asarray(dp, dtype=float)
    # dP and its features last but one, rings flattened last: (…, M + 1, N), so both sums are matrix products
    f = np.empty(dp.shape[:-2] + (1 + n_features(*dp.shape[-2:], coarse=coarse),) + dp.shape[-2:])
    f[..., 0, :, :] = dp
    _features_into(np.moveaxis(f[..., 1:, :, :], -3, 0), dp, coarse=coarse)
    f = f.reshape(f.shape[:-2] + (-1,))
    w = np.broadcast_to(np.asarray(weight, dtype=float), dp.shape).reshape(f.shape[:-2] + (1, -1))
    dd = np.broadcast_to(np.asarray(dd, dtype=float), dp.shape).reshape(w.shape)
    root_w = np.sqrt(w)  # G = (sqrt(w) f)(sqrt(w) f)^T: one symmetric product
    f *= root_w
    g = f @ np.swapaxes(f, -1, -2)
    h = (f @ (root_w * np.where(w > 0, dd, 0.0))[..., 0, :, None])[..., 0]
    return g, h


def solve_normal_equations(
    g,
    h,
    *,
    prior_gain: float,
    coarse: bool,
    gain_sigma: float = 0.2,
    coef_sigma: float = 0.05,
    coef_max: float = 0.25,
    prior_coef=None,
) -> Coupling:
    """The coupling from summed normal equations and a Gaussian prior (see :func:`fit_coupling`);
    ``prior_coef`` (M,) centres the prior on a crosstalk known before (default 0)."""
    m1 = g.shape[-1]
    precision = np.full(m1, 1.0 / (coef_sigma * prior_gain) ** 2)
    precision[0] = 1.0 / (gain_sigma * prior_gain) ** 2
    mean = np.zeros(np.broadcast_shapes(np.shape(h), (m1,)))
    mean[..., 0] = prior_gain
    if prior_coef is not None:
        mean[..., 1:] = prior_gain * np.asarray(prior_coef, dtype=float)
    beta = np.linalg.solve(g + np.diag(precision), (h + precision * mean)[..., None])[..., 0]
    gain = np.clip(beta[..., 0], 0.25 * prior_gain, 4.0 * prior_gain)
    coef = np.clip(beta[..., 1:] / gain[..., None], 0.0, coef_max)  # thermal crosstalk heats, and never more
    return Coupling(coef=coef, gain=gain, coarse=coarse)


def fit_coupling(pairs, *, prior_gain: float, **prior) -> Coupling:
    """Weighted least-squares crosstalk from steps ``pairs`` = [(dP, dd, weight), ...] of shape (…, rows, cols).

    dP: the step of the controls (mA^2); dd: the decrease of the detuning it caused (nm); weight: the
    inverse variance of dd (1/nm^2; 0 for rings whose readings are not usable or not comparable).
    Fits dd_i = a dP_i + sum_m b_m f_m(dP)_i over every ring of every pair (per trial); K's
    coefficients are b / a. A Gaussian prior keeps the fit physical when the steps say little
    (tiny steps near convergence, a bank of a few rings): a = ``prior_gain`` (the model's gamma)
    within ``gain_sigma`` (relative), every coupling within ``coef_sigma`` of 0; the coupling of a
    ring pair is then clipped to [0, ``coef_max``] (heat from a neighbour red-shifts a ring, by less
    than its own heater). Banks with few rings fit the coarse operator (:func:`is_coarse`).
    """
    rows, cols = pairs[0][0].shape[-2:]
    coarse = is_coarse(rows, cols)
    parts = [normal_equations(dp, dd, weight, coarse=coarse) for dp, dd, weight in pairs]
    g, h = sum(p[0] for p in parts), sum(p[1] for p in parts)
    return solve_normal_equations(g, h, prior_gain=prior_gain, coarse=coarse, **prior)


def gain_sums(dp, dd, weight, coupling: Coupling) -> tuple[np.ndarray, np.ndarray]:
    """One step's contribution (sum v dd u, sum v u^2) to the per-ring efficiencies of :func:`ring_gains`.

    u = dP + K dP is the heat the step brought to each ring (mA^2); v the ring's weight relative to
    the bank's mean weight.
    """
    u = np.asarray(dp, float) + coupling.apply(dp)
    used = weight > 0
    mean = np.sum(weight, axis=(-2, -1), keepdims=True) / np.maximum(np.sum(used, axis=(-2, -1), keepdims=True), 1)
    v = weight / np.where(mean > 0, mean, 1.0)
    return v * np.where(used, dd, 0.0) * u, v * u * u


def ring_gains(num, den, coupling: Coupling, *, prior_mA2: float, clip: tuple[float, float] = (0.5, 2.0)) -> np.ndarray:
    """Per-ring efficiency a_i (nm/mA^2): a_i = (num_i + prior^2 a) / (den_i + prior^2), clipped to ``clip`` times a.

    ``num``, ``den`` are (discounted) sums of :func:`gain_sums` over the steps; a ring that moved less than
    ``prior_mA2`` keeps the common efficiency a of the coupling fit.
    """
    a0 = coupling.gain[..., None, None]
    return np.clip((num + prior_mA2**2 * a0) / (den + prior_mA2**2), clip[0] * a0, clip[1] * a0)


def solve_coupled(
    rhs_nm, gains, coupling: Coupling, *, fixed=None, fixed_step=None, start=None, tol: float = 1e-2, max_iter: int = 40
) -> np.ndarray:
    """The step x (mA^2) with gains * (x + K x) = ``rhs_nm`` on the free rings.

    ``fixed`` (mask) rings take ``fixed_step`` (default 0) and are left out of the equations; their
    heat still reaches the free rings. ``start``: a first guess of x on the free rings. Conjugate
    gradients on (I + K) x = rhs / gains to a relative residual ``tol``, per trial (K is symmetric;
    a learned K that is not positive definite stops at the best iterate).
    """
    b = np.asarray(rhs_nm, dtype=float) / gains
    free = np.ones(b.shape, bool) if fixed is None else ~np.asarray(fixed, bool)
    x = np.where(free, 0.0 if start is None else start, 0.0 if fixed_step is None else fixed_step)

    def op(v):
        return np.where(free, v + coupling.apply(v), 0.0)

    def dot(u, v):
        return np.sum(u * v, axis=(-2, -1), keepdims=True)

    r = np.where(free, b - x - coupling.apply(x), 0.0)
    z = r.copy()
    rr = dot(r, r)
    stop = tol**2 * np.maximum(dot(b, b), 1e-300)
    for _ in range(max_iter):
        if np.all(rr <= stop):
            break
        az = op(z)
        den = dot(z, az)
        ok = (den > 0) & (rr > stop)
        alpha = np.where(ok, rr / np.where(ok, den, 1.0), 0.0)
        x = x + alpha * z
        r = r - alpha * az
        rr_new = dot(r, r)
        z = r + np.where(ok, rr_new / np.where(rr > 0, rr, 1.0), 0.0) * z
        rr = np.where(ok, rr_new, 0.0)
    return x


def robust_pair(pair: tuple, coupling: Coupling, gains) -> tuple:
    """``(dP, dd, weight)`` of one step, with weight 0 for the rings whose move the present fit mispredicts
    far more than the others' (a saturated or frozen reading, a heater that did not heat, a branch read
    wrongly). The cut is five robust standard deviations (1.4826 MAD) of the step's residuals, per trial,
    and never below three of the ring's own reading errors."""
    dp, dd, weight = pair
    resid = dd - gains * (dp + coupling.apply(dp))
    used = weight > 0
    if not np.any(used):
        return pair
    r = np.where(used, resid, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a trial with no ring in the fit: all-NaN
        med = np.nanmedian(r, axis=(-2, -1), keepdims=True)
        mad = 1.4826 * np.nanmedian(np.abs(r - med), axis=(-2, -1), keepdims=True)
        sigma = np.where(used, 1.0 / np.sqrt(np.where(used, weight, 1.0)), np.inf)
        cut = np.maximum(5.0 * np.nan_to_num(mad, nan=np.inf), 3.0 * sigma)
    outlier = used & (np.abs(resid - np.nan_to_num(med)) > cut)
    return dp, dd, np.where(outlier, 0.0, weight)
