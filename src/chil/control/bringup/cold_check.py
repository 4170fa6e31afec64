"""Does this chip need ring identification and a channel plan? Decided from what the preparation measures anyway.

The preparation without a plan assigns the cold dips of every row to its rings in wavelength order and
heats each ring onto its laser (:mod:`chil.control.bringup.initialise`). That is right on most chips of small
fabrication spread and costs no spectra beyond one cold sweep; it goes wrong when the spread reorders rings,
merges dips, puts a resonance red of its laser or out of its heater's reach, or when the bank would need
more heater power than its budget. Two checks tell, at no extra measurement:

1. :func:`check_cold` -- on the cold spectra and the one-ring model, before anything is heated: every ring's
   assigned resonance blue of its laser by a margin and within its heater's reach, the bank on its lasers
   within the total heater budget, the one-ring model consistent with the chip's line width (a model ring
   fitted to its neighbour's dip has a tuning efficiency several times off, which shows as a dip too narrow
   or too wide in P). Merged dips alone are noted, not acted on: on chil's twin (0.05-0.8 nm of spread,
   ``tools/benchmarks/default_bringup.py``) most chips with merged dips initialise correctly, and those that do
   not are caught by the second check.
2. :func:`check_alignment` -- after the initialisation: every ring ended on its laser (after the W = 0 alignment
   its weight is within ``ALIGNED_TOLERANCE`` of the bottom of its own cold dip) and none was flagged as not
   responding or out of reach. A ring aligned to
   the wrong dip (reordered rings, a dip shared by two heaters, a wrong tuning efficiency) ends off its laser
   or does not respond to its heater.

Either check failing sends the chip through the bring-up (identification, plan, initialisation from the
plan); with fixed lasers the plan is evaluated at the present channels and names the rings it cannot reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Chip
from chil.control.bringup.findings import PROBLEM, Finding
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.control.model.spectra import dip_widths_nm, find_dips

__all__ = ["ColdCheck", "check_cold", "check_alignment", "model_width_ratio", "MODEL_WIDTH_RANGE", "ALIGNED_TOLERANCE"]

#: The one-ring model is trusted when its dip, at its own tuning efficiency, is this many times the chip's
#: single-dip line width (a good model reads 0.93-0.99 on chil's twin; one fitted to a neighbour's dip 0.1-0.7).
MODEL_WIDTH_RANGE = (0.8, 1.25)

#: After the W = 0 alignment a ring is on its laser when its weight is at most this far, or twice its floor, above
#: the bottom of its own cold dip (its "floor": 1 - its depth, times the tails of its row). Aligned rings read about
#: their floor (0.002 on chil's twin; the independent model's shallower dips, 0.005-0.045, a little above it where
#: the alignment stopped short); a ring aligned to the wrong dip reads a few hundredths to several tenths above it.
ALIGNED_TOLERANCE = 0.02

#: Flags of the W = 0 alignment that say nothing about the ring's dip: the monitor's "missed its target" measures
#: the weight against W = 0, not against the ring's floor (the weight test does that).
ALIGNMENT_FLAGS_IGNORED = ("missed its target",)

#: Share of the total heater budget the bank on its lasers may use before the preparation plans for it.
BUDGET_SHARE = 0.95


@dataclass(frozen=True)
class ColdCheck:
    """The verdict of :func:`check_cold`: whether the chip needs a bring-up, the findings (the reasons for a
    bring-up are problems: they stay problems where none follows), the problems a bring-up does not cure
    (``unfixable``: rows without light), and what was measured (``lambda0_nm``: the resonances assigned by order,
    (rows, cols); ``linewidth_nm``: the chip's single-dip line width; ``floor``: (rows, cols) the transmission at
    the bottom of each ring's assigned dip)."""

    needs_bringup: bool
    findings: tuple
    unfixable: tuple
    lambda0_nm: np.ndarray
    linewidth_nm: float
    floor: np.ndarray


def model_width_ratio(model: OneRingModel, linewidth_nm: float) -> float:
    """The model's dip width at its own tuning efficiency over the chip's line width (1: consistent; NaN when
    either is unknown)."""
    if not (np.isfinite(linewidth_nm) and linewidth_nm > 0 and model.g_max_per_mA2 > 0):
        return float("nan")
    return float(LineShape.from_model(model).fwhm_nm / linewidth_nm)


def _row_dips(grid, spectrum, lasers):
    """(assigned resonances, dips found, the transmission at the bottom of each assigned dip) of one row, as the
    initialisation assigns them."""
    from chil.control.bringup.initialise import assign_resonances

    dips = find_dips(grid, spectrum)
    if len(dips) == 0:
        return np.full(len(lasers), np.nan), dips, np.empty(0)
    assigned = assign_resonances(dips, lasers, dip_widths_nm(grid, spectrum, dips))
    smooth = np.convolve(spectrum, np.ones(5) / 5, mode="same")
    return assigned, dips, np.clip(np.interp(assigned, grid, smooth), 0.0, 1.0)


def check_cold(chip: Chip, grid, spectra, model: OneRingModel | None) -> ColdCheck:
    """Whether the order assignment of the cold dips can be trusted on ``chip`` (see the module docstring).

    grid (nm), spectra (rows, L): the cold spectra of every row; model: the one-ring model (None: it could not
    be built, which the caller reports; the check then relies on the cold spectra alone and asks for a
    bring-up).
    """
    from chil.control.bringup.identify.decode import single_dip_linewidth_nm

    lasers = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    grid, spectra = np.asarray(grid, dtype=float), np.asarray(spectra, dtype=float)
    rows = [_row_dips(grid, s, lasers) for s in spectra]
    lam0 = np.stack([r[0] for r in rows])
    floor = np.stack([r[2] if len(r[2]) == chip.cols else np.full(chip.cols, np.nan) for r in rows])
    width = float(single_dip_linewidth_nm(grid, spectra))
    findings: list[Finding] = []
    unfixable: list[Finding] = []
    need = model is None
    dark = [i for i, r in enumerate(rows) if len(r[1]) == 0]
    if dark:
        unfixable.append(
            Finding(
                "cold spectra",
                f"no resonance dip in the cold spectrum of row(s) {dark}",
                advice="check that light reaches the chip (fibre coupling, laser, detector)",
                level=PROBLEM,
            )
        )
        need = True
    merged = [(i, len(r[1])) for i, r in enumerate(rows) if 0 < len(r[1]) < chip.cols]
    if merged:
        findings.append(
            Finding(
                "cold spectra",
                "fewer dips than rings in row(s) "
                + ", ".join(f"{i} ({n} for {chip.cols})" for i, n in merged[:8])
                + ": merged resonances, shared out by width (checked after the initialisation)",
            )
        )
    ok_model = True
    if model is not None:
        ratio = model_width_ratio(model, width)
        lo, hi = MODEL_WIDTH_RANGE
        if np.isfinite(ratio) and not lo <= ratio <= hi:
            ok_model = False
            need = True
            findings.append(
                Finding(
                    "model",
                    f"the one-ring model of ring {tuple(model.ring)} is not consistent with the chip: its dip at "
                    f"gamma = {model.gamma_nm_per_mA2:.4f} nm/mA^2 is {ratio:.2f} x the chip's line width of "
                    f"{width * 1e3:.0f} pm (its ring was probably characterised on another ring's dip)",
                    rings=(tuple(model.ring),),
                    advice="the rings are identified and the model made again on a ring the identification confirms",
                    level=PROBLEM,
                )
            )
    if model is not None and ok_model:
        need |= _reach_findings(chip, lam0, model, width, findings)
    return ColdCheck(
        needs_bringup=bool(need),
        findings=tuple(findings),
        unfixable=tuple(unfixable),
        lambda0_nm=lam0,
        linewidth_nm=width,
        floor=floor,
    )


def _reach_findings(chip: Chip, lam0, model: OneRingModel, width_nm: float, findings: list) -> bool:
    """Rings the order assignment puts red of their laser or beyond their heater's reach, and the bank's heater
    power on its lasers against the budget; True when any of it calls for a bring-up."""
    lasers = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    gamma = float(model.gamma_nm_per_mA2)
    fwhm = width_nm if np.isfinite(width_nm) else LineShape.from_model(model).fwhm_nm
    margin = max(0.05, 0.6 * fwhm)
    det = lasers[None, :] - lam0
    reach = gamma * np.asarray(chip.limits.p_max_mA2, dtype=float)
    need = False
    red = [tuple(int(v) for v in ij) for ij in np.argwhere(~(det >= margin))]
    if red:
        findings.append(
            Finding(
                "cold spectra",
                f"resonance assigned by order sits red of its laser or within {margin * 1e3:.0f} pm of it "
                "(heating only red-shifts a ring)",
                rings=tuple(red),
                advice="identify the rings and plan the channels",
                level=PROBLEM,
            )
        )
        need = True
    far = [tuple(int(v) for v in ij) for ij in np.argwhere(det > reach - margin)]
    if far:
        findings.append(
            Finding(
                "cold spectra",
                f"needs up to {float(np.nanmax(det)):.2f} nm of heating to reach its laser; the heater gives "
                f"{float(np.min(reach)):.2f} nm",
                rings=tuple(far),
                advice="identify the rings and plan the channels",
                level=PROBLEM,
            )
        )
        need = True
    p = np.clip(np.nan_to_num(det, nan=0.0), 0.0, None) / gamma
    power = float(np.sum(np.asarray(chip.limits.heater_resistance_ohm, dtype=float) * p) * 1e-3)
    budget = float(chip.limits.total_power_mW)
    if power > BUDGET_SHARE * budget:
        findings.append(
            Finding(
                "cold spectra",
                f"every ring on its laser needs about {power:.0f} mW of heater power; the budget is {budget:.0f} mW",
                advice="plan the channels within the budget",
                level=PROBLEM,
            )
        )
        need = True
    if not need:
        findings.append(
            Finding(
                "cold spectra",
                f"every ring's resonance (assigned by order) sits {float(np.nanmin(det)):.2f}-"
                f"{float(np.nanmax(det)):.2f} nm blue of its laser, within its heater's reach, and the bank on its "
                f"lasers needs about {power:.0f} mW of {budget:.0f} mW: the cold spectra call for no identification",
            )
        )
    return need


def check_alignment(init, floor) -> tuple:
    """Findings (empty when the initialisation is trusted) on an initialisation: rings whose weight after the W = 0
    alignment is more than ``ALIGNED_TOLERANCE`` (or twice the floor) above ``floor`` (each ring's own dip bottom,
    (rows, cols) or one number; NaN: 0.1) -- not on their laser -- and rings the health monitor or the feasibility
    diagnosis flagged
    during it (a heater that moves no dip at the laser, a resonance that cannot reach it: most often a ring aligned
    to another ring's dip; ``ALIGNMENT_FLAGS_IGNORED`` aside)."""
    res = init.chil
    if res is None:
        return ()
    w = np.asarray(res.weights, dtype=float)
    w = w if w.ndim == 2 else w.reshape(-1, *w.shape[-2:])[0]
    bottom = np.nan_to_num(np.broadcast_to(np.asarray(floor, dtype=float), w.shape), nan=0.1)
    limit = bottom + np.maximum(ALIGNED_TOLERANCE, 2.0 * bottom)
    off = [tuple(int(v) for v in ij) for ij in np.argwhere(~(w <= limit))]
    groups: dict = {}
    for k, reason in res.flagged_rings.items():
        kind = reason.split(":")[0].split(";")[0]
        if kind in ALIGNMENT_FLAGS_IGNORED:  # the weight above says whether such a ring is on its laser
            continue
        groups.setdefault(kind, set()).add(tuple(int(v) for v in k[-2:]))
    out = []
    if off:
        out.append(
            Finding(
                "initialisation",
                f"not on its laser after the alignment (weight up to {float(np.max(w[tuple(np.array(off).T)])):.3f}, "
                f"well above its dip's bottom): its resonance was probably assigned "
                "another ring's dip",
                rings=tuple(off),
                advice="identify the rings and plan the channels",
                level=PROBLEM,
            )
        )
    for reason, rings in groups.items():
        out.append(
            Finding(
                "initialisation",
                f"flagged during the alignment: {reason}",
                rings=tuple(sorted(rings)),
                advice="identify the rings (a heater that moves no dip at its laser is most often a ring aligned to "
                "another ring's dip)",
                level=PROBLEM,
            )
        )
    return tuple(out)
