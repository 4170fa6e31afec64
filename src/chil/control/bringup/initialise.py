"""Chip initialisation from a cold chip (Supplementary 5).

1. Read every row's through-port spectrum at zero current; the dips give the
   zero-current resonances lambda_0 (assigned to columns in wavelength order).
2. Initial controls P = (lambda_laser - lambda_0) / gamma from the one-ring model.
3. Up to ``spectral_rounds`` corrections (until every resonance is within
   ``spectral_tolerance_nm`` of its laser): re-read the spectra with the controls applied and
   move each ring's resonance onto its laser, P += (lambda_laser - lambda_dip) / gamma.
   This compensates the crosstalk that would otherwise put the first guess on the
   wrong side of resonance in larger banks (0 rounds = the paper's procedure).
4. ChiL with target W = 0 aligns every ring to its laser.

The result is the set of initialisation currents; it is done once per chip.

``initialise_tracked`` is a crosstalk-robust variant for large dies: damped spectral
corrections that follow each ring's own dip.

With a channel plan (``initialise(..., plan=plan)``, :mod:`chil.control.bringup.plan.make_plan`) the cold
resonances are not assigned to rings by their order or by the nearest laser: every ring starts
from the resonance order the plan chose for it (identified by moving its heater), the first
controls account for the measured crosstalk, and each ring's own dip is followed from its
predicted position (:func:`initialise_planned`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.chip import Chip, Counters
from chil.control.bringup.dip_corrector import DipCorrector, row_spectra, track_dips, with_crosstalk
from chil.control.driver import drive
from chil.control.method import Problem
from chil.control.methods.chil import Chil
from chil.control.model.lineshape import scan_grid
from chil.control.model.one_ring import OneRingModel
from chil.control.model.spectra import dip_widths_nm, find_dips
from chil.control.result import ProgramResult
from chil.control.stop import StopRule
from chil.control.weights import read_weights

__all__ = [
    "initialise",
    "initialise_tracked",
    "InitResult",
    "zero_current_resonances",
    "ALIGNED_WEIGHT",
    "with_crosstalk",
]

#: With ``check_by_reading``, spectral corrections stop once every ring reads below this weight: each
#: ring is then within about 1.5 line widths of its laser (a Lorentzian dip of depth A passes w at
#: (FWHM / 2) sqrt(A / (1 - w) - 1) from resonance), and the readings-only W = 0 alignment (the
#: paper's rule) takes it from there. A common-mode heating of the whole bank (large dies) leaves
#: every ring above it, and the spectral rounds run as before.
ALIGNED_WEIGHT = 0.9


@dataclass(frozen=True)
class InitResult:
    """p_mA2: initialisation controls (rows, cols); chil: the W = 0 alignment run (None for a loaded preparation)."""

    p_mA2: np.ndarray
    lambda0_nm: np.ndarray
    chil: ProgramResult | None
    wavelength_nm: np.ndarray
    spectra_cold: np.ndarray
    spectra_aligned: np.ndarray
    counters: Counters

    @property
    def bits(self) -> float:
        """Measured precision of the W = 0 alignment (NaN for a loaded preparation)."""
        return float("nan") if self.chil is None else self.chil.bits

    @property
    def flagged_rings(self) -> dict:
        """Rings the health monitor flagged during the alignment (empty for a loaded preparation)."""
        return {} if self.chil is None else self.chil.flagged_rings


def _grid(chip: Chip) -> np.ndarray:
    """The initialisation's scan window around the chip's channels (:func:`lineshape.scan_grid`)."""
    return scan_grid(chip.channel_wavelengths_nm)


def assign_resonances(dips: np.ndarray, lasers: np.ndarray, widths_nm: np.ndarray | None = None) -> np.ndarray:
    """One resonance per column from the dips of one row, in wavelength order.

    Aliased rings (zero-current resonances closer than a linewidth) show as one dip that is
    wider than the others: the widest dip is shared by two neighbouring rings until there
    are as many resonances as columns. If a neighbouring FSR order adds dips, the run of n
    consecutive dips whose detunings from the lasers are most alike is taken (all rings of a
    row are designed with a similar detuning).
    """
    n = len(lasers)
    if len(dips) == 0:
        raise RuntimeError("no resonance found in a row spectrum; is light reaching the chip?")
    order = np.argsort(dips)
    dips = np.asarray(dips, float)[order]
    widths = np.ones(len(dips)) if widths_nm is None else np.asarray(widths_nm, float)[order]
    while len(dips) < n:  # share the widest dip between two rings
        k = int(np.argmax(widths))
        dips = np.insert(dips, k, dips[k])
        widths = np.insert(widths, k, widths[k] / 2)
        widths[k + 1] = widths[k]
    runs = [dips[k : k + n] for k in range(len(dips) - n + 1)]
    spread = [np.ptp(lasers - r) for r in runs]
    return runs[int(np.argmin(spread))]


def _row_resonances(grid, spectrum, lasers) -> np.ndarray:
    dips = find_dips(grid, spectrum)
    return assign_resonances(dips, lasers, dip_widths_nm(grid, spectrum, dips))


def zero_current_resonances(chip: Chip, grid=None) -> tuple[np.ndarray, np.ndarray]:
    """Zero-current resonances (rows, cols) in nm from one spectrum per row, and the spectra."""
    grid = _grid(chip) if grid is None else grid
    chip.set_controls(np.zeros(chip.control_shape))
    spectra = row_spectra(chip, grid)
    lasers = chip.channel_wavelengths_nm
    lam0 = np.stack([_row_resonances(grid, s, lasers) for s in spectra])
    return lam0, spectra


def _spectral_correction(chip: Chip, p, gamma, grid) -> tuple[np.ndarray, float]:
    """Move every resonance onto its laser; returns new controls and the largest offset (nm)."""
    lasers = chip.channel_wavelengths_nm
    spectra = row_spectra(chip, grid)
    res = np.stack([_row_resonances(grid, s, lasers) for s in spectra])
    offset = lasers - res
    return p + offset / gamma, float(np.max(np.abs(offset)))


def initialise(
    chip: Chip,
    model: OneRingModel,
    *,
    spectral_rounds: int = 4,
    spectral_tolerance_nm: float = 0.02,
    max_iterations: int = 20,
    eta: float = 0.5,
    plan=None,
    cold=None,
    record_aligned: bool = True,
    check_by_reading: bool = False,
    drift_check: bool = True,
) -> InitResult:
    """Find initialisation controls that put every ring on its laser (W = 0).

    ``plan``: a :class:`chil.control.bringup.plan.make_plan.ChannelPlan` already applied to the chip
    (``apply_plan``); every ring then starts from its identified resonance (:func:`initialise_planned`).
    ``cold``: (grid, spectra) of one spectrum per row already taken at zero current (e.g. the ones the
    one-ring model was made from), not measured again. ``spectral_rounds``: spectral corrections before
    the W = 0 alignment (0: align from the cold estimate P = (laser - lambda0) / gamma by readings only).
    ``record_aligned=False`` skips the spectra of the aligned bank, which only document the result
    (``spectra_aligned`` is then empty). ``check_by_reading``: before each spectral round after the
    first, one reading of every ring; when every weight is below ``ALIGNED_WEIGHT`` the readings-only
    W = 0 alignment takes over and no more spectra are taken. (Skipping the first round too, from
    the cold estimate alone, was enough on chil's twin but left the independent chip model of the
    tests a step slower to 9 bits: the first correction stays.) ``drift_check`` (with a plan): one cold sweep
    measures the common drift since identification (False: none, the identification was just taken).
    """
    if plan is not None:
        return initialise_planned(
            chip,
            model,
            plan,
            rounds=spectral_rounds,
            tolerance_nm=spectral_tolerance_nm,
            max_iterations=max_iterations,
            eta=eta,
            drift_check=drift_check,
            record_aligned=record_aligned,
        )
    start = chip.counters.snapshot()
    if cold is None:
        grid = _grid(chip)
        lam0, cold = zero_current_resonances(chip, grid)
    else:
        grid, cold, *assigned = (np.asarray(a, dtype=float) for a in cold)
        known = assigned and assigned[0].shape == (chip.rows, chip.cols) and np.all(np.isfinite(assigned[0]))
        lam0 = assigned[0] if known else np.stack([_row_resonances(grid, s, chip.channel_wavelengths_nm) for s in cold])
    gamma = model.gamma_nm_per_mA2
    p = np.broadcast_to(chip.limits.clip((chip.channel_wavelengths_nm - lam0) / gamma), chip.control_shape).copy()
    for k in range(int(spectral_rounds)):
        chip.set_controls(p)
        if check_by_reading and k > 0 and np.all(read_weights(chip) < ALIGNED_WEIGHT):
            break
        p, worst_nm = _spectral_correction(chip, p, gamma, grid)
        p = chip.limits.clip(p)
        if worst_nm < spectral_tolerance_nm:
            break
    return align_to_lasers(
        chip,
        model,
        p,
        lam0=lam0,
        grid=grid,
        cold=cold,
        start=start,
        max_iterations=max_iterations,
        eta=eta,
        patience=6,
        record_aligned=record_aligned,
    )


def align_to_lasers(
    chip: Chip,
    model: OneRingModel,
    p0_mA2,
    *,
    lam0,
    grid,
    cold,
    start,
    max_iterations: int,
    eta: float,
    patience: int,
    record_aligned: bool = True,
    hold=None,
) -> InitResult:
    """Last step of every initialisation: the paper's ChiL with target W = 0 from ``p0_mA2``, then the
    aligned spectra (Supplementary 5: the paper's rule, whatever method programs the chip later). ``hold``:
    (rows, cols) rings kept at their ``p0_mA2`` (a plan's rings parked for the heater budget)."""
    problem = Problem(target=np.zeros(chip.control_shape), model=model, limits=chip.limits)
    align = drive(
        chip,
        Chil(eta=eta),
        problem,
        p0_mA2=p0_mA2,
        stop_rule=StopRule(max_iterations=max_iterations, patience=patience),
        hold=hold,
    )
    if not np.array_equal(chip.controls(), align.p_mA2):
        chip.set_controls(align.p_mA2)
    aligned = row_spectra(chip, grid) if record_aligned else np.empty((0, grid.size))
    return InitResult(
        p_mA2=align.p_mA2,
        lambda0_nm=lam0,
        chil=align,
        wavelength_nm=grid,
        spectra_cold=cold,
        spectra_aligned=aligned,
        counters=chip.counters.since(start),
    )


def initialise_tracked(
    chip: Chip,
    model: OneRingModel,
    *,
    rounds: int = 4,
    damping: float = 0.7,
    window_nm: float = 0.3,
    max_iterations: int = 15,
    eta: float = 0.5,
    cold=None,
) -> InitResult:
    """Initialisation for banks where crosstalk heating is large (big dies), through the chip interface.

    Like the paper's procedure (cold spectra, P = (laser - lambda0) / gamma, ChiL to W = 0) but
    the spectral corrections are damped (``damping`` of the remaining detuning per round), the
    shift per unit P is learned from the tracked dips (the median over rings of observed shift /
    (gamma dP): self-heating plus the common-mode heating of all other heaters, which exceeds
    gamma by the crosstalk floor on large dies), and each ring's own dip is followed from its
    predicted position instead of taking the dip nearest its laser. ``cold``: (grid, spectra) of every row at
    zero current already taken, not measured again, and optionally the resonances assigned from them by order
    (:func:`chil.control.bringup.cold_check.check_cold`'s, the same numbers; found again where one is missing).
    """
    start = chip.counters.snapshot()
    if cold is None:
        grid = _grid(chip)
        lam0, cold = zero_current_resonances(chip, grid)
    else:
        grid, cold, *assigned = (np.asarray(a, dtype=float) for a in cold)
        known = assigned and assigned[0].shape == (chip.rows, chip.cols) and np.all(np.isfinite(assigned[0]))
        lam0 = assigned[0] if known else np.stack([_row_resonances(grid, s, chip.channel_wavelengths_nm) for s in cold])
    gamma = model.gamma_nm_per_mA2
    p = chip.limits.clip(damping * (chip.channel_wavelengths_nm - lam0) / gamma)
    corrector = DipCorrector(
        grid=grid, slope_nm_per_mA2=gamma, window_nm=window_nm, damping=damping, gain_range=(0.5, 5.0)
    )
    p = corrector.run(chip, p, lam0, rounds=rounds)
    return align_to_lasers(
        chip, model, p, lam0=lam0, grid=grid, cold=cold, start=start, max_iterations=max_iterations, eta=eta, patience=4
    )


def initialise_planned(
    chip: Chip,
    model: OneRingModel,
    plan,
    *,
    rounds: int = 4,
    tolerance_nm: float = 0.02,
    damping: float = 0.85,
    window_nm: float | None = None,
    max_iterations: int = 20,
    eta: float = 0.5,
    drift_check: bool = True,
    record_aligned: bool = True,
) -> InitResult:
    """Initialisation from a channel plan: every ring from its own identified resonance, never by assignment.

    1. One cold sweep: the dip nearest each ring's planned cold resonance (the order the plan uses)
       gives the common drift since identification (a temperature change moves every ring alike);
       skipped with ``drift_check=False`` (the identification was just taken).
    2. First controls from each ring's measured shift per mA^2 and crosstalk (:func:`with_crosstalk`).
    3. Up to ``rounds`` damped corrections, each ring's dip followed from its predicted position
       (within ``window_nm``, default two line widths); the shift per unit P is re-learned from the
       followed dips.
    4. ChiL with target W = 0, as every initialisation. Rings the plan found unreachable are left at
       their limit; rings it could not identify stay at P = 0, rings it parked for the heater budget at their
       parking controls.
    """
    if plan.shape != (chip.rows, chip.cols):
        raise ValueError(
            f"the plan is for a {plan.shape[0]} x {plan.shape[1]} bank; this chip is {chip.rows} x {chip.cols}"
        )
    lasers = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    if not np.allclose(lasers, plan.wavelengths_nm, atol=1e-3):
        raise ValueError(
            f"the chip's channels {np.round(lasers, 4).tolist()} nm are not the plan's "
            f"{np.round(plan.wavelengths_nm, 4).tolist()} nm; apply it first "
            "(chil.control.bringup.plan.make_plan.apply_plan(chip, plan))"
        )
    start = chip.counters.snapshot()
    rmap = plan.ring_map
    slope = rmap.ring_shift_nm_per_mA2() if np.isfinite(rmap.shift_per_mA2_nm) else model.gamma_nm_per_mA2
    # a first step may miss by the uncertainty of the ring's tuning efficiency: follow within that too
    window = (
        np.maximum(2.0 * rmap.fwhm_nm, rmap.fwhm_nm + 0.08 * np.nan_to_num(np.abs(plan.heat_nm)))
        if window_nm is None
        else float(window_nm)
    )
    planned = np.asarray(plan.cold_nm, dtype=float)
    parked = plan.parked()
    held = np.where(parked, np.nan_to_num(plan.parked_mA2 if plan.parked_mA2 is not None else 0.0), 0.0)
    known = np.isfinite(planned) & ~parked
    lo = min(float(np.min(planned[known])) - 0.3 if np.any(known) else lasers[0], lasers[0] - 1.5)
    grid = np.arange(lo, lasers[-1] + 0.8, 0.002)
    drift, cold = 0.0, np.empty((0, grid.size))
    if drift_check:
        chip.set_controls(np.zeros(chip.control_shape))
        cold = row_spectra(chip, grid)
        seen = track_dips(grid, cold, np.nan_to_num(planned, nan=-1.0), window)
        drift = float(np.nanmedian(seen - planned)) if np.any(np.isfinite(seen) & known) else 0.0
    lam0 = planned + drift
    p_max = np.asarray(chip.limits.p_max_mA2, dtype=float)
    k = rmap.ring_crosstalk()
    p = np.where(known, np.clip(with_crosstalk(np.nan_to_num((lasers - lam0) / slope), k), 0.0, p_max), held)
    corrector = DipCorrector(
        grid=grid,
        slope_nm_per_mA2=slope,
        window_nm=window,
        damping=damping,
        gain_range=(0.5, 2.0),
        crosstalk=k,
        known=known,
        held_mA2=held,
        tolerance_nm=tolerance_nm,
    )
    p = corrector.run(chip, chip.limits.clip(p), lam0, rounds=rounds)
    return align_to_lasers(
        chip,
        model,
        p,
        lam0=lam0,
        grid=grid,
        cold=cold,
        start=start,
        max_iterations=max_iterations,
        eta=eta,
        patience=6,
        hold=parked,
        record_aligned=record_aligned,
    )
