"""Joint reachability: every ring of every row at its target weight with its row's other rings at theirs.

The numerics shared by the channel plan (rings as identified) and the physics limit of the yield sweeps
(rings as fabricated). A ring's through port is a periodic Lorentzian (Airy) dip

    T(d) = 1 - A / (1 + F sin^2(pi d / FSR)),      d = laser - resonance (nm),

which is exactly the add-drop ring's through port (A = (1 - r1^2)(1 - r2^2 a^2) / (1 - x)^2,
F = 4 x / (1 - x)^2, x = r1 r2 a) and, for a dip of depth A and width w, F = (2 FSR / (pi w))^2. The
weight of ring (i, j) is its own T at channel j times the tails of its row's other rings there (all
their orders). For a target of every ring (a "configuration"), each ring's resonance must sit a
detuning d from its channel that gives its own T = target / tails, on the left branch (resonance blue
of the laser) or the right one; the tails depend on where the others sit, so the positions of a row are
found together (Newton's method, one small system per row and configuration). The red shift each resonance
then needs from its cold position (of the order whose resonance on the laser needs a shift nearest the middle
of its heater's range) is turned into controls by a heater model that includes the crosstalk
(:class:`FractionHeater`: each ring feels a measured share of every other heater, as the plan knows it;
:class:`MatrixHeater`: the chip's full crosstalk matrix). A ring is reachable in a configuration when
its target exists on its dip and 0 <= P <= P_max; the heat margin (nm) says how far from a limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "AiryRings",
    "FractionHeater",
    "MatrixHeater",
    "Reach",
    "target_corners",
    "solve_targets",
    "row_tails",
]


@dataclass(frozen=True)
class AiryRings:
    """Every ring's cold resonance (one order), FSR, depth A and finesse factor F (arrays (rows, cols), nm);
    ``present``: rings that exist (absent or unidentified rings throw no tails and reach nothing)."""

    lambda0_nm: np.ndarray
    fsr_nm: np.ndarray
    depth: np.ndarray
    finesse: np.ndarray
    present: np.ndarray

    @classmethod
    def lorentzian(cls, *, lambda0_nm, fsr_nm, depth, fwhm_nm) -> AiryRings:
        """Rings of depth A and full width at half depth ``fwhm_nm`` (one number or per ring, nm)."""
        lam = np.asarray(lambda0_nm, dtype=float)
        fsr = np.broadcast_to(np.asarray(fsr_nm, dtype=float), lam.shape)
        w = np.broadcast_to(np.asarray(fwhm_nm, dtype=float), lam.shape)
        present = np.isfinite(lam) & np.isfinite(fsr)
        return cls(
            lambda0_nm=np.where(present, lam, 0.0),
            fsr_nm=np.where(present, fsr, 1e6),
            depth=np.broadcast_to(np.asarray(depth, dtype=float), lam.shape).copy(),
            finesse=(2.0 * fsr / (np.pi * w)) ** 2,
            present=present,
        )

    @property
    def shape(self) -> tuple:
        """(rows, cols) of the bank."""
        return self.lambda0_nm.shape

    def transmission(self, d_nm, ring=(slice(None), slice(None))) -> np.ndarray:
        """Own through-port transmission at detuning ``d_nm`` (broadcast against the rings' arrays)."""
        s = np.sin(np.pi * np.asarray(d_nm, dtype=float) / self.fsr_nm[ring])
        return 1.0 - self.depth[ring] / (1.0 + self.finesse[ring] * s * s)

    def slope(self, d_nm, ring=(slice(None), slice(None))) -> np.ndarray:
        """dT/dd of the own dip at detuning ``d_nm`` (1/nm)."""
        x = np.pi * np.asarray(d_nm, dtype=float) / self.fsr_nm[ring]
        s, c = np.sin(x), np.cos(x)
        den = 1.0 + self.finesse[ring] * s * s
        return self.depth[ring] * self.finesse[ring] * 2.0 * s * c * (np.pi / self.fsr_nm[ring]) / (den * den)

    def detuning_for(self, t) -> np.ndarray:
        """|d| (nm, in [0, FSR / 2]) at which the own dip transmits ``t``; NaN where no detuning does (below the
        dip's floor 1 - A or above its top 1 - A / (1 + F))."""
        t = np.asarray(t, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = (self.depth / np.maximum(1.0 - t, 1e-300) - 1.0) / self.finesse
        ok = (q >= -1e-12) & (q <= 1.0 + 1e-12) & (t < 1.0)
        return np.where(ok, self.fsr_nm / np.pi * np.arcsin(np.sqrt(np.clip(q, 0.0, 1.0))), np.nan)


class FractionHeater:
    """Red shift of ring i = s_i (P_i + k_i sum_(l != i) P_l): its own heater plus a measured share k_i of every
    other one (the channel plan's crosstalk model). ``shift_per_mA2_nm``, ``crosstalk`` (rows, cols);
    ``p_max_mA2`` per ring."""

    def __init__(self, *, shift_per_mA2_nm, crosstalk, p_max_mA2):
        s, k, p = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (shift_per_mA2_nm, crosstalk, p_max_mA2)))
        self.s, self.k, self.p_max = s.copy(), np.nan_to_num(k, nan=0.0), p.copy()

    @property
    def reach_nm(self) -> np.ndarray:
        """Shift of each ring by its own heater at P_max (nm)."""
        return self.s * self.p_max

    def controls(self, shift_nm) -> np.ndarray:
        """P (mA^2, same shape as ``shift_nm`` (..., rows, cols)) that gives every ring its red shift."""
        b = np.asarray(shift_nm, dtype=float) / self.s
        k = self.k
        total = np.sum(b / (1.0 - k), axis=(-2, -1), keepdims=True) / (1.0 + np.sum(k / (1.0 - k)))
        return (b - k * total) / (1.0 - k)

    def own_shift(self, p_mA2) -> np.ndarray:
        """Shift each ring's own heater gives at ``p_mA2`` (nm)."""
        return self.s * np.asarray(p_mA2, dtype=float)


