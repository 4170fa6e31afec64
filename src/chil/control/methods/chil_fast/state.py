"""The state of chil-fast between two iterates: its memory of the last steps, the rings' branches, the fit."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.control.methods.chil_fast.coupling import Coupling

__all__ = ["ChilFastState", "Memory", "Rings", "Fit", "Outlook"]


@dataclass(frozen=True)
class Memory:
    """The last ``MEMORY`` iterates, oldest first: arrays (…, MEMORY, rows, cols), ``n`` (…)."""

    p: np.ndarray  # controls (mA^2)
    d: np.ndarray  # signed detuning (nm) measured there, under the branch then believed
    var: np.ndarray  # variance of that detuning (nm^2); inf: not usable for the next step
    n: np.ndarray  # iterates stored


@dataclass(frozen=True)
class Rings:
    """What the method knows of every ring's dip (…, rows, cols)."""

    depth: np.ndarray  # dip depth
    branch: np.ndarray  # +1: resonance blue of the laser (left branch), -1: red of it (right branch)
    aim: np.ndarray  # branch each ring converges on: +1 left (default), -1 right (after a switch)
    shadowed: np.ndarray | None = None  # rings whose channel another ring's dip shadowed at the last reading


@dataclass(frozen=True)
class Fit:
    """The crosstalk operator and the rings' efficiencies learned from the steps."""

    coupling: Coupling
    gains: np.ndarray  # per-ring efficiency a_i in model detuning (nm/mA^2)
    gain_num: np.ndarray  # discounted sums of the per-ring secants (coupling.gain_sums)
    gain_den: np.ndarray
    normal_g: np.ndarray  # (…, M + 1, M + 1): normal equations of the crosstalk fit, summed over the steps
    normal_h: np.ndarray  # (…, M + 1)
    prior_coef: np.ndarray  # (M,) the coupling the fit is drawn towards: none, or a crosstalk known before the run


@dataclass(frozen=True)
class Outlook:
    """What the method expects of the next iterate (for the driver's health monitor and its own branch check)."""

    planned: np.ndarray | None = None  # decrease of detuning (nm) the last step was planned to cause
    n_average: int | None = None
    expected: np.ndarray | None = None  # weights predicted at the next controls
    jump: np.ndarray | None = None  # per trial: a branch switch in the last step


@dataclass(frozen=True)
class ChilFastState:
    """After k iterates: ``p_mA2`` is what to apply next."""

    p_mA2: np.ndarray
    memory: Memory
    rings: Rings
    fit: Fit
    outlook: Outlook = Outlook()
    branch_known: bool = False
