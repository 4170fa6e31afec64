"""What physics allows a fabricated chip: channel wavelengths under which every ring reaches every weight of the
target range with its row's other rings at theirs, within its heater's limits (the yield sweeps' limit column).

Measured with the *true* rings (the twin's fabrication sample: cold resonances, FSRs, couplings and loss,
tuning efficiencies, the full crosstalk matrix, heater limits and budget) -- not with what identification
found, and not under the channel plan's rules: no minimum spacing, no guards, no preferred branch, no band;
any channel wavelengths within the lasers' tuning range, the columns' channels in any arrangement over the
rings' FSR.

1. **Per column** (:func:`column_windows`), the channel positions over one FSR at which every ring of the
   column could reach the lowest and the highest target on its own (its own dip and heater, the crosstalk heat
   of the others bounded by all of them at P_max): a necessary condition. A chip with a column that has none
   cannot be programmed by any channels (``upper`` False).
2. **A beam search** over the columns' positions on the FSR circle, scored by each column's weakest ring's heat
   margin and the tails of the row's other dips at each channel; the best arrangements are unwrapped into
   increasing absolute wavelengths.
3. **The full physics** decides (:func:`certify`): for every configuration of
   :func:`chil.control.bringup.plan.reach.target_corners` (every ring at the lowest or the highest target, its
   row's others at theirs) the controls are solved from the rings' exact through-port formula and the crosstalk
   matrix, within 0 <= P <= P_max and -- with every ring at its most power-hungry target at once -- the total
   heater budget, and the chip's own weights at those controls are compared with the targets. The first
   candidate that passes certifies the chip (``feasible``); a local search around the best candidates follows
   when none does.

``feasible`` is a certificate (a lower bound of what physics allows; the search may miss channels that exist)
and ``upper`` the necessary condition (an upper bound): the fraction of chips between them is what the search
leaves open. Twin only (:func:`true_chip`); another chip model gives its own :class:`TrueChip`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from chil.control.bringup.plan.joint_plan import laser_range_nm
from chil.control.bringup.plan.joint_search import Effort, RingModel, evaluate, search
from chil.control.bringup.plan.reach import AiryRings, MatrixHeater, target_corners

__all__ = ["TrueChip", "LimitResult", "true_chip", "physics_limit", "certify", "EFFORTS"]

#: Largest misfit of the chip's own weights at the solved controls (the solve is exact for the twin).
WEIGHT_TOLERANCE = 1e-3


@dataclass(frozen=True)
class TrueChip:
    """What a perfect measurement of a chip gives: its rings, heaters, limits and lasers (``model``) and its exact
    weights ``weights(p_mA2 (..., rows, cols), channels_nm (cols,)) -> (..., rows, cols)``."""

    model: RingModel
    weights: Callable


def true_chip(chip) -> TrueChip:
    """The :class:`TrueChip` of a :class:`chil.twin.TwinChip` (its fabrication sample, at the reference
    temperature)."""
    b = chip.bank
    x = b.r1 * b.r2 * b.a
    rings = AiryRings(
        lambda0_nm=np.array(b.lambda0_nm, dtype=float),
        fsr_nm=np.array(b.fsr_nm, dtype=float),
        depth=(1 - b.r1**2) * (1 - (b.r2 * b.a) ** 2) / (1 - x) ** 2,
        finesse=4 * x / (1 - x) ** 2,
        present=np.ones(b.lambda0_nm.shape, bool),
    )
    heater = MatrixHeater(
        gamma_nm_per_mA2=b.gamma_nm_per_mA2, matrix=b.crosstalk.matrix, p_max_mA2=chip.limits.p_max_mA2
    )
    return TrueChip(
        model=model_of(chip, rings, heater), weights=lambda p, channels: b.with_channels(channels).weights(p)
    )


def model_of(chip, rings: AiryRings, heater: MatrixHeater) -> RingModel:
    """The :class:`~chil.control.bringup.plan.joint_search.RingModel` of true ``rings`` with a crosstalk-matrix
    ``heater`` on ``chip``'s limits and lasers (any chip model)."""
    p = heater.p_max.ravel()
    bound = heater.g * (heater.matrix @ p - p).reshape(heater.g.shape)  # every other heater at P_max
    return RingModel(
        rings=rings,
        heater=heater,
        heater_ohm=np.asarray(chip.limits.heater_resistance_ohm, dtype=float),
        budget_mW=float(chip.limits.total_power_mW),
        laser_range_nm=laser_range_nm(chip),
        crosstalk_bound_nm=bound,
    )