class MatrixHeater:
    """Red shift = gamma (X P): the full crosstalk matrix X (N, N), unit diagonal, of a bank of N rings."""

    def __init__(self, *, gamma_nm_per_mA2, matrix, p_max_mA2):
        self.g = np.asarray(gamma_nm_per_mA2, dtype=float)
        self.matrix = np.asarray(matrix, dtype=float)
        self.inverse = np.linalg.inv(self.matrix)
        self.p_max = np.broadcast_to(np.asarray(p_max_mA2, dtype=float), self.g.shape)

    @property
    def reach_nm(self) -> np.ndarray:
        """Shift of each ring by its own heater at P_max (nm)."""
        return self.g * self.p_max

    def heat_for(self, shift_nm) -> np.ndarray:
        """The heat (X P, mA^2) each ring must receive for its red shift (overridden by nonlinear heaters)."""
        return np.asarray(shift_nm, dtype=float) / self.g

    def controls(self, shift_nm) -> np.ndarray:
        """P (mA^2) that gives every ring its red shift (``shift_nm`` (..., rows, cols))."""
        h = self.heat_for(shift_nm)
        flat = h.reshape(h.shape[:-2] + (-1,)) @ self.inverse.T
        return flat.reshape(h.shape)

    def own_shift(self, p_mA2) -> np.ndarray:
        """Shift each ring's own heater gives at ``p_mA2`` (nm)."""
        return self.g * np.asarray(p_mA2, dtype=float)


def target_corners(cols: int, low: float, high: float, *, full_up_to: int = 4) -> np.ndarray:
    """(C, cols) row configurations that test a target range: every corner of [low, high]^cols up to
    ``full_up_to`` columns; beyond, all low, all high, each ring alone high (others low) and alone low (others
    high), each adjacent pair high (others low) and the two alternating patterns."""
    if cols <= full_up_to:
        idx = np.arange(2**cols)[:, None] >> np.arange(cols)[None, :] & 1
        return np.where(idx == 1, high, low).astype(float)
    eye = np.eye(cols, dtype=bool)
    pairs = eye | np.roll(eye, 1, axis=1)
    rows = [np.zeros(cols, bool), np.ones(cols, bool), *eye, *(~eye), *pairs[1:]]
    alt = np.arange(cols) % 2 == 0
    rows += [alt, ~alt]
    return np.where(np.asarray(rows), high, low).astype(float)


