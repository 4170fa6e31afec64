"""Per row of the decoded identification: segments of the spectrum assigned to rings, the FSR estimate, and
the dips nothing explains (helpers of :func:`chil.control.bringup.identify.decode.decode_rows`)."""

from __future__ import annotations

import numpy as np

__all__ = [
    "moved_dip_nm",
    "agreement_matrix",
    "assign_row",
    "fsr_estimate",
    "ring_entry",
    "row_segments",
    "unexplained_dips",
]


def _segments(key, inside, min_width: int, gap: int):
    """Regions (lo, hi, key) of one row: every cold dip (a run of ``inside``, gaps < ``gap`` bridged) is cut
    where its decoded key changes; pieces shorter than ``min_width`` samples (flicker at the edges of a
    dip or between two rings) join their longer neighbour."""
    out: list = []
    idx = np.flatnonzero(inside)
    if idx.size == 0:
        return out
    breaks = np.flatnonzero(np.diff(idx) > gap)
    for lo, hi in zip(np.r_[idx[0], idx[breaks + 1]], np.r_[idx[breaks], idx[-1]] + 1, strict=True):
        k = key[lo:hi]
        cut = np.flatnonzero(np.diff(k)) + 1
        runs = [[int(a), int(b), int(k[a])] for a, b in zip(np.r_[0, cut], np.r_[cut, len(k)], strict=True)]
        while len(runs) > 1 and min(b - a for a, b, _ in runs) < min_width:
            m = int(np.argmin([b - a for a, b, _ in runs]))
            width = [b - a for a, b, _ in runs]
            n = m - 1 if m == len(runs) - 1 or (m > 0 and width[m - 1] >= width[m + 1]) else m + 1
            runs[n] = [min(runs[n][0], runs[m][0]), max(runs[n][1], runs[m][1]), runs[n][2]]
            del runs[m]
            merged = [runs[0]]
            for r in runs[1:]:
                if r[2] == merged[-1][2]:
                    merged[-1][1] = r[1]
                else:
                    merged.append(r)
            runs = merged
        out += [
            (int(lo) + a, int(lo) + b, key_)
            for a, b, key_ in runs
            if b - a >= min_width and int(lo) + a > 0 and int(lo) + b < len(key)
        ]
    return out


def _dip_centre(grid, t0_row, lo, hi) -> tuple[float, bool]:
    """Centre of the cold dip in [lo, hi): the minimum of the (lightly smoothed) transmission, refined by a
    parabola; and whether the minimum is the region's own (inside it, not at an edge it shares with a
    neighbouring ring's region)."""
    seg = np.convolve(t0_row[max(lo - 2, 0) : hi + 2], np.ones(5) / 5, mode="same")[lo - max(lo - 2, 0) :][: hi - lo]
    m = int(np.argmin(seg))
    own = 0 < m < hi - lo - 1
    shift = 0.0
    if own:
        y0, y1, y2 = seg[m - 1], seg[m], seg[m + 1]
        den = y0 - 2 * y1 + y2
        shift = float(np.clip(0.5 * (y0 - y2) / den, -1, 1)) if den > 0 else 0.0
    return float(grid[lo + m] + shift * (grid[1] - grid[0])), own


def unexplained_dips(segs, orders, fsr, fwhm_nm, ell_max) -> tuple:
    """Per row, the strong cold dips that no identified ring (nor an order of one, an FSR away) accounts
    for: a ring whose heater does not move it (an open heater), or a resonance of something else."""
    out = []
    for i, rs in enumerate(segs):
        known = orders[i][np.isfinite(orders[i])]
        if np.isfinite(fsr) and known.size:
            known = (known[:, None] + fsr * np.arange(-2, 3)[None, :]).ravel()
        lost = [
            round(sg["pos"], 4)
            for sg in rs
            if sg["level"] >= 0.5 * ell_max and (known.size == 0 or np.min(np.abs(known - sg["pos"])) > fwhm_nm)
        ]
        out.append(tuple(lost))
    return tuple(out)


def row_segments(grid, t0_row, l0_row, vote_row, trust_row, key_row, inside, min_width, gap, clear) -> list:
    """The decoded regions of one row: position, strength, mean vote and its weight per bit, capacity
    (how many rings it may hold)."""
    out = []
    for lo, hi, _ in _segments(key_row, inside, min_width, gap):
        pos, own = _dip_centre(grid, t0_row, lo, hi)
        w = l0_row[lo:hi]
        wt = trust_row[:, lo:hi] * w
        v = np.sum(vote_row[:, lo:hi] * wt, axis=1) / np.maximum(np.sum(wt, axis=1), 1e-12)
        weight = np.sum(wt, axis=1) / np.sum(w)
        unclear = (np.abs(v) <= clear) | (weight < 0.25)
        out.append(
            {
                "pos": pos,
                "own": own,
                "level": float(np.max(w)),
                "vote": v,
                "weight": weight,
                "shared": bool(np.any(unclear)) or not own,
                "capacity": int(min(4, 1 + np.sum(unclear))) if own else 2,
                "still": bool(np.all(np.abs(v) <= clear) and np.all(weight >= 0.25)),
            }
        )
    return out


def agreement_matrix(segs, slots, signs) -> np.ndarray:
    """How well every column's code (rows of ``signs``, +-1 per bit) matches the votes of the segments ``segs[k]``
    for k in ``slots``, weighted by each bit's trust: sum(weight x vote x sign) / sum(weight), (cols, len(slots))."""
    slots = list(slots)
    if not slots:
        return np.zeros((len(signs), 0))
    w = np.array([segs[k]["weight"] for k in slots], dtype=float)  # (slots, bits)
    wv = w * np.array([segs[k]["vote"] for k in slots], dtype=float)
    num = np.sum(wv[None, :, :] * np.asarray(signs, dtype=float)[:, None, :], axis=-1)
    return num / np.maximum(np.sum(w, axis=1), 1e-12)[None, :]


