"""The numerics of the channel plan (:mod:`.make_plan`): reach of every ring, search, evaluation.

Conventions: detuning d = laser - resonance (nm, > 0: resonance blue of the laser, the left
branch). A ring's own dip is Lorentzian, depth A, width w (measured at identification). The
weight w_t needs |d| = delta(w_t) = (w / 2) sqrt(A / (1 - w_t) - 1). Heating only red-shifts: the
resonance of order m of ring (i, j) can sit anywhere in [c, c + R], where c is its cold resonance
(lambda0 + m FSR) plus the heat the other rings send it at the operating point, and R the heater's
reach (measured shift per mA^2 x P_max).

A channel lambda is usable for a ring when the initialisation point (resonance on the laser, d = 0)
is reachable with some margin: lambda in [c + m0, c + R - delta_lo - m0]. Its quality is the
left-branch margin min(lambda - c - delta_hi, c + R - delta_lo - lambda): the distance to the
nearest limit while the ring covers the whole target range on the left branch (negative: the top of
the target range needs the right branch, which ChiL's branch switch reaches but costs power).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "RingPhysics",
    "reach_margins",
    "column_candidates",
    "pair_penalty",
    "distant_penalty",
    "best_path",
    "banded_path",
    "evaluate",
]

ORDERS = np.arange(-2, 3)


class RingPhysics:
    """Everything the plan knows about every ring, from the identification and the chip's limits.

    lambda0_nm, fsr_nm, depth (rows, cols); fwhm_nm; reach_nm (rows, cols) = shift per mA^2 x P_max;
    shift_per_mA2_nm; crosstalk_fraction (rows, cols, each ring's own); found (rows, cols) bool.
    """

    def __init__(
        self,
        *,
        lambda0_nm,
        fsr_nm,
        depth,
        fwhm_nm,
        reach_nm,
        shift_per_mA2_nm,
        crosstalk_fraction,
        found,
        heater_ohm,
        budget_mW,
    ):
        self.lambda0_nm = np.asarray(lambda0_nm, float)
        self.fsr_nm = np.asarray(fsr_nm, float)
        self.depth = np.asarray(depth, float)
        self.fwhm_nm = float(fwhm_nm)
        self.reach_nm = np.asarray(reach_nm, float)
        self.shift_per_mA2_nm = float(shift_per_mA2_nm)
        self.crosstalk_fraction = np.nan_to_num(
            np.broadcast_to(np.asarray(crosstalk_fraction, float), self.lambda0_nm.shape), nan=0.0
        )
        self.found = np.asarray(found, bool)
        self.heater_ohm = np.asarray(heater_ohm, float)
        self.budget_mW = float(budget_mW)

    def detuning_nm(self, w) -> np.ndarray:
        """|d| (nm) at which each ring's own dip gives weight ``w`` (0 below the dip bottom)."""
        a = self.depth
        ratio = a / np.maximum(1.0 - np.asarray(w, float), 1e-9) - 1.0
        return 0.5 * self.fwhm_nm * np.sqrt(np.maximum(ratio, 0.0))

    def own_weight(self, d_nm) -> np.ndarray:
        u = 2.0 * np.asarray(d_nm, float) / self.fwhm_nm
        return 1.0 - self.depth / (1.0 + u**2)


def reach_margins(lam, c, reach, delta_lo, delta_hi, m0):
    """(usable margin, left-branch margin) in nm of channels ``lam`` for cold resonances ``c`` (broadcast)."""
    usable = np.minimum(lam - c - m0, c + reach - delta_lo - m0 - lam)
    left = np.minimum(lam - c - delta_hi, c + reach - delta_lo - lam)
    return usable, left


def column_candidates(
    phys: RingPhysics, j: int, lam, xt_nm, delta_lo, delta_hi, *, m0: float, cap_nm: float, nominal_nm: float
):
    """Score every candidate channel ``lam`` (K,) of column ``j``.

    Returns score (K,), order (rows, K), usable (rows, K) bool and left margin (rows, K). The score
    counts usable rings first, then the rings that reach the whole target range on the left branch
    (without the right-branch switch), then the smallest left-branch margin (capped at ``cap_nm``),
    then prefers little heating and a channel near ``nominal_nm``.
    """
    lam = np.asarray(lam, float)
    c = (
        phys.lambda0_nm[:, j, None, None]
        + ORDERS[None, :, None] * phys.fsr_nm[:, j, None, None]
        + xt_nm[:, j, None, None]
    )  # (rows, orders, 1)
    reach = phys.reach_nm[:, j, None, None]
    dl, dh = delta_lo[:, j, None, None], delta_hi[:, j, None, None]
    usable, left = reach_margins(lam[None, None, :], c, reach, dl, dh, m0)  # (rows, orders, K)
    usable, left = np.nan_to_num(usable, nan=-1e3), np.nan_to_num(left, nan=-1e3)  # unidentified rings
    found = phys.found[:, j, None]
    quality = np.where(usable >= 0, np.minimum(left, cap_nm), -10.0 + usable)
    order_idx = np.argmax(quality - 1e-3 * np.abs(ORDERS)[None, :, None], axis=1)  # (rows, K)
    pick = lambda a: np.take_along_axis(a, order_idx[:, None, :], axis=1)[:, 0]  # noqa: E731
    use, lft = (pick(usable) >= 0) & found, pick(left)
    heat = np.nan_to_num((lam[None, :] - pick(np.broadcast_to(c, usable.shape))) / np.maximum(reach[:, 0], 1e-9))
    n_use = use.sum(axis=0)
    worst = np.min(np.where(use, np.minimum(lft, cap_nm), cap_nm), axis=0)
    fsr = min(float(np.median(phys.fsr_nm[:, j])), 10.0)
    n_left = (use & (lft >= m0)).sum(axis=0)  # rings that cover the whole target range on the left branch, with margin
    score = (
        1e3 * n_use
        + 300.0 * n_left
        + 10.0 * worst / cap_nm
        - 0.5 * np.mean(np.clip(heat, 0, 1), axis=0)
        - 0.2 * np.abs(lam - nominal_nm) / fsr
    )
    return score, ORDERS[order_idx], use, lft


def pair_penalty(
    phys: RingPhysics,
    a: int,
    b: int,
    lam_a,
    lam_b,
    delta_hi,
    *,
    min_spacing_nm: float,
    guard_nm: float,
    nominal_spacing_nm: float = 0.0,
    per_collision: float = 800.0,
    per_linewidth_closer: float = 30.0,
    transposed: bool = False,
) -> np.ndarray:
    """(Ka, Kb) transition scores between candidates of columns a < b (``transposed``: (Kb, Ka), the layout
    :func:`best_path` takes, built so without a copy): -inf where the channels are closer
    than ``min_spacing_nm``; ``per_linewidth_closer`` off for every line width closer than the design's
    ``nominal_spacing_nm`` (tighter channels couple a row's rings more through their tails); minus
    ``per_collision`` for every ring of either column whose other resonance orders (one or two FSR
    away), over its operating range, come within ``guard_nm`` of the other column's channel."""
    la, lb = np.asarray(lam_a, float)[:, None], np.asarray(lam_b, float)[None, :]
    if transposed:
        la, lb = la.T, lb.T
    gap = lb - la  # (Ka, Kb) or (Kb, Ka): channel of b less channel of a
    out = np.where(gap >= min_spacing_nm, 0.0, -np.inf)
    out = out - per_linewidth_closer * np.clip(nominal_spacing_nm - gap, 0.0, None) / phys.fwhm_nm
    if guard_nm > 0:
        for col, sign in ((a, 1.0), (b, -1.0)):
            out = out - per_collision * _rings_hit(phys, col, delta_hi, guard_nm, sign * gap)
    return out


def _order_windows(phys: RingPhysics, col: int, delta_hi, guard_nm: float):
    """Per ring of column ``col`` (found rings only), the open intervals of D = (other channel - own channel)
    in which one of its other resonance orders (k = -2, -1, 1, 2 FSR away), over its operating range
    [channel - delta_hi, channel], comes within ``guard_nm`` of the other channel; overlapping intervals
    of one ring merged, so that every ring counts once. Returns sorted starts and ends (1-D)."""
    fsr = np.nan_to_num(phys.fsr_nm[:, col], nan=1e9)[:, None]  # (rows, 1)
    k = np.array([-2.0, -1.0, 1.0, 2.0])[None, :]
    start = k * fsr - np.asarray(delta_hi, float)[:, col, None] - guard_nm  # (rows, 4), increasing in k
    end = k * fsr + guard_nm
    start, end = start[phys.found[:, col]], end[phys.found[:, col]]
    for i in range(1, k.size):  # merge each window into the previous one it overlaps (open intervals)
        joins = start[:, i] < end[:, i - 1]
        end[:, i] = np.where(joins, np.maximum(end[:, i], end[:, i - 1]), end[:, i])
        start[:, i] = np.where(joins, start[:, i - 1], start[:, i])
        start[joins, i - 1] = end[joins, i - 1] = np.inf  # the merged window lives on in column i
    return np.sort(start.ravel()), np.sort(end.ravel())


def _rings_hit(phys: RingPhysics, col: int, delta_hi, guard_nm: float, offset_nm) -> np.ndarray:
    """Number of found rings of column ``col`` with another order within ``guard_nm`` of a channel at
    ``offset_nm`` (any shape) from their own channel: O((rows + offsets) log rows), no (offsets x rows) array."""
    start, end = _order_windows(phys, col, delta_hi, guard_nm)
    d = np.asarray(offset_nm, float)
    return np.searchsorted(start, d, side="left") - np.searchsorted(end, d, side="right")


def distant_penalty(
    phys: RingPhysics, j: int, lam_j, chosen, delta_hi, *, guard_nm: float, per_collision: float = 800.0
) -> np.ndarray:
    """(K,) score of the candidates ``lam_j`` of column ``j`` against the other columns' channels ``chosen``
    (cols,) except its neighbours: minus ``per_collision`` for every ring whose other resonance orders come
    within ``guard_nm`` of another channel (adjacent columns are scored by :func:`pair_penalty`)."""
    lam = np.asarray(lam_j, float)
    out = np.zeros(lam.size)
    for col in range(len(chosen)):
        if abs(col - j) <= 1:
            continue
        there = np.array([float(chosen[col])])
        a, b = (j, col) if j < col else (col, j)
        la, lb = (lam, there) if j < col else (there, lam)
        pen = pair_penalty(
            phys, a, b, la, lb, delta_hi, min_spacing_nm=-np.inf, guard_nm=guard_nm, per_collision=per_collision
        )
        out += pen[:, 0] if j < col else pen[0, :]
    return out


def best_path(scores, transitions) -> tuple[np.ndarray, float]:
    """Indices of one candidate per column maximising sum(scores) + sum(transitions), and that total (dynamic
    programming over columns in wavelength order). ``transitions[j - 1]`` (K_j, K_(j-1)) scores candidate k
    of column j after candidate l of column j - 1 (:func:`pair_penalty` with ``transposed``): the best
    predecessor of every candidate is a maximum along a contiguous row."""
    value = [np.asarray(scores[0], float)]
    back = []
    for j in range(1, len(scores)):
        total = transitions[j - 1] + value[-1][None, :]
        arg = np.argmax(total, axis=1)
        back.append(arg)
        value.append(total[np.arange(total.shape[0]), arg] + scores[j])
    if not np.isfinite(np.max(value[-1])):
        raise ValueError("no channel plan keeps the channels far enough apart within the lasers' tuning range")
    idx = [int(np.argmax(value[-1]))]
    for arg in back[::-1]:
        idx.append(int(arg[idx[-1]]))
    return np.array(idx[::-1]), float(np.max(value[-1]))


def banded_path(scores, transitions, lams, band_nm: float, step_nm: float):
    """:func:`best_path` with every channel inside one band of width ``band_nm`` (the band's start tried
    every ``step_nm``): no resonance order one FSR away from a channel can then reach another channel
    when the band is narrower than the FSR less the guards. Returns (indices, total score).

    Each band's search runs over the candidates inside it only (the ones outside could not be chosen):
    the same path and total as searching every candidate with the outside ones scored -inf.
    """
    first = np.asarray(lams[0])
    lams = [np.asarray(lam, float) for lam in lams]
    sorted_ = [bool(np.all(np.diff(lam) >= 0)) for lam in lams]
    best = None
    for start in np.arange(first.min(), first.max() + step_nm / 2, step_nm):
        inside = [
            _band(lam, start - 1e-9, start + band_nm, ordered) for lam, ordered in zip(lams, sorted_, strict=True)
        ]
        picks = [np.arange(len(lam))[sel] for lam, sel in zip(lams, inside, strict=True)]  # as indices
        if any(pick.size == 0 for pick in picks):
            continue
        sub_scores = [np.asarray(sc, float)[sel] for sc, sel in zip(scores, inside, strict=True)]
        sub_t = [
            t[inside[j + 1], inside[j]] if all(sorted_) else t[np.ix_(picks[j + 1], picks[j])]  # views when sorted
            for j, t in enumerate(transitions)
        ]
        try:
            sub, total = best_path(sub_scores, sub_t)
        except ValueError:
            continue
        if best is None or total > best[1]:
            best = (np.array([pick[k] for pick, k in zip(picks, sub, strict=True)]), total)
    if best is None:
        return best_path(scores, transitions)
    return best


def _band(lam, lo: float, hi: float, ordered: bool):
    """The candidates ``lam`` within [lo, hi]: a slice when ``lam`` is sorted (a view of every array), else indices."""
    if ordered:
        return slice(int(np.searchsorted(lam, lo, side="left")), int(np.searchsorted(lam, hi, side="right")))
    return np.flatnonzero((lam >= lo) & (lam <= hi))


def evaluate(phys: RingPhysics, lam, order, xt_nm, target_range, *, guard_nm: float, m0: float) -> dict:
    """Everything about every ring at channels ``lam`` (cols,) with resonance ``order`` (rows, cols).

    Returns per ring: cold (the order's cold resonance, nm), heat_lo / heat_hi (red shift needed at the
    initialisation point and at the top of the target range, nm), margin (nm), weight_min / weight_max
    (the weights it can reach, tails of the row's other rings included), collision (an order of another
    ring of its row within ``guard_nm`` of its channel), and the operating controls p_mA2.
    """
    lam = np.asarray(lam, float)
    lo, hi = target_range
    c_cold = phys.lambda0_nm + order * phys.fsr_nm
    c = c_cold + xt_nm
    d_lo, d_hi = phys.detuning_nm(lo), phys.detuning_nm(hi)
    usable, left = reach_margins(lam[None, :], c, phys.reach_nm, d_lo, d_hi, m0)
    d_mid = phys.detuning_nm(0.5 * (lo + hi))
    p_mid = np.nan_to_num(np.clip((lam[None, :] - d_mid - c), 0, phys.reach_nm)) / phys.shift_per_mA2_nm
    # tails: every ring of the row at its mid operating point, all its orders, seen at every channel
    res_mid = lam[None, :] - d_mid  # (rows, cols) resonance of each ring at the operating point
    k = np.arange(-2, 3)
    pos = res_mid[:, :, None] + k[None, None, :] * np.nan_to_num(phys.fsr_nm, nan=1e9)[:, :, None]  # (r, ring, k)
    dist = lam[None, None, None, :] - pos[:, :, :, None]  # (rows, ring, k, channel)
    u = 2.0 * dist / phys.fwhm_nm
    t = 1.0 - phys.depth[:, :, None, None] / (1.0 + u**2)
    same = np.arange(lam.size)[:, None] == np.arange(lam.size)[None, :]
    own = same[None, :, None, :] & (k == 0)[None, None, :, None]
    t = np.where(own, 1.0, t)
    tails = np.prod(t, axis=(1, 2))  # (rows, channel)
    d0, d1 = lam[None, :] - c, lam[None, :] - c - phys.reach_nm  # detuning at P = 0 and at P_max
    w0, w1 = phys.own_weight(d0), phys.own_weight(d1)
    crosses = (d1 <= 0) & (d0 >= 0)
    w_min = np.where(crosses, 1.0 - phys.depth, np.minimum(w0, w1)) * tails
    w_max = np.maximum(w0, w1) * tails
    # other orders near a channel at the operating range [lam - d_hi, lam]
    ring_lo = pos - d_hi[:, :, None] + d_mid[:, :, None]
    ring_hi = pos + d_mid[:, :, None]
    gap = np.maximum(0.0, np.maximum(ring_lo[..., None] - lam, lam - ring_hi[..., None]))  # (rows, ring, k, ch)
    # another order (one or two FSR away) of a ring of the row on a channel; the rings' own orders next
    # to the other channels are the tails, counted in the weights
    other = (k != 0)[None, None, :, None]
    collide = np.any((gap < guard_nm) & other, axis=(1, 2))  # (rows, channel)
    return {
        "cold": c_cold,
        "heat_lo": lam[None, :] - c,
        "heat_hi": lam[None, :] - d_hi - c,
        "usable": usable,
        "margin": left,
        "weight_min": w_min,
        "weight_max": w_max,
        "collision": collide,
        "p_mid_mA2": p_mid,
        "tails": tails,
    }
