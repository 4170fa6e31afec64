"""Drift compensation from spectra: the resonances read after programming, the one common shift that matches
the most of them after a temperature change, and the heater update that moves every ring back (branch-aware)."""

from __future__ import annotations

import numpy as np

from chil.chip import Chip
from chil.control.model.lineshape import scan_grid
from chil.control.model.one_ring import OneRingModel
from chil.control.model.spectra import find_dips, nearest_dips


def _grid(chip: Chip, margin_nm: float) -> np.ndarray:
    return scan_grid(chip.channel_wavelengths_nm, blue_nm=margin_nm, red_nm=margin_nm)


def reference_dips(chip: Chip, *, near_nm=None, margin_nm: float = 0.8, max_distance_nm: float = 0.35) -> np.ndarray:
    """Resonance of every ring (…, rows, cols) in nm from one spectrum per row at the present controls.

    Ring (i, j) is the dip nearest ``near_nm[..., i, j]`` (default: laser j) within
    ``max_distance_nm``; NaN where there is none. Costs one spectrum per row.
    """
    grid = _grid(chip, margin_nm)
    near = np.broadcast_to(
        chip.channel_wavelengths_nm if near_nm is None else np.asarray(near_nm, float), chip.control_shape
    )
    out = np.full(chip.control_shape, np.nan)
    for i in range(chip.rows):
        spectra = np.asarray(chip.read_spectrum(i, grid))
        flat = spectra.reshape((-1, len(grid)))
        near_i = near[..., i, :].reshape((-1, chip.cols))
        res_i = np.full(near_i.shape, np.nan)
        for b, s in enumerate(flat):
            res_i[b] = nearest_dips(find_dips(grid, s), near_i[b], window_nm=max_distance_nm)
        out[..., i, :] = res_i.reshape(out[..., i, :].shape)
    return out


def _row_dips(chip: Chip, grid) -> list:
    """Dips of every row spectrum: list over rows of lists over trials of dip arrays (nm)."""
    out = []
    for i in range(chip.rows):
        flat = np.asarray(chip.read_spectrum(i, grid)).reshape((-1, len(grid)))
        out.append([find_dips(grid, s) for s in flat])
    return out


def common_shift_nm(dips, reference_nm, *, max_shift_nm: float, tolerance_nm: float = 0.03) -> float:
    """The one shift s (nm) that puts the most reference resonances onto a measured dip (ties: smallest |s|).

    All rings of a chip see the same temperature, so their resonances move together; matching
    the whole set resolves shifts larger than half the channel spacing, where the nearest
    dip of one ring would be its neighbour's.
    """
    ref = np.asarray(reference_nm, dtype=float).ravel()
    d = np.asarray(dips, dtype=float).ravel()
    ok = np.isfinite(ref)
    if not np.any(ok) or d.size == 0:
        return 0.0
    cand = np.arange(-max_shift_nm, max_shift_nm + 1e-12, 0.002)
    dist = np.min(np.abs(d[None, None, :] - (ref[ok][None, :, None] + cand[:, None, None])), axis=-1)
    score = np.sum(dist < tolerance_nm, axis=1) - 1e-3 * np.mean(np.minimum(dist, tolerance_nm), axis=1) / tolerance_nm
    best = np.flatnonzero(score >= score.max() - 1e-12)
    return float(cand[best[np.argmin(np.abs(cand[best]))]])


