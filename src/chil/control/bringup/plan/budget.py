"""The total heater budget as a constraint of the channel plan (:mod:`.make_plan`).

Every ring on its laser -- the initialisation point; the programming's targets need a few % less -- needs the
heater power sum_i R_i P_i, P_i the red shift that puts ring i's resonance there over its tuning efficiency.
(Programming to the middle of the target range alone is not enough: an initialisation whose writes the budget
scales down leaves rings off their lasers, and 8 x 8 chips of 0.5 nm spread then end below 3 bits.) Where it is
above ``BUDGET_SHARE`` of the chip's total budget, :func:`fit_budget` changes the plan until it fits:

1. with tunable lasers, every column's channel moves blue (less heating for every ring of the column) by as
   little as needed and at most by its rings' spare left-branch margin (each reachable ring keeps the whole
   target range on the left branch with ``m0`` to spare; the channels keep their spacing and the lasers'
   range), so long as no ring the plan reached is lost and no new collision appears;
2. where that is not enough, rings are ruled out and *parked*: held at the least heating that keeps their dip
   ``park_linewidths`` line widths from every channel of their row (left at P = 0, a ring's cold dip may sit on a
   bluer channel and spoil the rings programmed there; on 8 x 8 chips at 0.5 nm that cost the kept rings 6-8
   bits) -- first the rings the plan could not reach anyway, then those whose parking saves the most power, until
   the rest fits.

What was done is in the plan's notes; the parked rings and their controls are ``plan.parked_mA2``, and the
initialisation and the programming hold them there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.control.bringup.plan.search import RingPhysics, evaluate

__all__ = ["BudgetFit", "fit_budget", "plan_power_mW", "parking_mA2", "reaches", "BUDGET_SHARE"]

#: Share of the total heater budget the bank on its lasers may use: the rest is room for the programming's
#: excursions (the right branch, a method's probes).
BUDGET_SHARE = 0.97


@dataclass(frozen=True)
class BudgetFit:
    """The plan after :func:`fit_budget`: channels ``lam``, crosstalk heat ``xt``, evaluation ``ev``, the rings it
    reaches, the parked rings' controls (rows, cols; NaN where not parked), the notes, and ``why`` (the budget's
    numbers, for the reasons)."""

    lam: np.ndarray
    xt: np.ndarray
    ev: dict
    reachable: np.ndarray
    parked_mA2: np.ndarray
    notes: tuple
    why: str


def plan_power_mW(phys: RingPhysics, ev: dict, parked, *, key: str = "heat_lo") -> np.ndarray:
    """(rows, cols) heater power (mW) of every ring under the evaluated plan on its laser (the initialisation
    point; ``key="p_mid_mA2"``: at the middle of the target range), a parked ring's at its parking controls
    (``parked``: mA^2, NaN where not parked), 0 where not found."""
    if key == "heat_lo":
        p = np.clip(np.nan_to_num(ev["heat_lo"], nan=0.0), 0.0, phys.reach_nm) / phys.shift_per_mA2_nm
    else:
        p = np.nan_to_num(ev[key], nan=0.0)
    p = np.where(np.isfinite(parked), parked, p)
    return np.where(phys.found, phys.heater_ohm * p * 1e-3, 0.0)


def parking_mA2(phys: RingPhysics, lam, ev: dict, *, clear_nm: float) -> np.ndarray:
    """(rows, cols) the least P (mA^2) that puts each ring's dip at least ``clear_nm`` from every channel of its row
    (its cold resonance, the order the plan uses, plus the crosstalk heat, red-shifted by its heater), at most its
    heater's reach; NaN for rings not found."""
    lam = np.sort(np.asarray(lam, dtype=float))
    c = lam[None, :] - np.asarray(ev["heat_lo"], dtype=float)  # the operating point's cold resonance
    x = c.copy()
    for _ in range(lam.size + 1):  # step past every channel the dip would sit on, bluest first
        d = x[..., None] - lam
        inside = np.abs(d) < clear_nm
        x = np.where(np.any(inside, axis=-1), np.max(np.where(inside, lam + clear_nm, -np.inf), axis=-1), x)
    reach = np.asarray(phys.reach_nm, dtype=float)
    p = np.clip(x - c, 0.0, reach) / phys.shift_per_mA2_nm
    return np.where(phys.found, p, np.nan)


def _settled(phys, lam, order, xt, target_range, parked, guard_nm, m0, rounds: int = 2):
    """Evaluate at ``lam`` with the crosstalk heat re-computed at the operating points (parked rings at theirs)."""
    ev = evaluate(phys, lam, order, xt, target_range, guard_nm=guard_nm, m0=m0)
    for _ in range(rounds):
        p = np.where(np.isfinite(parked), parked, ev["p_mid_mA2"])
        xt = phys.crosstalk_fraction * phys.shift_per_mA2_nm * (p.sum() - p)
        ev = evaluate(phys, lam, order, xt, target_range, guard_nm=guard_nm, m0=m0)
    return ev, xt