def _mix_err(seg, signs_of_members) -> float:
    """Distance between a segment's votes and the mean code of the rings it would hold (trust-weighted)."""
    pred = np.mean(signs_of_members, axis=0) if len(signs_of_members) else np.zeros_like(seg["vote"])
    return float(np.sqrt(np.sum(seg["weight"] * (seg["vote"] - pred) ** 2)))


def assign_row(segs, signs) -> list:
    """Column -> index of its segment (or None).

    First the assignment that maximises the summed strength x code agreement (a segment with unclear
    bits may hold several rings). Then every column still missing joins the segment whose vote it
    explains best as a mixture: a dip of m rings votes the mean of their codes (+-1 per bit), so a
    column joins where the mean code of the segment's rings, with it, comes markedly closer to the
    segment's vote (three rings in one dip, say).
    """
    from scipy.optimize import linear_sum_assignment

    cols = len(signs)
    if not segs:
        return [None] * cols
    slots = [k for k, sg in enumerate(segs) for _ in range(sg["capacity"])]
    agree = agreement_matrix(segs, slots, signs)  # (cols, slots)
    score = np.array([segs[k]["level"] for k in slots])[None, :] * np.clip(agree, 0, None) ** 2
    r, c = linear_sum_assignment(-score)
    out: list = [None] * cols
    for j, k in zip(r, c, strict=True):
        if agree[j, k] > 0.25:
            out[j] = slots[k]
    changed = True
    while changed:
        changed = False
        missing = [j for j in range(cols) if out[j] is None]
        options = [[j] for j in missing] + [[a, b] for n, a in enumerate(missing) for b in missing[n + 1 :]]
        best = None
        for new in options:
            for k, sg in enumerate(segs):
                members = [m for m in range(cols) if out[m] == k]
                before, after = _mix_err(sg, signs[members]), _mix_err(sg, signs[members + new])
                gain = (before - after) / len(new)
                if gain > 0.25 and after < 0.6 and (best is None or gain > best[2]):
                    best = (new, k, gain)
        if best is not None:
            for j in best[0]:
                out[j] = best[1]
            segs[best[1]]["shared"], changed = True, True
    return out


def fsr_estimate(segs, found, agreements, min_gap_nm: float) -> float:
    """Median spacing between a cleanly decoded ring and its other clean orders (nm; NaN if none seen);
    ``agreements``: per row, every column's code against every region (:func:`agreement_matrix`)."""
    gaps = []
    for rs, row, agree in zip(segs, found, agreements, strict=True):
        for j, k in enumerate(row):
            if k is None or rs[k]["shared"]:
                continue
            others = [
                abs(sg["pos"] - rs[k]["pos"])
                for m, sg in enumerate(rs)
                if m != k
                and agree[j, m] > 0.8
                and sg["level"] > 0.5 * rs[k]["level"]
                and abs(sg["pos"] - rs[k]["pos"]) > min_gap_nm
            ]
            if others:
                gaps.append(min(others))
    return float(np.median(gaps)) if gaps else float("nan")


def ring_entry(rs, k, sign, fsr, fwhm_nm, ell_max, *, agreement=None) -> dict:
    """One identified ring: its orders -- the assigned region, and per other order (one or two FSR away)
    the strongest region there that agrees with the ring's code. ``agreement``: the code's agreement with every
    region of the row (:func:`agreement_matrix`; found here when not given)."""
    sg = rs[k]
    agreement = agreement_matrix(rs, range(len(rs)), [sign])[0] if agreement is None else agreement
    orders = [sg["pos"]]
    if np.isfinite(fsr):
        tol = 0.02 * fsr + 2 * fwhm_nm
        best: dict = {}
        for m, other in enumerate(rs):
            n = round((other["pos"] - sg["pos"]) / fsr)
            agree = agreement[m]
            if m != k and n != 0 and abs(other["pos"] - sg["pos"] - n * fsr) < tol and agree > 0.6:
                if n not in best or other["level"] * agree > best[n][0]:
                    best[n] = (other["level"] * agree, other["pos"])
        orders += [pos for _, pos in best.values()]
    agree = agreement[k]
    conf = np.clip(sg["level"] / (0.5 * ell_max), 0, 1) * np.clip(agree / 0.7, 0, 1) * (0.5 if sg["shared"] else 1.0)
    return {
        "orders": orders,
        "best": sg["pos"],
        "shared": sg["shared"],
        "confidence": float(conf),
        "depth": float(1.0 - np.exp(-sg["level"])) if not sg["shared"] else float("nan"),
    }


def moved_dip_nm(grid, ell_b_row, predicted_nm, half_window_nm) -> float:
    """Centre of the strongest dip within +-``half_window_nm`` of ``predicted_nm`` in one pattern's row."""
    lo, hi = np.searchsorted(grid, [predicted_nm - half_window_nm, predicted_nm + half_window_nm])
    if hi - lo < 3:
        return float("nan")
    seg = 1.0 - np.exp(-ell_b_row[lo:hi])
    k = int(np.argmax(seg))
    if seg[k] < 0.3:
        return float("nan")
    w = np.where(seg >= 0.5 * seg[k], seg, 0.0)
    return float(np.sum(grid[lo:hi] * w) / np.sum(w))