@dataclass(frozen=True)
class LimitResult:
    """``feasible``: channels exist (certified under the full physics, ``channels_nm``); ``upper``: every column
    has positions where each of its rings alone could reach the target range; ``in_band``: the certified
    channels span less than one FSR (columns in their order); ``margin_nm``: the weakest ring's heat margin
    there; ``candidates``: channel sets evaluated."""

    feasible: bool
    upper: bool
    channels_nm: np.ndarray | None
    in_band: bool
    margin_nm: float
    candidates: int


def certify(truth: TrueChip, channels, target_range) -> bool:
    """Step 3 for one channel set: every ring of every configuration at its target under the full physics (every
    branch assignment of a row tried), within 0 <= P <= P_max and -- every ring at its most power-hungry
    target at once -- the heater budget, and the chip's own weights at the solved controls within
    ``WEIGHT_TOLERANCE`` of the targets."""
    m = truth.model
    lam = np.asarray(channels, dtype=float)[None]
    cfg = target_corners(m.rings.shape[1], *target_range)
    sol = evaluate(m, lam, cfg, exhaustive=True)
    peak = np.sum(m.heater_ohm * np.max(np.clip(sol.p_mA2[0], 0, None), axis=0)) * 1e-3
    inside = np.all((lam >= m.laser_range_nm[0]) & (lam <= m.laser_range_nm[1]))
    if not (np.all(sol.ok) and peak <= m.budget_mW and inside):
        return False
    w = truth.weights(sol.p_mA2[0], lam[0])
    return bool(np.max(np.abs(w - cfg[:, None, :])) <= WEIGHT_TOLERANCE)


def _upper(truth: TrueChip, target_range, step_nm: float) -> bool:
    """The necessary condition: every column has positions where each of its rings alone could reach the target
    range (its own dip and heater, the crosstalk heat at most every other heater at P_max)."""
    from chil.control.bringup.plan.joint_search import column_windows

    windows = column_windows(truth.model, target_range, step_nm=step_nm)
    return all(w[0].size and w[3] == 0 for w in windows)


#: Search efforts: the first for every chip, the second where the first left a candidate with at most
#: ``ESCALATE_FAILURES`` failing (ring, configuration) pairs.
EFFORTS = (
    Effort(beam=300, per_column=60, checked=60, starts=3, rounds=6, exhaustive=True),
    Effort(beam=1500, per_column=150, checked=150, starts=8, rounds=10, exhaustive=True),
)
ESCALATE_FAILURES = 8


def physics_limit(truth: TrueChip, target_range=(0.05, 0.90), *, efforts=EFFORTS) -> LimitResult:
    """Whether channels exist under which every ring reaches the whole target range (see the module docstring);
    a second, larger search (``efforts``) where the first came close."""
    r = truth.model.rings
    fwhm = float(np.median(2 * r.fsr_nm / (np.pi * np.sqrt(r.finesse))))
    period = float(np.median(r.fsr_nm))
    total = 0
    for effort in efforts:
        if not _upper(truth, target_range, fwhm / 10):
            return LimitResult(False, False, None, False, float("nan"), total)
        found = search(truth.model, target_range, effort=effort, step_nm=fwhm / 10)
        if found is None:  # some column has no position at all
            return LimitResult(False, False, None, False, float("nan"), total)
        total += found.evaluated
        if found.failing == 0 and certify(truth, found.channels_nm, target_range):
            lam = found.channels_nm
            return LimitResult(True, True, lam, bool(lam[-1] - lam[0] < period), found.margin_nm, total)
        if int(np.sum(~found.reach.ok)) > ESCALATE_FAILURES:
            break
    return LimitResult(False, True, None, False, float("nan"), total)
