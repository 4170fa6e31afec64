"""The one-ring model the bring-up programs with (:mod:`.bring_up`, step 3): kept where it agrees with the
identification, else characterised again on the rings the plan gives the widest margins, else made from what the
identification measured.
"""

from __future__ import annotations

import numpy as np

from chil.chip import Chip
from chil.control.bringup.identify.identify import RingMap
from chil.control.bringup.plan.channel_plan import ChannelPlan
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel

__all__ = [
    "model_rings_from_plan",
    "lorentzian_model",
    "model_from_identification",
    "model_for_plan",
    "consistent",
]


def model_rings_from_plan(plan: ChannelPlan, n: int = 4) -> list:
    """Rings to characterise, best first (at most ``n``): reachable, identified with confidence, with a wide
    margin, and no other cold resonance of their row within three line widths of their channel (the
    tuning curve is measured with every other heater off)."""
    rmap = plan.ring_map
    fsr = rmap.ring_fsr_nm()
    room = np.full(plan.shape, np.inf)  # distance (nm) from the ring's channel to its row's other cold dips
    for i, j in np.ndindex(plan.shape):
        others = np.delete(np.arange(plan.shape[1]), j)
        k = np.arange(-2, 3)[None, :]
        dips = (rmap.lambda0_nm[i, others][:, None] + k * np.nan_to_num(fsr[i, others], nan=1e9)[:, None]).ravel()
        dips = dips[np.isfinite(dips)]
        if dips.size:
            room[i, j] = float(np.min(np.abs(dips - plan.wavelengths_nm[j])))
    ok = (
        plan.reachable
        & (rmap.confidence >= 0.5)
        & np.isfinite(plan.margin_nm)
        & (room > 3 * rmap.fwhm_nm)
        & (plan.heat_nm > 0.3)
    )
    if not np.any(ok):
        return []
    score = np.where(ok, np.minimum(plan.margin_nm, 0.5) + 0.2 * np.minimum(room, 1.0) + 0.2 * rmap.confidence, -np.inf)
    order = np.argsort(score.ravel())[::-1][: int(np.sum(ok))][:n]
    return [tuple(int(v) for v in np.unravel_index(k, plan.shape)) for k in order]


def lorentzian_model(
    *, gamma_nm_per_mA2: float, fwhm_nm: float, depth: float, w_high: float = 0.9, p_switch_mA2: float = 20.0
) -> OneRingModel:
    """A one-ring model of a Lorentzian dip of width ``fwhm_nm`` and depth ``depth`` tuned at ``gamma_nm_per_mA2``:
    G_max = 2 x 0.6495 x A gamma / FWHM, G_min the slope where the left branch crosses ``w_high``."""
    from chil.control.model.lineshape import LORENTZ_MAX_SLOPE, LineShape

    a = float(np.clip(depth if np.isfinite(depth) else 0.98, 0.5, 0.999))
    gamma = float(gamma_nm_per_mA2)
    g_max = 2.0 * LORENTZ_MAX_SLOPE * a * gamma / fwhm_nm
    shape = LineShape(depth=a, fwhm_nm=fwhm_nm, gamma_nm_per_mA2=gamma)
    g_min = float(abs(shape.slope_per_mA2(w_high)))
    return OneRingModel(
        gamma_nm_per_mA2=gamma,
        g_min_per_mA2=min(g_min, 0.5 * g_max),
        g_max_per_mA2=g_max,
        p_switch_mA2=p_switch_mA2,
        ring=(0, 0),
    )


def model_from_identification(
    rmap: RingMap, *, depth: float | None = None, w_high: float = 0.9, p_switch_mA2: float = 20.0
) -> OneRingModel:
    """A one-ring model from what the identification measured (no ring of its own could be characterised):
    gamma = the median shift per mA^2, the dip a Lorentzian of the measured line width (:func:`lorentzian_model`)."""
    a = float(np.nanmedian(rmap.depth)) if depth is None else float(depth)
    return lorentzian_model(
        gamma_nm_per_mA2=float(rmap.shift_per_mA2_nm),
        fwhm_nm=rmap.fwhm_nm,
        depth=a,
        w_high=w_high,
        p_switch_mA2=p_switch_mA2,
    )


def consistent(model: OneRingModel, rmap: RingMap, tolerance: float) -> bool:
    """The model agrees with the identification: its ring's tuning efficiency within ``tolerance`` of the
    measured one, and its line width within 30 % of the cold dips' (when both are known)."""
    measured = rmap.ring_shift_nm_per_mA2()[model.ring]
    if abs(model.gamma_nm_per_mA2 / measured - 1) > tolerance:
        return False
    from chil.control.model.lineshape import LineShape

    width = LineShape.from_model(model).fwhm_mA2 * measured
    cold = rmap.cold_fwhm_nm
    return not (np.isfinite(cold) and not 0.7 * cold <= width <= 1.3 * cold)


def model_for_plan(
    chip: Chip, plan: ChannelPlan, prior: OneRingModel | None = None, *, tolerance: float = 0.15, cold=None
) -> tuple[OneRingModel, bool]:
    """The one-ring model to program with under ``plan`` (applied), and whether it was made here.

    ``prior`` is kept if it agrees with the identification (:func:`_consistent`); otherwise the rings
    the plan gives the widest margins are characterised, the first that agrees is used; if none
    does, the model is made from what the identification measured. ``cold``: (grid, spectra) of every row at
    zero current already taken, so that characterising a ring reads no spectrum again.
    """
    rmap = plan.ring_map
    if prior is not None and consistent(prior, rmap, tolerance):
        return prior, False
    spectra, grid = (None, None) if cold is None else (cold[1], cold[0])
    for ring in model_rings_from_plan(plan):
        try:
            candidate = build_model(chip, ring=ring, spectra=spectra, grid=grid)
        except (RuntimeError, ValueError):
            continue
        if consistent(candidate, rmap, tolerance):
            return candidate, True
    return model_from_identification(rmap), True
