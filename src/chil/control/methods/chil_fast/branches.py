"""Which side of its resonance each ring of ``chil-fast`` is on, from how the last step moved it."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["resolve_branches"]


def resolve_branches(s, p, d, usable, var, *, flip_min_nm: float):
    """Which side of its resonance each ring was on at the last two readings, from how it moved.

    A reading gives |detuning| only; the step's plan says how much the detuning should have
    decreased (``planned``, scaled to the step really applied). Of the four sign combinations of
    the previous and the present reading, the one whose change matches the plan best is taken,
    if it beats the assumed one by more than ``flip_min_nm`` and three reading errors: a ring
    that moved against the plan is on the other branch now; one whose move only fits if it
    was on the other branch before (e.g. it started red of its laser and the step brought it
    across) gets its previous reading corrected, and its older readings are dropped from the fit.
    ``s`` is a :class:`chil.control.methods.chil_fast.chil_fast.ChilFastState`, ``p`` the controls just applied (mA^2),
    ``d`` the signed detunings (nm) under the assumed branches, ``var`` their variances (nm^2).
    Returns (state, signed d).
    """
    m = s.memory
    if s.outlook.planned is None or not np.any(m.n > 0):
        return s, d
    memory = m.d.shape[-3]
    prev = m.d[..., -1, :, :]
    dp_plan = s.p_mA2 - m.p[..., -1, :, :]
    dp = p - m.p[..., -1, :, :]
    moved = np.abs(dp_plan) > 1e-12
    planned = s.outlook.planned * np.where(moved, dp / np.where(moved, dp_plan, 1.0), 0.0)
    misfit = [np.abs(a * prev - b * d - planned) for a, b in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    best = np.argmin(np.stack(misfit), axis=0)
    best_misfit = np.min(np.stack(misfit), axis=0)
    sigma = np.sqrt(
        np.where(np.isfinite(var), var, 0.0) + np.where(np.isfinite(m.var[..., -1, :, :]), m.var[..., -1, :, :], 0.0)
    )
    has = (m.n > 0)[..., None, None] & usable & np.isfinite(m.var[..., -1, :, :])
    # a ring that was not moved (held by the driver, or by this method) cannot tell its branch from a move
    change = has & (np.abs(dp) > 1e-9) & (misfit[0] - best_misfit > np.maximum(flip_min_nm, 3.0 * sigma))
    best = np.where(change, best, 0)
    flip_now = (best == 1) | (best == 3)
    flip_prev = best >= 2
    hist_d = m.d.copy()
    hist_d[..., -1, :, :] = np.where(flip_prev, -prev, prev)
    hist_var = np.where(flip_prev[..., None, :, :] & (np.arange(memory) < memory - 1)[:, None, None], np.inf, m.var)
    return dataclasses.replace(s, memory=dataclasses.replace(m, d=hist_d, var=hist_var)), np.where(flip_now, -d, d)