def _shifted(lam, ev, reachable, frac: float, *, m0: float, spacing_nm: float, tuning) -> np.ndarray:
    """Channels moved blue by ``frac`` of each column's spare left-branch margin, spacing and tuning range kept."""
    spare = np.where(reachable & (ev["margin"] >= m0), ev["heat_hi"] - m0, np.inf)
    spare = np.where(reachable & (ev["margin"] < m0), 0.0, spare)
    col = np.min(spare, axis=0)
    col = np.where(np.isfinite(col), np.clip(col, 0.0, None), 0.0)
    out = np.array(lam, dtype=float) - frac * col
    lo = -np.inf if tuning is None else np.broadcast_to(np.asarray(tuning.min_nm, float), out.shape)
    out = np.maximum(out, lo)
    for j in range(1, out.size):
        out[j] = min(lam[j], max(out[j], out[j - 1] + spacing_nm))
    return out


def fit_budget(
    phys: RingPhysics,
    lam,
    order,
    xt,
    ev: dict,
    reachable,
    target_range,
    *,
    guard_nm: float,
    m0: float,
    spacing_nm: float,
    tuning,
    park_linewidths: float = 2.0,
) -> BudgetFit:
    """The plan at channels ``lam`` made to fit ``BUDGET_SHARE`` of ``phys.budget_mW`` (see the module docstring).

    ``tuning``: the lasers' :class:`chil.chip.LaserTuning` when the plan may move them, else None.
    """
    lam = np.asarray(lam, dtype=float)
    parked = np.full(reachable.shape, np.nan)  # parked rings' controls (mA^2), NaN: not parked
    limit = BUDGET_SHARE * phys.budget_mW
    start = float(plan_power_mW(phys, ev, parked).sum())
    mid = float(plan_power_mW(phys, ev, parked, key="p_mid_mA2").sum())
    why = (
        f"every ring on its laser needs about {start:.0f} mW ({mid:.0f} mW at the middle of the target range), "
        f"the budget is {phys.budget_mW:.0f} mW"
    )
    if start <= limit:
        return BudgetFit(lam, xt, ev, reachable, parked, (), why)
    notes = [f"{why}: the plan was changed to fit {100 * BUDGET_SHARE:.0f} % of it"]
    if tuning is not None:

        def trial(frac: float):
            new = _shifted(lam, ev, reachable, frac, m0=m0, spacing_nm=spacing_nm, tuning=tuning)
            ev_new, xt_new = _settled(phys, new, order, xt, target_range, parked, guard_nm, m0)
            keeps = bool(np.all(reaches(phys, ev_new, target_range) | ~reachable)) and not np.any(
                ev_new["collision"] & ~ev["collision"]
            )
            return new, ev_new, xt_new, float(plan_power_mW(phys, ev_new, parked).sum()), keeps

        best = trial(1.0)
        lo, hi = 0.0, 1.0
        for _ in range(7):  # the smallest move that fits, else the largest that keeps every ring the plan reached
            mid = 0.5 * (lo + hi)
            t = trial(mid)
            if best[4] and best[3] <= limit:
                lo, hi, best = (lo, mid, t) if t[4] and t[3] <= limit else (mid, hi, best)
            elif best[4]:
                break  # the whole spare margin is not enough: keep it and leave rings parked
            else:
                lo, hi, best = (mid, hi, t) if t[4] else (lo, mid, best)
        if best[4] and best[3] < start:
            moved = float(np.max(lam - best[0]))
            lam, ev, xt = best[0], best[1], best[2]
            reachable = reaches(phys, ev, target_range) & reachable
            notes.append(f"channels moved up to {moved * 1e3:.0f} pm blue: about {best[3]:.0f} mW")
    for _ in range(4):
        power = plan_power_mW(phys, ev, parked)
        if power.sum() <= limit:
            break
        park = parking_mA2(phys, lam, ev, clear_nm=park_linewidths * phys.fwhm_nm)
        saving = np.where(np.isfinite(parked) | ~np.isfinite(park), -np.inf, power - phys.heater_ohm * park * 1e-3)
        # rings out of reach first (they were ruled out already), then those whose parking saves the most
        key = np.where(reachable, saving, saving + 1e9)
        order_idx = np.argsort(key.ravel())[::-1]
        order_idx = order_idx[np.isfinite(saving.ravel()[order_idx]) & (saving.ravel()[order_idx] > 0)]
        if not order_idx.size:
            break
        cut = np.cumsum(saving.ravel()[order_idx])
        n = int(np.searchsorted(cut, power.sum() - limit) + 1)
        parked.ravel()[order_idx[:n]] = park.ravel()[order_idx[:n]]
        ev, xt = _settled(phys, lam, order, xt, target_range, parked, guard_nm, m0)
    held = np.isfinite(parked)
    reachable = reaches(phys, ev, target_range) & reachable & ~held
    total = float(plan_power_mW(phys, ev, parked).sum())
    if np.any(held):
        notes.append(f"{int(held.sum())} ring(s) ruled out and parked between the channels: about {total:.0f} mW")
    if total > phys.budget_mW:
        notes.append(
            f"still about {total:.0f} mW: the heater budget of {phys.budget_mW:.0f} mW scales every write down"
        )
    return BudgetFit(lam, xt, ev, reachable, parked, tuple(notes), why)


def reaches(phys: RingPhysics, ev: dict, target_range) -> np.ndarray:
    """Rings that reach the whole target range at the evaluated channels (found, usable, no collision)."""
    lo, hi = target_range
    tol = 2e-3
    return (
        phys.found
        & (ev["usable"] >= 0)
        & (ev["weight_min"] <= lo + tol)
        & (ev["weight_max"] >= hi - tol)
        & ~ev["collision"]
    )
