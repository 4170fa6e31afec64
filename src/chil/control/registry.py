"""Every programming method chil knows, by name: what it is, what it costs, its defaults.

``METHODS[name]`` is a :class:`MethodSpec`. ``chil program --method`` lists them; the Python
API runs them with ``chil.control.program(chip, target, model, method=name)``. The first
entry, ``DEFAULT_METHOD``, is what users get when they do not choose; ``"chil"`` is the
paper's rule, which ``chil reproduce`` uses for the paper's figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

from chil.control.methods.chil import Chil
from chil.control.methods.chil_fast.chil_fast import ChilFast
from chil.control.methods.chil_lineshape import ChilLineshape
from chil.control.methods.dither import Dither
from chil.control.methods.finite_difference import FiniteDifference
from chil.control.methods.lut import Lut, build_lut
from chil.control.methods.lut_crosstalk import LutCrosstalk, build_crosstalk_lut
from chil.control.stop import StopRule

__all__ = ["MethodSpec", "METHODS", "DEFAULT_METHOD", "get_method"]


@dataclass(frozen=True)
class MethodSpec:
    """A programming method by name.

    cls : the method's class (a frozen dataclass of its hyperparameters, :mod:`chil.control.method`).
    summary : one line for ``--help`` and the docs.
    stop : the method's default stop rule.
    calibrate : ``calibrate(chip, model)`` -> calibration data (e.g. lookup tables), or None if the
        method needs nothing beyond the one-ring model and the initialisation.
    source : where the method comes from.
    """

    cls: type
    summary: str
    stop: StopRule = field(default_factory=StopRule)
    calibrate: Callable | None = None
    source: str = ""

    @property
    def name(self) -> str:
        """The registry name (the class's ``name``)."""
        return self.cls.name  # type: ignore[attr-defined]

    @property
    def options(self) -> tuple[str, ...]:
        """The method's hyperparameters (the stop rule's fields are accepted by every method too)."""
        return tuple(f.name for f in fields(self.cls))

    def make(self, **options):
        """The method with these hyperparameters (a ValueError names an unknown one)."""
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            allowed = ", ".join(self.options + StopRule.names()) or "none"
            raise ValueError(f"unknown option(s) {', '.join(unknown)} for method {self.name!r}; allowed: {allowed}")
        return self.cls(**options)


METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec(
            ChilFast,
            "ChiL with a learned crosstalk Jacobian: line-shape steps with the row's tails divided "
            "out, the crosstalk every step caused fitted over the die (near-neighbour table + far shells), a Newton "
            "step on the coupled bank, branch plan, averaged readings (default)",
            StopRule(patience=4, patience_at_target=1, max_iterations=20),
            source="chil (control/methods/chil_fast/)",
        ),
        MethodSpec(
            Chil,
            "the paper's ChiL rule: secant gradient clamped to the model's range, Newton-like step "
            "(eqs. 1-2), right-branch switch (Supplementary 7)",
            StopRule(patience=8, max_iterations=50),
            source="the paper, section 2",
        ),
        MethodSpec(
            ChilLineshape,
            "ChiL with line-shape steps and a per-ring secant in detuning space, rings "
            "independent (the default before the crosstalk Jacobian)",
            StopRule(patience=4, max_iterations=20),
            source="chil (control/methods/chil_lineshape.py)",
        ),
        MethodSpec(
            Lut,
            "lookup tables, k points per ring, crosstalk ignored; applied once (Supplementary 6)",
            calibrate=build_lut,
            source="the paper, Supplementary 6",
        ),
        MethodSpec(
            LutCrosstalk,
            "lookup tables plus the measured N x N crosstalk matrix, inverted; applied once",
            calibrate=build_crosstalk_lut,
            source="calibration-heavy peer (Table 1)",
        ),
        MethodSpec(
            FiniteDifference,
            "every heater perturbed on its own each iteration, measured gradient, Newton-like step",
            StopRule(patience=5, max_iterations=30),
            source="Bai et al. 2023 (Table 1)",
        ),
        MethodSpec(
            Dither,
            "simultaneous Walsh-coded dithers and lock-in gradients, Newton-like step",
            StopRule(patience=5, max_iterations=30),
            source="Zhang et al. 2022 (Table 1)",
        ),
    )
}

#: The method users get by default (chil program, chil track, the Python API).
DEFAULT_METHOD = "chil-fast"


def get_method(name: str) -> MethodSpec:
    """The spec of method ``name``; a ValueError lists the known methods."""
    if name not in METHODS:
        raise ValueError(f"unknown programming method {name!r}; allowed: {', '.join(METHODS)}")
    return METHODS[name]
