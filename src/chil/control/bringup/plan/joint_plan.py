"""The channel plan's joint check: every ring of a row at its target with the row's other rings at theirs.

The spacing rules of :mod:`.make_plan` (channels at least a few line widths apart, no other resonance order on a
channel) judge each ring with its row's others at the middle of the target range. On a chip of large spread they
can pass channels at which two targets of one row exclude each other: a ring at the top of the range sits its
dip's detuning blue of its own channel, and where the channels are close that is on its neighbour's channel, whose
ring then cannot reach a high weight at all (the neighbour's dip passes it a third of the light). The twin's yield
sweeps lose most of their chips at 0.4-0.6 nm spread this way; channels spread over the FSR circle avoid it.

:func:`joint_check` solves the identified rings (:func:`identified_rings`: their resonances, FSRs, depths and
line width as the identification measured them, each heater's tuning efficiency and crosstalk share) at every
corner of the target range (every ring of a row at the lowest or the highest target,
:func:`chil.control.bringup.plan.reach.target_corners`), on the branch the controller takes (the left one, the
right where the left needs P < 0) and within the heater range. Where the spacing rules' channels fail some
corner, :func:`joint_channels` searches the channels over the FSR circle
(:func:`chil.control.bringup.plan.joint_search.search`, the design's channels moved together among the
candidates) and the plan keeps the channels with fewer failing (ring, configuration) pairs.

Rows of at most ``JOINT_MAX_COLS`` rings by default (``make_plan(joint_max_cols=)``): there the corners are
every configuration there is. Wider rows are tested at a selection of corners that includes "every ring at the
top of the range", which seven tails of a few per cent each put out of reach of any channels; a search that
minimises those failures moves the channels away from what other targets need, and costs minutes a chip on 8 x 8
(the issue notes hold the measurement); wider rows keep the spacing rules' channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.control.bringup.plan.arrange import RingModel
from chil.control.bringup.plan.joint_search import Effort, evaluate, search
from chil.control.bringup.plan.reach import AiryRings, FractionHeater, target_corners
from chil.control.bringup.plan.search import RingPhysics

__all__ = [
    "JOINT_MAX_COLS",
    "PLAN_EFFORT",
    "JointCheck",
    "identified_rings",
    "laser_range_nm",
    "joint_check",
    "joint_channels",
]

#: Widest row the joint check and its search run on (the corners are every configuration up to this).
JOINT_MAX_COLS = 4
#: The plan's search effort (the physics limit's first search, without its branch enumeration).
PLAN_EFFORT = Effort()


@dataclass(frozen=True)
class JointCheck:
    """The identified rings at channels: per ring in how many of ``configurations`` corners it misses its target
    (``misses`` (rows, cols); 0 for rings not identified) and the total of failing (ring, corner) pairs."""

    misses: np.ndarray
    configurations: int

    @property
    def pairs(self) -> int:
        """Failing (ring, configuration) pairs."""
        return int(np.sum(self.misses))

    @property
    def ring_ok(self) -> np.ndarray:
        """(rows, cols) rings that reach their target in every configuration."""
        return self.misses == 0


def identified_rings(chip, phys: RingPhysics) -> RingModel:
    """The search's :class:`~chil.control.bringup.plan.arrange.RingModel` of the rings as the plan knows them:
    Lorentzian dips of the identified resonances, FSRs, depths and line width; each heater's tuning efficiency
    (its reach over P_max, the plan's allowance for an unmeasured efficiency included) and crosstalk share
    (:class:`~chil.control.bringup.plan.reach.FractionHeater`); the chip's heater limits, budget and lasers."""
    p_max = np.broadcast_to(np.asarray(chip.limits.p_max_mA2, dtype=float), phys.lambda0_nm.shape)
    shift = phys.reach_nm / p_max
    rings = AiryRings.lorentzian(
        lambda0_nm=np.where(phys.found, phys.lambda0_nm, np.nan),
        fsr_nm=phys.fsr_nm,
        depth=phys.depth,
        fwhm_nm=phys.fwhm_nm,
    )
    heater = FractionHeater(shift_per_mA2_nm=shift, crosstalk=phys.crosstalk_fraction, p_max_mA2=p_max)
    return RingModel(
        rings=rings,
        heater=heater,
        heater_ohm=np.broadcast_to(np.asarray(phys.heater_ohm, dtype=float), p_max.shape),
        budget_mW=phys.budget_mW,
        laser_range_nm=laser_range_nm(chip),
        crosstalk_bound_nm=shift * phys.crosstalk_fraction * (np.sum(p_max) - p_max),
    )


def laser_range_nm(chip) -> tuple:
    """(lowest, highest) wavelength (nm) any of ``chip``'s lasers tunes to; unbounded for fixed lasers."""
    tuning = chip.laser_tuning
    return (-np.inf, np.inf) if tuning is None else (float(np.min(tuning.min_nm)), float(np.max(tuning.max_nm)))


def joint_check(model: RingModel, channels_nm, target_range) -> JointCheck:
    """Every identified ring at every corner of ``target_range`` with its row's others at theirs, on the
    controller's branch, within 0 <= P <= P_max (see the module docstring)."""
    cfg = target_corners(model.rings.shape[1], *target_range)
    sol = evaluate(model, np.asarray(channels_nm, dtype=float)[None], cfg, natural=True)
    missed = ~sol.ok[0] & model.rings.present  # (C, rows, cols)
    return JointCheck(misses=np.sum(missed, axis=0), configurations=len(cfg))


def joint_channels(
    model: RingModel, target_range, *, start_nm, step_nm: float, effort: Effort = PLAN_EFFORT
) -> np.ndarray | None:
    """Channels (cols,) at which the fewest (ring, corner) pairs of the identified rings fail, searched over the
    FSR circle with ``start_nm`` (the spacing rules' channels) moved as a whole among the candidates; None when
    some column has no position at all."""
    found = search(model, target_range, effort=effort, step_nm=step_nm, natural=True, nominal_nm=start_nm)
    return None if found is None else np.asarray(found.channels_nm, dtype=float)
