"""Steps 1-2 of the channel search (:mod:`.joint_search`): where each column's channel can sit on the FSR circle, and
the arrangements of the columns there (a beam search), unwrapped into increasing absolute wavelengths.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from chil.control.bringup.plan.reach import AiryRings

__all__ = ["RingModel", "column_windows", "beam", "diverse", "unwrap"]


@dataclass(frozen=True)
class RingModel:
    """What the search knows: the rings, a heater model (``controls``, ``own_shift``, ``reach_nm``,
    ``p_max``), the heaters' resistance (rows, cols), the total budget (mW), the lasers' range (nm) and the most
    crosstalk shift each ring can receive from all other heaters at P_max (nm, (rows, cols))."""

    rings: AiryRings
    heater: Any
    heater_ohm: np.ndarray
    budget_mW: float
    laser_range_nm: tuple
    crosstalk_bound_nm: np.ndarray


def _column(r: AiryRings, j) -> AiryRings:
    sl = (slice(None), slice(j, j + 1)) if isinstance(j, int) else (slice(None), j)
    return AiryRings(r.lambda0_nm[sl], r.fsr_nm[sl], r.depth[sl], r.finesse[sl], r.present[sl])


def column_windows(model: RingModel, target_range, *, step_nm: float, centres_nm=None, left: bool = False) -> list:
    """Per column (step 1): (positions (K,), margin at the lowest target (rows, K), at the highest (rows, K), and
    how many of its (ring, target) pairs cannot be reached there at all):
    positions over one FSR (around ``centres_nm[j]``, default the middle of the column's rings' reach) where every
    present ring of the column can reach both targets on its own (where some ring can nowhere: where the fewest
    cannot); margins (nm) on its better branch (``left``:
    the highest target's on the left branch, negative where that needs more than the heater gives or less than
    nothing) with half the crosstalk bound, +inf for absent rings."""
    r, h = model.rings, model.heater
    reach, xt = h.reach_nm, np.asarray(model.crosstalk_bound_nm, dtype=float)
    out = []
    for j in range(r.shape[1]):
        c = r.lambda0_nm[:, j]
        present = r.present[:, j]
        fsr = float(np.median(r.fsr_nm[present, j])) if np.any(present) else 1.0
        if centres_nm is None:
            centre = float(np.median(c[present]) + np.median(reach[present, j]) / 2) if np.any(present) else 0.0
        else:
            centre = float(centres_nm[j])
        lam = np.arange(centre - fsr / 2, centre + fsr / 2, step_nm)
        col = (slice(None), slice(j, j + 1))
        count = np.zeros(lam.size)
        margins = []
        base = c[:, None] + np.round((lam[None, :] - c[:, None] - reach[col] / 2) / r.fsr_nm[col]) * r.fsr_nm[col]
        for n, t in enumerate(target_range):
            d = _column(r, j).detuning_for(np.full((r.shape[0], 1), t))  # (rows, 1)
            best = np.full((r.shape[0], lam.size), -np.inf)
            can = np.zeros((r.shape[0], lam.size), bool)
            for b in (-1.0, 1.0):
                shift = np.mod(lam[None, :] + b * d - c[:, None], r.fsr_nm[col])
                can |= np.isfinite(d) & (shift <= reach[col] + xt[col])
                own = shift - 0.5 * xt[col]
                if left and n == 1:  # the order the ring uses on its laser; left branch only
                    if b > 0:
                        continue
                    own = lam[None, :] + b * d - base - 0.5 * xt[col]
                best = np.maximum(best, np.where(np.isfinite(d), np.minimum(own, reach[col] - own), -np.inf))
            count += np.sum(~(can | ~present[:, None]), axis=0)
            margins.append(np.where(present[:, None], best, np.inf))
        possible = count == np.min(count)  # every ring can, or (a ring out of reach anywhere) as many as can be
        out.append((lam[possible], margins[0][:, possible], margins[1][:, possible], int(np.min(count))))
    return out


#: The beam's allowance for what a row's dips do to each other beyond one pass of tails: a ring at the highest
#: target sits as far from its channel as if its row's other dips took 4 % of its channel's light, and a ring
#: whose own dip would have to give more than 97 % of its top (the cliff where two rings push each other's dips
#: onto their channels) counts as out of reach.
BEAM_OWN_TAILS, BEAM_CLIFF = 0.96, 0.97


def _extra_detuning(rings: AiryRings, high: float, lost) -> np.ndarray:
    """How much further from its channel a ring must sit for the highest target when its row's other dips take
    ``lost`` (-ln of their transmission) at its channel (nm; inf near or beyond what its own dip can make up for,
    :data:`BEAM_CLIFF`)."""
    need = high * np.exp(lost)
    top = 1.0 - rings.depth / (1.0 + rings.finesse)
    d = rings.detuning_for(need)
    return np.where(np.isfinite(d) & (need <= BEAM_CLIFF * top), d - rings.detuning_for(high), np.inf)


def beam(
    model: RingModel, windows, target_range, *, width: int, per_column: int, rows=None, left: bool = False
) -> np.ndarray:
    """Arrangements (n, cols) of positions on the FSR circle, best first (step 2); ``rows``: the rows scored
    (default all); ``left``: each row's other dips counted where they sit at their highest target on the left
    branch (blue of their channels), else on their channels."""
    r = model.rings if rows is None else _rows(model.rings, rows)
    sel = slice(None) if rows is None else rows
    n_rows = r.shape[0]
    period = float(np.median(model.rings.fsr_nm[model.rings.present])) if np.any(model.rings.present) else 1.0
    high = float(target_range[1])
    pos, loss = np.zeros((1, 0)), np.zeros((1, n_rows, 0))
    m_lo, m_hi = np.zeros((1, n_rows, 0)), np.zeros((1, n_rows, 0))
    for j, (lam, lo_j, hi_j, _) in enumerate(windows):
        lo_j, hi_j = lo_j[sel], hi_j[sel]
        if lam.size == 0:
            return np.zeros((0, len(windows)))
        col = np.minimum(np.min(lo_j, axis=0), np.min(hi_j, axis=0))
        if lam.size > per_column:  # the best positions and an even spread of the rest
            best = np.argsort(col)[::-1][: per_column // 2]
            keep = np.unique(np.r_[best, np.linspace(0, lam.size - 1, per_column // 2).astype(int)])
            lam, lo_j, hi_j = lam[keep], lo_j[:, keep], hi_j[:, keep]
        delta = np.mod(lam[None, :, None] - pos[:, None, :] + period / 2, period) - period / 2  # (B, M, j)
        placed = _column(r, slice(0, j))
        off_p = np.nan_to_num(placed.detuning_for(high / BEAM_OWN_TAILS)) if left else 0.0  # (rows, j)
        off_j = np.nan_to_num(_column(r, j).detuning_for(high / BEAM_OWN_TAILS)) if left else 0.0  # (rows, 1)
        t_placed = placed.transmission(delta[:, :, None, :] + off_p)  # the placed rings of each row at channel j
        own_loss = np.sum(-np.log(np.clip(t_placed, 1e-12, None)), axis=-1)  # (B, M, rows)
        t_new = _column(r, j).transmission(-delta[:, :, None, :] + off_j)  # ring j of each row at the placed channels
        new_loss = loss[:, None] - np.log(np.clip(t_new, 1e-12, None))
        extra = _extra_detuning(_column(r, j), high, own_loss[..., None])[..., 0]
        with np.errstate(invalid="ignore"):  # absent rings: +inf margins less +inf tails, NaN, left out by fmin
            eff_j = np.fmin(lo_j.T[None], hi_j.T[None] - extra)
            eff_p = np.fmin(m_lo[:, None], m_hi[:, None] - _extra_detuning(placed, high, new_loss))
        score = np.sum(_soft(eff_j), axis=-1) + np.sum(_soft(eff_p), axis=(-2, -1))  # (B, M)
        flat = np.argsort(-score, axis=None, kind="stable")[:width]
        a, b = np.unravel_index(flat, score.shape)
        pos = np.concatenate([pos[a], lam[b][:, None]], axis=1)
        loss = np.concatenate([new_loss[a, b], own_loss[a, b][..., None]], axis=-1)
        m_lo = np.concatenate([m_lo[a], lo_j.T[b][..., None]], axis=-1)
        m_hi = np.concatenate([m_hi[a], hi_j.T[b][..., None]], axis=-1)
    return pos


def _soft(margin_nm) -> np.ndarray:
    """A ring's share of the beam's score: its margin up to 0.3 nm, and five times any shortfall below zero (down
    to -1 nm): every ring counts, and a ring that cannot reach its target costs much more than wide margins
    elsewhere earn."""
    m = np.clip(np.nan_to_num(margin_nm, nan=-1.0, neginf=-1.0, posinf=0.3), -1.0, 0.3)
    return m + 4.0 * np.minimum(m, 0.0)


def _rows(r: AiryRings, rows) -> AiryRings:
    return AiryRings(r.lambda0_nm[rows], r.fsr_nm[rows], r.depth[rows], r.finesse[rows], r.present[rows])


def diverse(states, period_nm: float) -> np.ndarray:
    """``states`` (best first) round robin over their arrangements (the columns' cyclic order on the FSR circle):
    the best of every arrangement, then the second best of each, ..."""
    pos = np.mod(states - states[:, :1], period_nm)
    seen: dict = {}
    rank = np.empty(len(states), dtype=int)
    for k, p in enumerate(pos):
        key = tuple(np.argsort(p, kind="stable"))
        rank[k] = seen.get(key, 0)
        seen[key] = rank[k] + 1
    return states[np.lexsort((np.arange(len(states)), rank))]


def unwrap(model: RingModel, states) -> np.ndarray:
    """Increasing absolute channels (n, cols): each column's position moved by whole FSRs of its rings."""
    r = model.rings
    fsr = np.array(
        [np.median(r.fsr_nm[r.present[:, j], j]) if np.any(r.present[:, j]) else 1.0 for j in range(r.shape[1])]
    )
    out = np.array(states, dtype=float)
    for j in range(1, out.shape[1]):
        n = np.ceil((out[:, j - 1] - out[:, j]) / fsr[j] + 1e-9)
        out[:, j] += np.maximum(n, 0.0) * fsr[j]
    return out
