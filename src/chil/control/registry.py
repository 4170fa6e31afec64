"""Every programming method chil knows, by name: what it is, what it costs, its defaults.

``METHODS[name]`` is a :class:`MethodSpec`. ``chil program --method`` lists them; the Python
API runs them with ``chil.control.program(chip, target, model, method=name)``. The first
entry, ``DEFAULT_METHOD``, is what users get when they do not choose; ``"chil"`` is the
paper's rule, which ``chil reproduce`` uses for the paper's figures.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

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

    summary : one line for ``--help`` and the docs.
    make : ``make(model, target, limits, calibration_data, **options)`` -> the method object.
    options : the method's own option names (the stop rule's fields are accepted by every method).
    stop : the method's default stop rule.
    calibrate : ``calibrate(chip, model)`` -> calibration data (e.g. lookup tables), or None if the
        method needs nothing beyond the one-ring model and the initialisation.
    source : where the method comes from.
    """

    name: str
    summary: str
    make: Callable
    options: tuple[str, ...]
    stop: StopRule = field(default_factory=StopRule)
    calibrate: Callable | None = None
    source: str = ""


def _model_method(cls):
    return lambda model, target, limits, data, **options: cls(model, target, limits, **options)


def _coupled_method(model, target, limits, data, **options):
    """chil-fast: the channel wavelengths (for the row's spectral tails) default to those the model recorded,
    when the model was taken on a chip with as many channels as the target has columns."""
    recorded = model.data.get("channel_wavelengths_nm")
    if options.get("channels_nm") is None and recorded is not None and len(recorded) == target.shape[-1]:
        options["channels_nm"] = recorded
    return ChilFast(model, target, limits, **options)


def _table_method(cls):
    return lambda model, target, limits, data, **options: cls(data, target, limits, **options)


METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec(
            "chil-fast",
            "ChiL with a learned crosstalk Jacobian: line-shape steps with the row's tails divided "
            "out, the crosstalk every step caused fitted over the die (near-neighbour table + far shells), a Newton "
            "step on the coupled bank, branch plan, averaged readings (default)",
            _coupled_method,
            (
                "eta",
                "floor_average",
                "average_from_bits",
                "first_margin_nm",
                "flip_min_nm",
                "coupling",
                "gain_prior_linewidths",
                "gain_forget",
                "switch_margin_linewidths",
                "channels_nm",
                "prior_coupling",
            ),
            StopRule(patience=4, max_iterations=20),
            source="chil (control/methods/chil_fast/chil_fast.py, control/methods/chil_fast/coupling.py)",
        ),
        MethodSpec(
            "chil",
            "the paper's ChiL rule: secant gradient clamped to the model's range, Newton-like step "
            "(eqs. 1-2), right-branch switch (Supplementary 7)",
            _model_method(Chil),
            ("eta", "max_step_mA2"),
            StopRule(patience=8, max_iterations=50),
            source="the paper, section 2",
        ),
        MethodSpec(
            "chil-lineshape",
            "ChiL with line-shape steps and a per-ring secant in detuning space, rings "
            "independent (the default before the crosstalk Jacobian)",
            _model_method(ChilLineshape),
            ("eta", "floor_average", "average_from_bits", "first_margin_nm", "flip_min_nm"),
            StopRule(patience=4, max_iterations=20),
            source="chil (control/methods/chil_lineshape.py)",
        ),
        MethodSpec(
            "lut",
            "lookup tables, k points per ring, crosstalk ignored; applied once (Supplementary 6)",
            _table_method(Lut),
            (),
            calibrate=build_lut,
            source="the paper, Supplementary 6",
        ),
        MethodSpec(
            "lut-crosstalk",
            "lookup tables plus the measured N x N crosstalk matrix, inverted; applied once",
            _table_method(LutCrosstalk),
            (),
            calibrate=build_crosstalk_lut,
            source="calibration-heavy peer (Table 1)",
        ),
        MethodSpec(
            "finite-difference",
            "every heater perturbed on its own each iteration, measured gradient, Newton-like step",
            _model_method(FiniteDifference),
            ("eta", "delta_mA2"),
            StopRule(patience=5, max_iterations=30),
            source="Bai et al. 2023 (Table 1)",
        ),
        MethodSpec(
            "dither",
            "simultaneous Walsh-coded dithers and lock-in gradients, Newton-like step",
            _model_method(Dither),
            ("eta", "amplitude_mA2"),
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
