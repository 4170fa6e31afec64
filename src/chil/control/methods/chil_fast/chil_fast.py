"""chil-fast: ChiL with line-shape steps and a crosstalk Jacobian learned from the readings.

``ChilFast`` keeps ChiL's principle (one shared one-ring model, every ring updated at once
from the measured weights, nothing measured but the iterates) and uses more of what each
iterate tells:

* **the one-ring model's inverse, row by row** (:class:`chil.control.methods.chil_fast.rowshape.RowShape`): the
  model's Lorentzian maps every reading to its ring's detuning from resonance, which is linear
  in P, after the tails of the row's other rings are divided out; a ring that starts at the
  bottom of its dip (the initialisation's W = 0 alignment) shows its own dip depth there;
* **crosstalk learned from the steps** (:mod:`chil.control.methods.chil_fast.coupling`): each step moved every
  ring's detuning by its own heater and its neighbours'; the controller fits a
  translation-invariant crosstalk operator K (near-neighbour table plus far shells; two
  coefficients on small banks) and the rings' efficiencies a_i to those moves by weighted least
  squares over all rings (every step so far, a physical prior when they say little), and
  solves a (I + K) dP = d - d_target for the next step: a Newton step on the coupled bank (a
  structured Broyden update: the secant equations of every ring, one Jacobian shape for the
  die), heater limits as an active set; a crosstalk known before (``StartHint.coupling``) is the
  first step's and the fit's prior;
* **branch plan**: a step aims each ring at a branch of its resonance; of the four sign
  combinations of a ring's last two readings the one that matches the step's plan is taken
  when it is clearly better (a ring that started red of its laser is recognised after one
  step); a ring whose step would need P < 0 switches to the right branch in that step, and one
  held at P = 0 below its target does at the next (Supplementary 7);
* **first step**: a ring at its dip bottom has an unknown branch; only where the target's
  detuning is too small to land on the left branch whatever the branch was is the first step
  aimed further blue;
* **averaged readings**: ``floor_average`` readings per measurement once the precision passes
  ``average_from_bits`` (default 8 bit: below it one reading's noise is far under the error, so
  averaging would only cost lab time; docs/cli.md's stop-rule table measures the choice).

A NaN weight (unusable reading) carries no information: that ring keeps its P and is left out
of the fit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from chil.control.method import (
    Ask,
    Hyperparameters,
    Problem,
    StartHint,
    check_count,
    check_fraction,
    start_branches,
)
from chil.control.methods.chil_fast.branches import resolve_branches
from chil.control.methods.chil_fast.coupling import (
    Coupling,
    gain_sums,
    is_coarse,
    n_features,
    normal_equations,
    ring_gains,
    robust_pair,
    solve_coupled,
    solve_normal_equations,
)
from chil.control.methods.chil_fast.rowshape import RowShape
from chil.control.methods.chil_fast.state import ChilFastState, Fit, Memory, Outlook, Rings
from chil.control.model.lineshape import LineShape
from chil.metrics import bits_from_rmse

__all__ = ["ChilFast", "MEMORY", "BOTTOM_WEIGHT", "SHADOW_TAIL"]

#: Iterates kept (their controls, detunings and reading variances): the last step is what each tell adds.
MEMORY = 2
#: Assumed reading error of a weight w: READING_ERROR[0] * w + READING_ERROR[1] (a power meter's relative noise
#: and floor, order of magnitude); it weighs the rings in the crosstalk fit.
READING_ERROR = (0.002, 2e-5)
#: Error of the line-shape model's detuning: MODEL_ERROR[0] of the detuning plus MODEL_ERROR[1] line widths.
MODEL_ERROR = (0.02, 0.003)
#: A first reading below this (of a cold start, no branch hint) is taken as the ring's dip bottom.
BOTTOM_WEIGHT = 0.1
#: The row's other dips pass at most this much of a channel's light when one of them sits on it (a tail
#: of a healthy neighbour one channel spacing away passes > 0.9).
SHADOW_TAIL = 0.5


@dataclass(frozen=True, kw_only=True)
class ChilFast(Hyperparameters):
    """ChiL with a learned crosstalk Jacobian (a programming method, see the module docstring).

    eta : fraction of the Newton step taken.
    floor_average, average_from_bits : readings averaged per measurement once the precision passes
        this (bit; 0: from the first step on).
    first_margin_nm : how far on the left branch a first step must land whatever the start branch.
    flip_min_nm : predicted and observed detuning change (nm) needed before a reading that moved
        against the prediction flips a ring's branch.
    coupling : "learned" (fit K from the steps) or "none" (rings independent, per-ring slopes).
    gain_prior_linewidths : a ring that moved less than this many line widths (in P) keeps the
        common efficiency rather than its own secant.
    gain_forget : weight of a step in a ring's efficiency, relative to the step after it.
    switch_margin_linewidths : a ring whose step would need P this many line widths (in P) below 0
        switches to the right branch in that step.

    The row's other rings' tails are divided out where ``problem.channels_nm`` is known.
    """

    name: ClassVar[str] = "chil-fast"
    one_shot: ClassVar[bool] = False

    eta: float = 1.0
    floor_average: int = 16
    average_from_bits: float = 8.0
    first_margin_nm: float = 0.01
    flip_min_nm: float = 0.005
    coupling: str = "learned"
    gain_prior_linewidths: float = 0.15
    gain_forget: float = 0.5
    switch_margin_linewidths: float = 0.1

    def __post_init__(self):
        check_fraction("eta", self.eta)
        check_count("floor_average", self.floor_average)
        if self.coupling not in ("learned", "none"):
            raise ValueError(f"coupling must be 'learned' or 'none', got {self.coupling!r}")
        if not self.gain_prior_linewidths > 0:
            raise ValueError(f"gain_prior_linewidths must be > 0, got {self.gain_prior_linewidths}")
        if not 0 <= self.gain_forget <= 1:
            raise ValueError(f"gain_forget must be in [0, 1], got {self.gain_forget}")

    # ------------------------------------------------------------------ the problem's constants
    @staticmethod
    def _line(problem: Problem) -> LineShape:
        return LineShape.from_model(problem.model)

    @staticmethod
    def _channels(problem: Problem):
        channels = problem.channels_nm
        if channels is not None and np.shape(channels) != problem.target.shape[-1:]:
            raise ValueError(
                f"channels_nm has shape {np.shape(channels)}; give one wavelength (nm) per column "
                f"({problem.target.shape[-1]})"
            )
        return None if channels is None else np.asarray(channels, dtype=float)

    def _row_shape(self, problem: Problem, depth) -> RowShape:
        return RowShape.of(self._line(problem), depth, self._channels(problem))

    @staticmethod
    def _prior(problem: Problem, trials: tuple, gain: float, prior: Coupling | None) -> Coupling:
        none = Coupling.none(trials, problem.target.shape[-2:], gain)
        if prior is None:
            return none
        return dataclasses.replace(none, coef=np.broadcast_to(prior.coef, none.coef.shape).copy())

    # ------------------------------------------------------------------ protocol
    def init(self, problem: Problem, p0_mA2, *, hint: StartHint | None = None) -> ChilFastState:
        """Start at ``p0_mA2`` on the left branch (or the hint's), with no coupling (or the hint's)."""
        self._channels(problem)
        p0 = problem.start(p0_mA2)
        trials = p0.shape[:-2]
        branch, known = start_branches(hint, p0.shape)
        prior = None if hint is None else hint.coupling
        rows, cols = p0.shape[-2:]
        if prior is not None and prior.coef.shape[-1] != Coupling.none((), (rows, cols), 1.0).coef.size:
            raise ValueError(
                f"the hint's coupling has {prior.coef.shape[-1]} coefficients; a {rows} x {cols} bank "
                "needs the operator of chil.control.methods.chil_fast.coupling for its shape"
            )
        g = problem.model.gamma_nm_per_mA2
        hist = np.zeros(trials + (MEMORY,) + p0.shape[-2:])
        m1 = n_features(rows, cols, coarse=is_coarse(rows, cols)) + 1
        return ChilFastState(
            p_mA2=p0,
            memory=Memory(p=hist, d=hist.copy(), var=np.full(hist.shape, np.inf), n=np.zeros(trials, int)),
            rings=Rings(depth=np.full(p0.shape, self._line(problem).depth), branch=branch, aim=branch.copy()),
            fit=Fit(
                coupling=self._prior(problem, trials, g, prior),
                gains=np.full(p0.shape, g),
                gain_num=np.zeros(p0.shape),
                gain_den=np.zeros(p0.shape),
                normal_g=np.zeros(trials + (m1, m1)),
                normal_h=np.zeros(trials + (m1,)),
                prior_coef=self._prior(problem, (), 1.0, prior).coef,
            ),
            branch_known=known,
        )

    def ask(self, problem: Problem, s: ChilFastState) -> Ask:
        """The next controls, their averaging, the predicted weights and the rings held as shadowed."""
        o = s.outlook
        return Ask(p_mA2=s.p_mA2, n_average=o.n_average, expected=o.expected, jump=o.jump, held=s.rings.shadowed)

    def tell(self, problem: Problem, s: ChilFastState, p_mA2, w) -> ChilFastState:
        """Detunings of the reading, branches, the crosstalk fit, and the Newton step on the coupled bank."""
        p, w = np.asarray(p_mA2, dtype=float), np.asarray(w, dtype=float)
        line, target = self._line(problem), problem.target
        usable = np.isfinite(w)
        first = (s.memory.n == 0)[..., None, None]
        s, bottom = self._start(problem, s, w, usable, first)
        shape = self._row_shape(problem, s.rings.depth)
        d_abs, tails = shape.detuning_nm(np.where(usable, w, 0.5), s.rings.branch, with_tails=True)
        # another ring's dip on this ring's channel (a dead or stray ring): the reading is mostly that dip,
        # and this ring's own detuning cannot be told from it; the ring is held
        shadowed = tails < SHADOW_TAIL  # once seen, for the rest of the run: the inferences of two rings that
        if s.rings.shadowed is not None:  # shadow each other feed each other, and a held ring must stay held
            shadowed = shadowed | s.rings.shadowed
        usable = usable & ~shadowed
        d = s.rings.branch * d_abs
        d = np.where(bottom, 0.0, np.where(usable | first, d, s.memory.d[..., -1, :, :]))
        var = np.where(bottom, (0.02 * line.fwhm_nm) ** 2, self._variance(line, shape, w, d))
        s, d = resolve_branches(s, p, d, usable, var, flip_min_nm=self.flip_min_nm)
        s = self._remember(s, p, d, np.where(usable, var, np.inf))
        s, coupling, gains = self._learn(problem, s)
        d_target = s.rings.aim * shape.target_detuning_nm(target, d, tails=tails, aim=s.rings.aim)
        aim, d_target = self._right_branch_switch(p, d, d_target, s.rings.aim)
        if not s.branch_known:
            d_target = self._first_margin(line, d, d_target, first & (aim == s.rings.aim))
        # a ring the driver did not set where this method asked (its health monitor holds it) is held in the step
        overridden = (s.memory.n > 0)[..., None, None] & (np.abs(p - s.p_mA2) > 1e-9 * np.maximum(1.0, np.abs(p)))
        dp, aim, d_target = self._step(problem, p, d, d_target, aim, coupling, gains, usable & ~overridden)
        planned = gains * (dp + coupling.apply(dp))
        d_plan = d - planned
        branch = np.where(d_plan > 0, 1.0, -1.0)
        with np.errstate(invalid="ignore"):
            err = np.where(usable, w - target, np.nan)
            bits = bits_from_rmse(np.sqrt(np.nanmean(err**2, axis=(-2, -1))))
        n_avg = self.floor_average if np.any(bits >= self.average_from_bits) else s.outlook.n_average
        switched = aim != s.rings.aim
        hist_var = s.memory.var.copy()
        hist_var[..., -1, :, :] = np.where(switched, np.inf, hist_var[..., -1, :, :])  # a switch is not a linear step
        return dataclasses.replace(
            s,
            p_mA2=p + dp,
            memory=dataclasses.replace(s.memory, var=hist_var),
            rings=dataclasses.replace(s.rings, branch=branch, aim=aim, shadowed=shadowed if np.any(shadowed) else None),
            fit=dataclasses.replace(s.fit, coupling=coupling, gains=gains),
            outlook=Outlook(
                planned=planned, n_average=n_avg, expected=shape.weight(d_plan), jump=np.any(switched, axis=(-2, -1))
            ),
        )

    # ------------------------------------------------------------------ readings
    def _start(self, problem: Problem, s: ChilFastState, w, usable, first):
        """At the first reading of a cold start, rings below BOTTOM_WEIGHT sit at their dip bottom: depth 1 - w.

        Not a ring held at (or within ``switch_margin_linewidths`` of) P = 0: the initialisation could not
        bring it down to its laser, so it is likely past it rather than on it.
        """
        if s.branch_known or not np.any(first):
            return s, np.zeros(w.shape, bool)
        tails = self._row_shape(problem, s.rings.depth).tails(np.zeros(w.shape))
        margin = self.switch_margin_linewidths * self._line(problem).fwhm_mA2
        bottom = first & usable & (w < BOTTOM_WEIGHT) & (s.p_mA2 > margin)
        depth = np.where(bottom, np.clip(1.0 - w / tails, 0.5, 1.0), s.rings.depth)
        return dataclasses.replace(s, rings=dataclasses.replace(s.rings, depth=depth)), bottom

    @staticmethod
    def _variance(line: LineShape, shape: RowShape, w, d) -> np.ndarray:
        """Variance (nm^2) of a detuning read at weight ``w``: an assumed reading error of ``READING_ERROR``
        through the dip's slope, plus the line-shape model's own error, ``MODEL_ERROR`` of the detuning."""
        slope = np.maximum(shape.slope_per_nm(d), 1e-3 / line.fwhm_nm)
        sigma_w = READING_ERROR[0] * np.abs(np.nan_to_num(w)) + READING_ERROR[1]
        return (sigma_w / slope) ** 2 + (MODEL_ERROR[0] * np.abs(d)) ** 2 + (MODEL_ERROR[1] * line.fwhm_nm) ** 2

    # ------------------------------------------------------------------ learning
    @staticmethod
    def _remember(s: ChilFastState, p, d, var) -> ChilFastState:
        def push(h, x):
            return np.concatenate([h[..., 1:, :, :], x[..., None, :, :]], axis=-3)

        m = s.memory
        return dataclasses.replace(
            s, memory=Memory(p=push(m.p, p), d=push(m.d, d), var=push(m.var, var), n=np.minimum(m.n + 1, MEMORY))
        )

    def _newest_pair(self, problem: Problem, s: ChilFastState) -> tuple:
        """(dP, dd, weight) of the last two iterates: dd the decrease of detuning (nm), weight 1 / its variance."""
        m = s.memory
        var = m.var[..., -2, :, :] + m.var[..., -1, :, :]
        ok = (m.n >= 2)[..., None, None] & np.isfinite(var)
        dp = np.where(ok, m.p[..., -1, :, :] - m.p[..., -2, :, :], 0.0)
        dd = np.where(ok, m.d[..., -2, :, :] - m.d[..., -1, :, :], 0.0)
        # a ring that barely moved under a clear step of its own heater (open or stuck heater, frozen or
        # saturated reading) would teach the fit a wrong crosstalk, and whether its heat reached the
        # others is unknown: the trial's whole step is left out of the fit
        own = problem.model.gamma_nm_per_mA2 * dp
        inert = (np.abs(own) > 3.0 * self.flip_min_nm) & (dd * np.sign(own) < 0.25 * np.abs(own))
        clean = ~np.any(inert, axis=(-2, -1), keepdims=True)
        weight = np.where(ok & clean, 1.0 / np.where(ok, var, 1.0), 0.0)
        return dp, dd, weight

    def _learn(self, problem: Problem, s: ChilFastState) -> tuple[ChilFastState, Coupling, np.ndarray]:
        """Add the newest step to the fit: the coupling from every step so far, the per-ring efficiencies from
        every step too, older ones discounted by ``gain_forget`` per step."""
        f = s.fit
        if not np.any(s.memory.n >= 2):
            return s, f.coupling, f.gains
        pair = robust_pair(self._newest_pair(problem, s), f.coupling, f.gains)
        coupling = f.coupling
        if self.coupling == "learned":
            ng, nh = normal_equations(*pair, coarse=coupling.coarse)
            f = dataclasses.replace(f, normal_g=f.normal_g + ng, normal_h=f.normal_h + nh)
            coupling = solve_normal_equations(
                f.normal_g,
                f.normal_h,
                prior_gain=problem.model.gamma_nm_per_mA2,
                coarse=coupling.coarse,
                prior_coef=f.prior_coef,
            )
        num, den = gain_sums(pair[0], pair[1], pair[2], coupling)
        f = dataclasses.replace(
            f, gain_num=self.gain_forget * f.gain_num + num, gain_den=self.gain_forget * f.gain_den + den
        )
        prior_mA2 = self.gain_prior_linewidths * self._line(problem).fwhm_mA2
        return (
            dataclasses.replace(s, fit=f),
            coupling,
            ring_gains(f.gain_num, f.gain_den, coupling, prior_mA2=prior_mA2),
        )

    # ------------------------------------------------------------------ step
    def _step(self, problem: Problem, p, d, d_target, aim, coupling: Coupling, gains, usable):
        """Newton step dP (mA^2) from detunings ``d`` to ``d_target``, heater limits as an active set.

        A ring the unconstrained step would take below P = 0 by more than ``switch_margin_linewidths``
        cannot reach its target on the left branch: it aims at the right branch at once (Supplementary 7
        predicted by the model instead of observed at P = 0). Switched rings and rings the heater limits
        stop change their own step; the heat that change brings the others is corrected to first order in
        K (one product each, not a new solve). Returns (dP, aim, d_target).
        """
        held = ~usable
        dp = solve_coupled(self.eta * np.where(usable, d - d_target, 0.0), gains, coupling, fixed=held)
        switch = usable & (aim > 0) & (p + dp < -self.switch_margin_linewidths * self._line(problem).fwhm_mA2)
        if np.any(switch):
            aim = np.where(switch, -1.0, aim)
            new_target = np.where(switch, -np.abs(d_target), d_target)
            own = np.where(switch, self.eta * (d_target - new_target) / gains, 0.0)
            dp = dp + own - np.where(switch | held, 0.0, coupling.apply(own))
            d_target = new_target
        for _ in range(2):  # rings the limits stop are held there; the others feel less (or more) heat
            change = problem.limits.clip(p + dp) - p - dp
            stopped = np.abs(change) > 1e-9
            if not np.any(stopped & ~held):
                break
            held = held | stopped
            dp = dp + change - np.where(held, 0.0, coupling.apply(change))
        return problem.limits.clip(p + dp) - p, aim, d_target

    def _first_margin(self, line: LineShape, d, d_target, first) -> np.ndarray:
        """At the first step, rings near their dip bottom (branch unknown) aim blue enough to land on the left
        branch whichever side they were on."""
        need = 2.0 * np.abs(d) + self.first_margin_nm - np.abs(d_target)
        near_bottom = first & (d_target > 0) & (np.abs(d) < 0.25 * line.fwhm_nm)
        return d_target + np.where(near_bottom, np.maximum(need, 0.0), 0.0)

    @staticmethod
    def _right_branch_switch(p, d, d_target, aim):
        """Rings held at P = 0 that need still more blue detuning aim at the right branch instead."""
        switch = (aim > 0) & (p <= 1e-9) & (d < d_target)
        return np.where(switch, -1.0, aim), np.where(switch, -np.abs(d_target), d_target)
