"""Ambient (chip) temperature profiles, as functions of lab time.

A profile is any object with ``offset_K(t_s)`` returning the chip-temperature
offset from the characterisation temperature (K) at lab time ``t_s`` (s).
The twin adds a slow random wander on top (``BankParams.ambient_wander_K_per_sqrt_s``).

Every profile here is a frozen dataclass and a pure function of ``t_s``; it accepts a
scalar or an array of times. Because the twin reads the profile at the bench clock of
every heater update, reading and spectrum, drift happens *during* a programming run.
Every ring sees the same temperature; its resonance moves by its own dlambda/dT
(``WeightBank.dlambda_dT_nm_per_K``, which carries a small per-ring spread).

Profiles
--------
``ConstantTemperature(offset)``              fixed offset (K)
``StepTemperature(after_K, at_s, before_K)`` jump from ``before_K`` to ``after_K`` at ``at_s``
``RampTemperature(rate_K_per_s, start_K, start_s, stop_s)``  linear ramp, held after ``stop_s``
``SampledTemperature(times_s, offsets_K)``   piecewise-linear through samples (e.g. a logged TEC trace)
``random_walk(rng, sigma_K_per_sqrt_s=, duration_s=, step_s=)``  a seeded slow random walk (sampled)
``SumTemperature(parts)``                   sum of profiles (e.g. a ramp plus a random walk)

``parse_profile("ramp:1/min")`` builds a profile from a short text form (used by the CLI).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "ConstantTemperature",
    "StepTemperature",
    "RampTemperature",
    "SampledTemperature",
    "SumTemperature",
    "random_walk",
    "parse_profile",
    "PROFILE_HELP",
]


def _t(t_s):
    return np.asarray(t_s, dtype=float)


@dataclass(frozen=True)
class ConstantTemperature:
    """A fixed temperature offset (K)."""

    offset: float = 0.0

    def offset_K(self, t_s):
        return self.offset + 0.0 * _t(t_s)


@dataclass(frozen=True)
class StepTemperature:
    """``before_K`` until lab time ``at_s`` (s), ``after_K`` from then on (K)."""

    after_K: float
    at_s: float = 0.0
    before_K: float = 0.0

    def offset_K(self, t_s):
        return np.where(_t(t_s) >= self.at_s, self.after_K, self.before_K)


@dataclass(frozen=True)
class RampTemperature:
    """``start_K`` until ``start_s``, then a linear ramp at ``rate_K_per_s``, held after ``stop_s`` (None: never)."""

    rate_K_per_s: float
    start_K: float = 0.0
    start_s: float = 0.0
    stop_s: float | None = None

    def __post_init__(self):
        if self.stop_s is not None and self.stop_s < self.start_s:
            raise ValueError(f"ramp stop_s = {self.stop_s} s is before start_s = {self.start_s} s")

    def offset_K(self, t_s):
        elapsed = np.maximum(_t(t_s) - self.start_s, 0.0)
        if self.stop_s is not None:
            elapsed = np.minimum(elapsed, self.stop_s - self.start_s)
        return self.start_K + self.rate_K_per_s * elapsed


@dataclass(frozen=True, eq=False)
class SampledTemperature:
    """Piecewise-linear offset through samples (times in s, strictly increasing); held outside them."""

    times_s: np.ndarray
    offsets_K: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.times_s, dtype=float)
        y = np.asarray(self.offsets_K, dtype=float)
        if t.ndim != 1 or t.shape != y.shape or len(t) < 1:
            raise ValueError(f"times_s and offsets_K must be 1-D of the same length, got {t.shape} and {y.shape}")
        if np.any(np.diff(t) <= 0) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ValueError("times_s must be finite and strictly increasing, offsets_K finite")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "offsets_K", y)

    def offset_K(self, t_s):
        return np.interp(_t(t_s), self.times_s, self.offsets_K)


@dataclass(frozen=True)
class SumTemperature:
    """The sum of several profiles."""

    parts: tuple = field(default_factory=tuple)

    def offset_K(self, t_s):
        return sum((p.offset_K(t_s) for p in self.parts), 0.0 * _t(t_s))


def random_walk(
    rng: np.random.Generator, *, sigma_K_per_sqrt_s: float, duration_s: float, step_s: float = 1.0, start_K: float = 0.0
) -> SampledTemperature:
    """A slow random walk (K) sampled every ``step_s`` over ``duration_s``, held afterwards.

    The increment over a time dt has rms ``sigma_K_per_sqrt_s * sqrt(dt)``.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator, e.g. numpy.random.default_rng(seed)")
    if sigma_K_per_sqrt_s < 0 or duration_s <= 0 or step_s <= 0:
        raise ValueError("random walk needs sigma_K_per_sqrt_s >= 0, duration_s > 0 and step_s > 0")
    n = int(np.ceil(duration_s / step_s))
    steps = sigma_K_per_sqrt_s * np.sqrt(step_s) * rng.standard_normal(n)
    return SampledTemperature(np.arange(n + 1) * step_s, start_K + np.concatenate([[0.0], np.cumsum(steps)]))


PROFILE_HELP = (
    "constant:OFFSET_K | step:AFTER_K@AT_S | ramp:RATE_K_PER_MIN/min[@START_K] | "
    "walk:SIGMA_K_PER_SQRT_S[:DURATION_S] (seeded by --seed); e.g. ramp:1/min, step:2@0.5, walk:0.01"
)


def _number(raw: str, what: str, lo: float, hi: float, unit: str) -> float:
    """``raw`` as a finite float in [lo, hi] (``what`` and ``unit`` named when it is not)."""
    v = float(raw)
    if not (np.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{what} must be a finite number in [{lo:g}, {hi:g}] {unit}, got {raw!r}")
    return v


def parse_profile(text: str, *, rng: np.random.Generator | None = None, duration_s: float = 3600.0):
    """Build a profile from its text form (see ``PROFILE_HELP``); ``rng`` seeds a random walk. Every number is
    checked: finite and within what a chip on a bench sees (offsets within 50 K, ramps within 10 K/min)."""
    kind, _, arg = text.strip().partition(":")
    try:
        if kind == "constant":
            return ConstantTemperature(_number(arg or "0", "the offset", -50.0, 50.0, "K"))
        if kind == "step":
            after, _, at = arg.partition("@")
            return StepTemperature(
                after_K=_number(after, "the step", -50.0, 50.0, "K"),
                at_s=_number(at or "0", "the step time", 0.0, 1e7, "s"),
            )
        if kind == "ramp":
            rate, _, start = arg.partition("@")
            if not rate.endswith("/min"):
                raise ValueError("ramp rate must be given per minute, e.g. ramp:1/min")
            return RampTemperature(
                rate_K_per_s=_number(rate[:-4], "the ramp rate", -10.0, 10.0, "K/min") / 60.0,
                start_K=_number(start or "0", "the start offset", -50.0, 50.0, "K"),
            )
        if kind == "walk":
            sigma, _, dur = arg.partition(":")
            if rng is None:
                raise ValueError("a random walk needs a seeded generator")
            return random_walk(
                rng,
                sigma_K_per_sqrt_s=_number(sigma, "the walk's sigma", 0.0, 1.0, "K/sqrt(s)"),
                duration_s=_number(dur, "the walk's duration", 1e-3, 1e7, "s") if dur else duration_s,
            )
    except ValueError as e:
        raise ValueError(f"temperature profile {text!r}: {e}. Allowed: {PROFILE_HELP}") from None
    raise ValueError(f"temperature profile {text!r}: unknown kind {kind!r}. Allowed: {PROFILE_HELP}")
