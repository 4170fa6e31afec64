"""Values checked at the door: click parameter types for every option of every command.

Each type refuses what is not physics with a usage error (exit 2) that names the option, the value and what is
allowed, with its unit: :class:`FiniteRange` (a finite float in a range; click's FloatRange lets NaN through),
:class:`FloatList` (comma-separated finite floats in a range), :class:`IntList`, :class:`FloatPair` (LOW,HIGH),
and :data:`SEED` (a seed NumPy accepts).
"""

from __future__ import annotations

import math

import click

__all__ = ["FiniteRange", "FloatList", "IntList", "FloatPair", "SEED"]

#: A random seed: NumPy's generators take integers in [0, 2**32 - 1] (a negative seed is refused there too).
SEED = click.IntRange(0, 2**32 - 1)


def _bounds(lo, hi, unit: str) -> str:
    """What a value may be: "a finite number in [lo, hi] unit" (or at least / at most one bound)."""
    u = f" {unit}" if unit else ""
    if lo is None and hi is None:
        return f"a finite number{' (' + unit + ')' if unit else ''}"
    if lo is None:
        return f"a finite number at most {hi:g}{u}"
    if hi is None:
        return f"a finite number at least {lo:g}{u}"
    return f"a finite number in [{lo:g}, {hi:g}]{u}"


class FiniteRange(click.FloatRange):
    """A float within [min, max] that is a finite number (click's FloatRange lets NaN through); ``unit`` is
    named in the message."""

    name = "finite float range"

    def __init__(self, min=None, max=None, min_open=False, max_open=False, clamp=False, *, unit: str = ""):
        super().__init__(min, max, min_open, max_open, clamp)
        self.unit = unit

    def convert(self, value, param, ctx):
        """The value as a float, or a usage error naming the option and the range (NaN and inf refused)."""
        try:
            v = super().convert(value, param, ctx)
        except click.BadParameter:
            if isinstance(value, str) and "j" in value.lower():
                self.fail(f"{value!r} is not a real number (complex values are refused)", param, ctx)
            raise
        if not math.isfinite(v):
            self.fail(f"{value!r} is not a finite number; {self._describe_range()}", param, ctx)
        return v

    def _describe_range(self) -> str:
        text = super()._describe_range()
        return f"{text} {self.unit}" if self.unit else text


class FloatList(click.ParamType):
    """Comma-separated finite floats, each in [lo, hi] (``unit`` named), at least ``min_count`` of them (0: an
    empty string is an empty list)."""

    name = "numbers"

    def __init__(self, lo=None, hi=None, *, unit: str = "", min_count: int = 1, lo_open: bool = False):
        self.lo, self.hi, self.unit, self.min_count, self.lo_open = lo, hi, unit, min_count, lo_open

    def convert(self, value, param, ctx):
        """A tuple of floats, or a usage error naming the first value that is not allowed."""
        if isinstance(value, tuple):
            return value
        parts = [v.strip() for v in str(value).split(",")]
        parts = [] if parts == [""] else parts
        if len(parts) < self.min_count:
            self.fail(
                f"{value!r}: expected at least {self.min_count} comma-separated value(s), each "
                f"{_bounds(self.lo, self.hi, self.unit)}, e.g. 0.1,0.2",
                param,
                ctx,
            )
        out = []
        for p in parts:
            try:
                v = float(p)
            except ValueError:
                what = "not a real number (complex values are refused)" if "j" in p.lower() else "not a number"
                self.fail(f"{p!r} in {value!r} is {what}; expected comma-separated numbers", param, ctx)
            low_bad = self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo)
            if not math.isfinite(v) or low_bad or (self.hi is not None and v > self.hi):
                self.fail(
                    f"{p!r} in {value!r}: every value must be {_bounds(self.lo, self.hi, self.unit)}",
                    param,
                    ctx,
                )
            out.append(v)
        return tuple(out)


class IntList(click.ParamType):
    """Comma-separated integers, each in [lo, hi], at least one."""

    name = "integers"

    def __init__(self, lo: int = 1, hi: int = 10**6):
        self.lo, self.hi = lo, hi

    def convert(self, value, param, ctx):
        """A tuple of ints, or a usage error naming the value that is not allowed."""
        if isinstance(value, tuple):
            return value
        parts = [v.strip() for v in str(value).split(",") if v.strip()]
        if not parts:
            self.fail(f"{value!r}: expected comma-separated integers in [{self.lo}, {self.hi}]", param, ctx)
        out = []
        for p in parts:
            try:
                v = int(p)
            except ValueError:
                self.fail(f"{p!r} in {value!r} is not an integer; expected e.g. 4,8", param, ctx)
            if not self.lo <= v <= self.hi:
                self.fail(f"{p!r} in {value!r}: every value must be in [{self.lo}, {self.hi}]", param, ctx)
            out.append(v)
        return tuple(out)


class FloatPair(click.ParamType):
    """LOW,HIGH: two finite floats with lo <= LOW < HIGH <= hi (``unit`` named)."""

    name = "LOW,HIGH"

    def __init__(self, lo=None, hi=None, *, unit: str = ""):
        self.lo, self.hi, self.unit = lo, hi, unit

    def convert(self, value, param, ctx):
        """(LOW, HIGH), or a usage error saying what is allowed."""
        if isinstance(value, tuple):
            return value
        allowed = f"LOW < HIGH, each {_bounds(self.lo, self.hi, self.unit)}"
        try:
            low, high = (float(v) for v in str(value).split(","))
        except ValueError:
            self.fail(f"{value!r}: expected LOW,HIGH, {allowed}", param, ctx)
        ok = math.isfinite(low) and math.isfinite(high) and low < high
        ok = ok and (self.lo is None or low >= self.lo) and (self.hi is None or high <= self.hi)
        if not ok:
            self.fail(f"{value!r}: expected {allowed}", param, ctx)
        return low, high
