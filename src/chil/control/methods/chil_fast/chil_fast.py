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
  die), heater limits as an active set; a crosstalk known before (``prior_coupling``) is the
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
  ``average_from_bits`` (default: from the first step on; the reading noise of one step is the
  error of the next).

A NaN weight (unusable reading) carries no information: that ring keeps its P and is left out
of the fit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from chil.control.method import Ask, StartHint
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
from chil.control.model.lineshape import LineShape
from chil.control.model.one_ring import OneRingModel
from chil.metrics import bits_from_rmse

__all__ = ["ChilFast", "ChilFastState", "MEMORY", "BOTTOM_WEIGHT", "SHADOW_TAIL"]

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


@dataclass(frozen=True)
class ChilFastState:
    """After k iterates: ``p_mA2`` is what to apply next. History arrays are (…, MEMORY, rows, cols)."""

    p_mA2: np.ndarray
    hist_p: np.ndarray  # controls of the last iterates (mA^2), oldest first
    hist_d: np.ndarray  # signed detuning (nm) measured there, under the branch then believed
    hist_var: np.ndarray  # variance of that detuning (nm^2); inf: not usable for the next step
    n_hist: np.ndarray  # (…,) iterates stored
    depth: np.ndarray  # dip depth of each ring
    branch: np.ndarray  # +1: resonance blue of the laser (left branch), -1: red of it (right branch)
    aim: np.ndarray  # branch each ring converges on: +1 left (default), -1 right (after a switch)
    coupling: Coupling
    gains: np.ndarray  # per-ring efficiency a_i in model detuning (nm/mA^2)
    gain_num: np.ndarray  # discounted sums of the per-ring secants (coupling.gain_sums)
    gain_den: np.ndarray
    normal_g: np.ndarray  # (…, M + 1, M + 1): normal equations of the crosstalk fit, summed over the steps
    normal_h: np.ndarray  # (…, M + 1)
    planned: np.ndarray | None = None  # decrease of detuning (nm) the last step was planned to cause
    n_average: int | None = None
    expected: np.ndarray | None = None
    jump: np.ndarray | None = None
    branch_known: bool = False
    shadowed: np.ndarray | None = None  # rings whose channel another ring's dip shadowed at the last reading