class _Tails:
    """The tails of :func:`row_tails` at fixed channels: the channels' phases in every ring's FSR computed once.

    sin(pi (laser - resonance) / FSR) from the sines and cosines of the two phases: per evaluation 2 rows cols
    trigonometric calls per configuration, not rows cols^2; rows in chunks of at most ``max_elements``."""

    def __init__(self, rings: AiryRings, channels_nm, *, max_elements: int = 1 << 22):
        self.rings = rings
        lam = np.asarray(channels_nm, dtype=float)  # (..., cols)
        phase = np.pi * lam[..., None, None, :] / rings.fsr_nm[..., None]  # (..., rows, ring k, channel j)
        self.cos, self.sin = np.cos(phase), np.sin(phase)
        self.off = ~np.eye(rings.shape[1], dtype=bool) & rings.present[..., None]
        self.max_elements = max_elements

    def __call__(self, resonance_nm, *, derivative: bool = False):
        """Tails (..., rows, cols) at resonances ``resonance_nm``; with ``derivative`` also d ln(tails_j) /
        d resonance_k (..., rows, cols k, cols j)."""
        r = self.rings
        res = np.asarray(resonance_nm, dtype=float)
        shape = np.broadcast_shapes(self.cos.shape[:-3] + r.shape, res.shape)
        res = np.broadcast_to(res, shape)
        rows, cols = r.shape
        out = np.empty(shape)
        grad = np.empty(shape + (cols,)) if derivative else None
        lead = int(np.prod(shape[:-2], dtype=int))
        step = max(1, self.max_elements // max(lead * cols * cols, 1))
        for a in range(0, rows, step):
            sl = slice(a, min(a + step, rows))
            phase = (np.pi * res[..., sl, :] / r.fsr_nm[sl])[..., None]  # (..., r, k, 1)
            cp, sp = np.cos(phase), np.sin(phase)
            sin = self.sin[..., sl, :, :] * cp - self.cos[..., sl, :, :] * sp
            f = r.finesse[sl][..., None]
            den = 1.0 + f * sin * sin
            t = np.where(self.off[sl], 1.0 - r.depth[sl][..., None] / den, 1.0)
            out[..., sl, :] = np.prod(t, axis=-2)
            if grad is not None:  # d T_k(lambda_j - r_k) / d r_k = -T'_k, divided by T_k
                cos = self.cos[..., sl, :, :] * cp + self.sin[..., sl, :, :] * sp
                dt = r.depth[sl][..., None] * f * 2.0 * sin * cos * (np.pi / r.fsr_nm[sl][..., None]) / (den * den)
                grad[..., sl, :, :] = np.where(self.off[sl], -dt / t, 0.0)
        return (out, grad) if derivative else out


def row_tails(rings: AiryRings, channels_nm, resonance_nm) -> np.ndarray:
    """Product over each ring's row of the other rings' transmissions at its channel (..., rows, cols):
    ``channels_nm`` (..., cols), ``resonance_nm`` (..., rows, cols) broadcast together."""
    return _Tails(rings, channels_nm)(resonance_nm)


@dataclass(frozen=True)
class Reach:
    """The solution of :func:`solve_targets` (arrays (K, C, rows, cols) unless noted).

    resonance_nm, p_mA2, branch (-1 left: resonance blue of the laser, +1 right); ok: the ring sits at its
    target within its heater's range; margin_nm: own-heater shift to the nearer limit (0 or P_max; -inf
    where its dip cannot give the target); power_mW (K, C): total heater power.
    """

    resonance_nm: np.ndarray
    p_mA2: np.ndarray
    branch: np.ndarray
    ok: np.ndarray
    margin_nm: np.ndarray
    power_mW: np.ndarray


def _initial_branch(rings, heater, lam, t, prefer: str) -> np.ndarray:
    """-1 (left) or +1 (right) per ring: a branch whose own shift is within the heater's reach ignoring tails and
    crosstalk; where both are, the left one (``prefer="left"``) or the one whose resonance sits farther from the
    row's other channels (``"away"``)."""
    d = np.nan_to_num(rings.detuning_for(t), nan=0.0)
    lam_r = lam[..., None, :]
    reach = heater.reach_nm
    fits = []
    for b in (-1.0, 1.0):
        h = np.mod(lam_r + b * d - rings.lambda0_nm, rings.fsr_nm)
        fits.append(h <= reach)
    left_ok, right_ok = fits
    branch = np.where(left_ok | ~right_ok, -1.0, 1.0)
    if prefer == "away":
        gap = []
        cols = lam.shape[-1]
        for b in (-1.0, 1.0):
            r = lam_r + b * d
            dist = np.full(r.shape, np.inf)
            for k in range(cols):  # circular distance to every other channel, in the ring's own FSR
                x = np.mod(r - lam[..., None, k : k + 1] + rings.fsr_nm / 2, rings.fsr_nm) - rings.fsr_nm / 2
                x = np.abs(x)
                x[..., k] = np.inf
                dist = np.minimum(dist, x)
            gap.append(dist)
        both = left_ok & right_ok
        branch = np.where(both, np.where(gap[1] > gap[0], 1.0, -1.0), branch)
    return branch


def _newton(rings: AiryRings, tails_at: _Tails, lam, t, branch, d, *, iterations: int) -> np.ndarray:
    """Every ring's detuning |d| (nm) on its ``branch`` such that its own dip times its row's tails gives its
    target T_j(d_j) tails_j(d) = t_j: a few substitutions d = T^-1(t / tails) (enough where the row's dips sit
    apart), then Newton's method, one small (cols x cols) system per row and configuration (two rings that
    push each other's dips onto their channels), |d| kept within (0, FSR / 2]. A ring left without a
    solution (its row's other dips take more than its own dip can give back) is then put back where its target
    would sit without tails and held there while its row's others are solved again, so that it does not drag
    them along."""
    cols = rings.shape[1]
    half = rings.fsr_nm / 2
    eye = np.eye(cols, dtype=bool)
    free = np.ones(d.shape, bool)
    alone = np.nan_to_num(rings.detuning_for(t), nan=0.0)
    for rerun in range(2):
        for _ in range(3):
            sub = rings.detuning_for(t / tails_at(lam[..., None, :] + branch * d))
            d = np.where(free & np.isfinite(sub), sub, d)
        for _ in range(iterations):
            res = lam[..., None, :] + branch * d
            tails, grad = tails_at(res, derivative=True)  # grad: d ln tails_j / d res_k (..., rows, k, j)
            own = rings.transmission(d)
            f = np.where(free, own * tails - t, 0.0)
            if np.max(np.abs(f)) < 1e-10:
                break
            # d f_j / d d_k = T'_j tails_j [j = k] + T_j tails_j (d ln tails_j / d res_k) b_k
            jac = np.swapaxes((own * tails)[..., None, :] * grad * branch[..., :, None], -1, -2)  # (..., j, k)
            jac = np.where(free[..., :, None], jac, 0.0)
            diag = np.where(free, rings.slope(d) * tails, 1.0) + 1e-12
            jac = jac + np.where(eye, diag[..., :, None], 0.0)
            step = np.linalg.solve(jac, -f[..., None])[..., 0]
            step = np.clip(np.nan_to_num(step), -half / 2, half / 2)
            d = np.minimum(np.maximum(d + step, 0.5 * d), half)  # never past the resonance: halve instead
        if rerun:
            break
        res = lam[..., None, :] + branch * d
        tails = tails_at(res)
        unsolved = np.abs(rings.transmission(d) * tails - t) > 1e-4
        stuck = free & unsolved & ~np.isfinite(rings.detuning_for(t / tails))  # beyond its dip's top
        if not np.any(stuck):
            if not np.any(free & unsolved):
                break
            continue  # not settled yet: more Newton steps
        d = np.where(stuck, alone, d)
        free = ~stuck
    return d


def _order_base(rings: AiryRings, heater, lam) -> np.ndarray:
    """The cold resonance (nm, (K, 1, rows, cols)) of the order each ring uses at channels ``lam`` (K, 1, cols):
    the one whose resonance on the laser needs a red shift nearest the middle of its heater's range (every
    configuration uses it: heating cannot move a resonance by an FSR within one heater's reach)."""
    shift = lam[..., None, :] - rings.lambda0_nm
    m = np.round((shift - heater.reach_nm / 2) / rings.fsr_nm)
    return rings.lambda0_nm + m * rings.fsr_nm


def solve_targets(
    rings: AiryRings,
    heater,
    channels_nm,
    targets,
    *,
    heater_ohm=None,
    prefer: str = "left",
    branch=None,
    iterations: int = 6,
    tol_mA2: float = 1e-6,
    weight_tol: float = 2e-4,
) -> Reach:
    """Controls that put every ring at its target with its row's others at theirs (see the module docstring).

    ``channels_nm`` (K, cols): K candidate channel sets; ``targets`` (C, cols) row configurations (every row
    alike) or (C, rows, cols); ``prefer``: the first branch tried where both fit ("left" or "away", see
    :func:`_initial_branch`); a ring whose controls fall below 0 on the left branch moves to the right one
    (more heat), above P_max on the right branch to the left one. ``branch``: every ring's branch given
    (broadcast to (K, C, rows, cols); -1 / +1), kept as it is; ``iterations``: Newton steps per pass (a second
    pass after the branch moves). ``heater_ohm`` (rows, cols): for ``power_mW``. A ring whose weight at the
    final positions misses its target by more than ``weight_tol`` (no solution: two rings pushing each other's
    dips onto their channels) is not reachable.
    """
    lam = np.atleast_2d(np.asarray(channels_nm, dtype=float))[:, None, :]  # (K, 1, cols)
    t = np.asarray(targets, dtype=float)
    if t.ndim == 2:
        t = np.broadcast_to(t[:, None, :], (t.shape[0],) + rings.shape)
    t = t[None]  # (1, C, rows, cols)
    shape = np.broadcast_shapes(lam.shape[:2] + rings.shape, t.shape)
    fixed = branch is not None
    start = _initial_branch(rings, heater, lam, t, prefer) if branch is None else np.asarray(branch, dtype=float)
    branch = np.broadcast_to(start, shape).copy()
    tails_at = _Tails(rings, lam)
    p_max = heater.p_max
    base = _order_base(rings, heater, lam)
    d = np.nan_to_num(rings.detuning_for(t), nan=0.0)
    passes = 1 if fixed else 2
    for n in range(passes):
        d = _newton(rings, tails_at, lam, t, branch, d, iterations=int(iterations))
        if n == passes - 1:
            break
        res = lam[..., None, :] + branch * d
        p = heater.controls(res - base)
        flip = ((p < -tol_mA2) & (branch < 0)) | ((p > p_max + tol_mA2) & (branch > 0))
        if not np.any(flip):
            break
        branch = np.where(flip, -branch, branch)
    res = lam[..., None, :] + branch * d
    p = heater.controls(res - base)
    own = heater.own_shift(p)
    reach = heater.reach_nm
    # the weight the positions give (own dip x the row's tails there): where Newton found no solution, it fails
    w = rings.transmission(lam[..., None, :] - res) * tails_at(res)
    settled = np.abs(w - t) <= weight_tol
    margin = np.where(rings.present & settled, np.minimum(own, reach - own), -np.inf)
    ok = (margin >= -tol_mA2 * np.max(heater.reach_nm / p_max)) & rings.present
    ohm = np.zeros(rings.shape) if heater_ohm is None else np.asarray(heater_ohm, dtype=float)
    power = np.sum(ohm * np.clip(p, 0.0, None), axis=(-2, -1)) * 1e-3
    return Reach(resonance_nm=res, p_mA2=p, branch=branch, ok=ok, margin_nm=margin, power_mW=power)