def compensate_drift(
    chip: Chip,
    model: OneRingModel,
    reference_nm,
    *,
    rounds: int = 2,
    max_shift_nm: float = 0.6,
    ring_tolerance_nm: float = 0.05,
    allow_mirror: bool = True,
) -> dict:
    """Move every ring back to its reference weight: P -= shift / gamma, ``rounds`` times.

    Each round costs one spectrum per row and one heater update. A second round removes
    most of what the first leaves because of thermal crosstalk (moving every heater also
    changes the heat each ring receives from its neighbours; the model knows nothing of
    crosstalk).

    A ring whose way back needs P < 0 (a warm chip and a ring that had little heat) or more
    than its limit is sent instead to the mirror image of its reference resonance about its
    laser, 2 lambda_laser - lambda_ref: the same detuning on the other branch of the tuning
    curve, so the same weight (``allow_mirror``; Supplementary 7's right-branch switch,
    done in one move instead of by ChiL). Where neither is within the limits the ring is
    clipped and ChiL's feasibility check reports it.

    Returns the last round's controls ``p_mA2``, the shifts (nm) of every round, the goal
    resonances ``goal_nm`` (…, rows, cols) and ``branch_sign`` (…, rows, cols): -1 where the
    goal is blue of the laser (left branch, dW/dP < 0), +1 where it is red; pass it to
    :func:`model_gradient` to warm-start ChiL on the right branch.
    """
    if rounds < 1:
        raise ValueError(f"rounds must be >= 1, got {rounds}")
    goal = np.broadcast_to(np.asarray(reference_nm, dtype=float), chip.control_shape)
    out = []
    for k in range(int(rounds)):
        out.append(
            _compensate_once(
                chip,
                model,
                goal,
                max_shift_nm=max_shift_nm if k == 0 else ring_tolerance_nm * 2,
                ring_tolerance_nm=ring_tolerance_nm,
                allow_mirror=allow_mirror and k == 0,
            )
        )
        goal = out[-1]["goal_nm"]
    laser = np.broadcast_to(chip.channel_wavelengths_nm, chip.control_shape)
    return {
        "p_mA2": out[-1]["p_mA2"],
        "shift_nm": np.stack([o["shift_nm"] for o in out]),
        "common_shift_nm": np.stack([o["common_shift_nm"] for o in out]),
        "goal_nm": goal,
        "branch_sign": np.where(goal > laser, 1.0, -1.0),
        "mirrored": out[0]["mirrored"],
    }


def _measured_shift_nm(chip: Chip, reference_nm, *, max_shift_nm: float, ring_tolerance_nm: float):
    """Shift (nm) of every ring's resonance since ``reference_nm`` and the common shift of each trial.

    One spectrum per row. The common shift of each trial comes from :func:`common_shift_nm`;
    each ring then takes the dip nearest its shifted reference (within ``ring_tolerance_nm``),
    or the common shift where there is none.
    """
    grid = _grid(chip, max_shift_nm + 0.3)
    rows = _row_dips(chip, grid)
    flat_ref = reference_nm.reshape((-1, chip.rows, chip.cols))
    shift = np.zeros(flat_ref.shape)
    common = np.zeros(len(flat_ref))
    for b in range(len(flat_ref)):
        dips_b = [rows[i][b] for i in range(chip.rows)]
        common[b] = common_shift_nm(np.concatenate(dips_b), flat_ref[b], max_shift_nm=max_shift_nm)
        for i, d in enumerate(dips_b):
            shifted = nearest_dips(d, flat_ref[b, i] + common[b], window_nm=ring_tolerance_nm)
            shift[b, i] = np.where(np.isfinite(shifted), shifted - flat_ref[b, i], common[b])
    return shift.reshape(chip.control_shape), common.reshape(chip.batch_shape)


def _compensate_once(
    chip: Chip, model: OneRingModel, reference_nm, *, max_shift_nm: float, ring_tolerance_nm: float, allow_mirror: bool
) -> dict:
    """One round of :func:`compensate_drift`: measure the shifts, move every ring to its goal.

    ``reference_nm`` (…, rows, cols): resonances at the reference state, e.g.
    :func:`reference_dips` after programming, or the lasers for rings aligned by the
    initialisation. Returns the new controls, the shifts (nm), the goals and which rings
    were mirrored.
    """
    shift, common = _measured_shift_nm(
        chip, reference_nm, max_shift_nm=max_shift_nm, ring_tolerance_nm=ring_tolerance_nm
    )
    p_now = chip.controls()
    p_back = p_now - shift / model.gamma_nm_per_mA2
    goal = np.array(reference_nm, dtype=float)
    mirrored = np.zeros(chip.control_shape, dtype=bool)
    if allow_mirror:
        laser = np.broadcast_to(chip.channel_wavelengths_nm, chip.control_shape)
        mirror = 2.0 * laser - reference_nm
        p_mirror = p_back + (mirror - reference_nm) / model.gamma_nm_per_mA2
        p_max = np.broadcast_to(chip.limits.p_max_mA2, chip.control_shape)
        outside = (p_back < 0.0) | (p_back > p_max)
        mirrored = outside & (p_mirror >= 0.0) & (p_mirror <= p_max)
        p_back = np.where(mirrored, p_mirror, p_back)
        goal = np.where(mirrored, mirror, goal)
    p = chip.limits.clip(p_back)
    chip.set_controls(p)
    return {"p_mA2": p, "shift_nm": shift, "common_shift_nm": common, "goal_nm": goal, "mirrored": mirrored}