class ChilFast:
    """ChiL with a learned crosstalk Jacobian (a programming method, see the module docstring).

    model, target, limits : as :class:`chil.control.methods.chil.Chil`.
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
    channels_nm : channel wavelengths (nm); when given, the row's other rings' tails are divided out.
    prior_coupling : a :class:`.coupling.Coupling` known before the run (e.g. measured by the
        initialisation from one spectral step): the first step uses it and the fit starts from it.
    """

    name = "chil-fast"
    one_shot = False

    def __init__(
        self,
        model: OneRingModel,
        target,
        limits,
        *,
        eta: float = 1.0,
        floor_average: int = 16,
        average_from_bits: float = 0.0,
        first_margin_nm: float = 0.01,
        flip_min_nm: float = 0.005,
        coupling: str = "learned",
        gain_prior_linewidths: float = 0.15,
        gain_forget: float = 0.5,
        switch_margin_linewidths: float = 0.1,
        channels_nm=None,
        prior_coupling: Coupling | None = None,
    ):
        if not 0 < eta <= 1:
            raise ValueError(f"eta must be in (0, 1], got {eta}")
        if int(floor_average) < 1:
            raise ValueError(f"floor_average must be >= 1 reading, got {floor_average}")
        if coupling not in ("learned", "none"):
            raise ValueError(f"coupling must be 'learned' or 'none', got {coupling!r}")
        if not gain_prior_linewidths > 0:
            raise ValueError(f"gain_prior_linewidths must be > 0, got {gain_prior_linewidths}")
        if not 0 <= gain_forget <= 1:
            raise ValueError(f"gain_forget must be in [0, 1], got {gain_forget}")
        self.model, self.limits = model, limits
        self.target = np.asarray(target, dtype=float)
        self.eta, self.floor_average, self.average_from_bits = float(eta), int(floor_average), float(average_from_bits)
        self.first_margin_nm, self.flip_min_nm = float(first_margin_nm), float(flip_min_nm)
        self.coupling_mode = coupling
        self.shape = LineShape.from_model(model)
        self.gain_prior_mA2 = float(gain_prior_linewidths) * self.shape.fwhm_mA2
        self.gain_forget = float(gain_forget)
        self.switch_margin_mA2 = float(switch_margin_linewidths) * self.shape.fwhm_mA2
        channels = None if channels_nm is None else np.asarray(channels_nm, dtype=float)
        if channels is not None and channels.shape != self.target.shape[-1:]:
            raise ValueError(
                f"channels_nm has shape {channels.shape}; give one wavelength (nm) per column ({self.target.shape[-1]})"
            )
        self.channels_nm = channels
        rows, cols = self.target.shape[-2:]
        expected = Coupling.none((), (rows, cols), 1.0).coef.size
        if prior_coupling is not None and prior_coupling.coef.shape[-1] != expected:
            raise ValueError(
                f"prior_coupling has {prior_coupling.coef.shape[-1]} coefficients; a {rows} x {cols} bank "
                "needs the operator of chil.control.methods.chil_fast.coupling for its shape"
            )
        self.prior_coupling = prior_coupling

    @property
    def options(self) -> dict:
        return {
            "eta": self.eta,
            "floor_average": self.floor_average,
            "average_from_bits": self.average_from_bits,
            "coupling": self.coupling_mode,
            "fwhm_nm": self.shape.fwhm_nm,
            "tails": self.channels_nm is not None,
        }

    def row_shape(self, depth) -> RowShape:
        return RowShape.of(self.shape, depth, self.channels_nm)

    # ------------------------------------------------------------------ protocol
    def init(self, p0_mA2, *, hint: StartHint | None = None) -> ChilFastState:
        p0 = self.limits.clip(np.broadcast_to(np.asarray(p0_mA2, dtype=float), self.target.shape))
        trials = p0.shape[:-2]
        branch = np.ones(p0.shape)
        sign = None if hint is None else hint.slope_sign
        known = sign is not None
        if sign is not None:  # dW/dP < 0 on the left branch (+1 here)
            branch = np.where(np.broadcast_to(sign, p0.shape) > 0, -1.0, 1.0)
        g = self.model.gamma_nm_per_mA2
        hist = np.zeros(trials + (MEMORY,) + p0.shape[-2:])
        m1 = n_features(*p0.shape[-2:], coarse=is_coarse(*p0.shape[-2:])) + 1
        return ChilFastState(
            p_mA2=p0,
            hist_p=hist,
            hist_d=hist.copy(),
            hist_var=np.full(hist.shape, np.inf),
            n_hist=np.zeros(trials, int),
            depth=np.full(p0.shape, self.shape.depth),
            branch=branch,
            aim=branch.copy(),
            coupling=self._prior(trials, g),
            gains=np.full(p0.shape, g),
            gain_num=np.zeros(p0.shape),
            gain_den=np.zeros(p0.shape),
            normal_g=np.zeros(trials + (m1, m1)),
            normal_h=np.zeros(trials + (m1,)),
            branch_known=known,
        )

    def _prior(self, trials: tuple, gain: float) -> Coupling:
        none = Coupling.none(trials, self.target.shape[-2:], gain)
        if self.prior_coupling is None:
            return none
        return dataclasses.replace(none, coef=np.broadcast_to(self.prior_coupling.coef, none.coef.shape).copy())

    def ask(self, s: ChilFastState) -> Ask:
        return Ask(p_mA2=s.p_mA2, n_average=s.n_average, expected=s.expected, jump=s.jump, held=s.shadowed)

    def tell(self, s: ChilFastState, p_mA2, w) -> ChilFastState:
        p, w = np.asarray(p_mA2, dtype=float), np.asarray(w, dtype=float)
        usable = np.isfinite(w)
        first = (s.n_hist == 0)[..., None, None]
        s, bottom = self._start(s, w, usable, first)
        shape = self.row_shape(s.depth)
        d_abs, tails = shape.detuning_nm(np.where(usable, w, 0.5), s.branch, with_tails=True)
        # another ring's dip on this ring's channel (a dead or stray ring): the reading is mostly that dip,
        # and this ring's own detuning cannot be told from it; the ring is held
        shadowed = tails < SHADOW_TAIL  # once seen, for the rest of the run: the inferences of two rings that
        if s.shadowed is not None:  # shadow each other feed each other, and a held ring must stay held
            shadowed = shadowed | s.shadowed
        usable = usable & ~shadowed
        d = s.branch * d_abs
        d = np.where(bottom, 0.0, np.where(usable | first, d, s.hist_d[..., -1, :, :]))
        var = np.where(bottom, (0.02 * self.shape.fwhm_nm) ** 2, self._variance(shape, w, d))
        s, d = resolve_branches(s, p, d, usable, var, flip_min_nm=self.flip_min_nm)
        s = self._remember(s, p, d, np.where(usable, var, np.inf))
        s, coupling, gains = self._learn(s)
        d_target = s.aim * shape.target_detuning_nm(self.target, d, tails=tails)
        aim, d_target = self._right_branch_switch(p, d, d_target, s.aim)
        if not s.branch_known:
            d_target = self._first_margin(d, d_target, first & (aim == s.aim))
        # a ring the driver did not set where this method asked (its health monitor holds it) is held in the step
        overridden = (s.n_hist > 0)[..., None, None] & (np.abs(p - s.p_mA2) > 1e-9 * np.maximum(1.0, np.abs(p)))
        dp, aim, d_target = self._step(p, d, d_target, aim, coupling, gains, usable & ~overridden)
        planned = gains * (dp + coupling.apply(dp))
        d_plan = d - planned
        branch = np.where(d_plan > 0, 1.0, -1.0)
        with np.errstate(invalid="ignore"):
            err = np.where(usable, w - self.target, np.nan)
            bits = bits_from_rmse(np.sqrt(np.nanmean(err**2, axis=(-2, -1))))
        n_avg = self.floor_average if np.any(bits >= self.average_from_bits) else s.n_average
        switched = aim != s.aim
        hist_var = s.hist_var.copy()
        hist_var[..., -1, :, :] = np.where(switched, np.inf, hist_var[..., -1, :, :])  # a switch is not a linear step
        return dataclasses.replace(
            s,
            p_mA2=p + dp,
            hist_var=hist_var,
            branch=branch,
            aim=aim,
            coupling=coupling,
            gains=gains,
            planned=planned,
            n_average=n_avg,
            expected=shape.weight(d_plan),
            jump=np.any(switched, axis=(-2, -1)),
            shadowed=shadowed if np.any(shadowed) else None,
        )

    # ------------------------------------------------------------------ readings
    def _start(self, s: ChilFastState, w, usable, first):
        """At the first reading of a cold start, rings below BOTTOM_WEIGHT sit at their dip bottom: depth 1 - w.

        Not a ring held at (or within ``switch_margin_linewidths`` of) P = 0: the initialisation could not
        bring it down to its laser, so it is likely past it rather than on it.
        """
        if s.branch_known or not np.any(first):
            return s, np.zeros(w.shape, bool)
        tails = self.row_shape(s.depth).tails(np.zeros(w.shape))
        bottom = first & usable & (w < BOTTOM_WEIGHT) & (s.p_mA2 > self.switch_margin_mA2)
        depth = np.where(bottom, np.clip(1.0 - w / tails, 0.5, 1.0), s.depth)
        return dataclasses.replace(s, depth=depth), bottom

    def _variance(self, shape: RowShape, w, d) -> np.ndarray:
        """Variance (nm^2) of a detuning read at weight ``w``: an assumed reading error of ``READING_ERROR``
        through the dip's slope, plus the line-shape model's own error, ``MODEL_ERROR`` of the detuning."""
        slope = np.maximum(shape.slope_per_nm(d), 1e-3 / self.shape.fwhm_nm)
        sigma_w = READING_ERROR[0] * np.abs(np.nan_to_num(w)) + READING_ERROR[1]
        return (sigma_w / slope) ** 2 + (MODEL_ERROR[0] * np.abs(d)) ** 2 + (MODEL_ERROR[1] * self.shape.fwhm_nm) ** 2

    # ------------------------------------------------------------------ learning
    def _remember(self, s: ChilFastState, p, d, var) -> ChilFastState:
        def push(h, x):
            return np.concatenate([h[..., 1:, :, :], x[..., None, :, :]], axis=-3)

        return dataclasses.replace(
            s,
            hist_p=push(s.hist_p, p),
            hist_d=push(s.hist_d, d),
            hist_var=push(s.hist_var, var),
            n_hist=np.minimum(s.n_hist + 1, MEMORY),
        )

    def _newest_pair(self, s: ChilFastState) -> tuple:
        """(dP, dd, weight) of the last two iterates: dd the decrease of detuning (nm), weight 1 / its variance."""
        var = s.hist_var[..., -2, :, :] + s.hist_var[..., -1, :, :]
        ok = (s.n_hist >= 2)[..., None, None] & np.isfinite(var)
        dp = np.where(ok, s.hist_p[..., -1, :, :] - s.hist_p[..., -2, :, :], 0.0)
        dd = np.where(ok, s.hist_d[..., -2, :, :] - s.hist_d[..., -1, :, :], 0.0)
        # a ring that barely moved under a clear step of its own heater (open or stuck heater, frozen or
        # saturated reading) would teach the fit a wrong crosstalk, and whether its heat reached the
        # others is unknown: the trial's whole step is left out of the fit
        own = self.model.gamma_nm_per_mA2 * dp
        inert = (np.abs(own) > 3.0 * self.flip_min_nm) & (dd * np.sign(own) < 0.25 * np.abs(own))
        clean = ~np.any(inert, axis=(-2, -1), keepdims=True)
        weight = np.where(ok & clean, 1.0 / np.where(ok, var, 1.0), 0.0)
        return dp, dd, weight

    def _learn(self, s: ChilFastState) -> tuple[ChilFastState, Coupling, np.ndarray]:
        """Add the newest step to the fit: the coupling from every step so far, the per-ring efficiencies from
        every step too, older ones discounted by ``gain_forget`` per step."""
        if not np.any(s.n_hist >= 2):
            return s, s.coupling, s.gains
        pair = robust_pair(self._newest_pair(s), s.coupling, s.gains)
        coupling = s.coupling
        if self.coupling_mode == "learned":
            ng, nh = normal_equations(*pair, coarse=coupling.coarse)
            s = dataclasses.replace(s, normal_g=s.normal_g + ng, normal_h=s.normal_h + nh)
            coupling = solve_normal_equations(
                s.normal_g,
                s.normal_h,
                prior_gain=self.model.gamma_nm_per_mA2,
                coarse=coupling.coarse,
                prior_coef=self._prior((), 1.0).coef,
            )
        num, den = gain_sums(pair[0], pair[1], pair[2], coupling)
        s = dataclasses.replace(
            s, gain_num=self.gain_forget * s.gain_num + num, gain_den=self.gain_forget * s.gain_den + den
        )
        return s, coupling, ring_gains(s.gain_num, s.gain_den, coupling, prior_mA2=self.gain_prior_mA2)

    # ------------------------------------------------------------------ step
    def _step(self, p, d, d_target, aim, coupling: Coupling, gains, usable):
        """Newton step dP (mA^2) from detunings ``d`` to ``d_target``, heater limits as an active set.

        A ring the unconstrained step would take below P = 0 by more than ``switch_margin_linewidths``
        cannot reach its target on the left branch: it aims at the right branch at once (Supplementary 7
        predicted by the model instead of observed at P = 0). Switched rings and rings the heater limits
        stop change their own step; the heat that change brings the others is corrected to first order in
        K (one product each, not a new solve). Returns (dP, aim, d_target).
        """
        held = ~usable
        dp = solve_coupled(self.eta * np.where(usable, d - d_target, 0.0), gains, coupling, fixed=held)
        switch = usable & (aim > 0) & (p + dp < -self.switch_margin_mA2)
        if np.any(switch):
            aim = np.where(switch, -1.0, aim)
            new_target = np.where(switch, -np.abs(d_target), d_target)
            own = np.where(switch, self.eta * (d_target - new_target) / gains, 0.0)
            dp = dp + own - np.where(switch | held, 0.0, coupling.apply(own))
            d_target = new_target
        for _ in range(2):  # rings the limits stop are held there; the others feel less (or more) heat
            change = self.limits.clip(p + dp) - p - dp
            stopped = np.abs(change) > 1e-9
            if not np.any(stopped & ~held):
                break
            held = held | stopped
            dp = dp + change - np.where(held, 0.0, coupling.apply(change))
        return self.limits.clip(p + dp) - p, aim, d_target

    def _first_margin(self, d, d_target, first) -> np.ndarray:
        """At the first step, rings near their dip bottom (branch unknown) aim blue enough to land on the left
        branch whichever side they were on."""
        need = 2.0 * np.abs(d) + self.first_margin_nm - np.abs(d_target)
        near_bottom = first & (d_target > 0) & (np.abs(d) < 0.25 * self.shape.fwhm_nm)
        return d_target + np.where(near_bottom, np.maximum(need, 0.0), 0.0)

    def _right_branch_switch(self, p, d, d_target, aim):
        """Rings held at P = 0 that need still more blue detuning aim at the right branch instead."""
        switch = (aim > 0) & (p <= 1e-9) & (d < d_target)
        return np.where(switch, -1.0, aim), np.where(switch, -np.abs(d_target), d_target)
