"""Real-valued weights on a transmission window: the linear map W = k T + b, signed inputs, tiles, and the
window a programmed bank really reaches (:func:`measure_range`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chil.chip import Chip, Counters
from chil.control import DEFAULT_METHOD, program
from chil.control.model.one_ring import OneRingModel


def linear_scaling(*, t_min: float, t_max: float) -> tuple[float, float]:
    """(k, b) of the map w = k t + b that sends [t_min, t_max] onto [-1, 1]."""
    if not (np.isfinite(t_min) and np.isfinite(t_max)) or not 0 <= t_min < t_max <= 1:
        raise ValueError(f"transmission range must satisfy 0 <= t_min < t_max <= 1, got [{t_min}, {t_max}]")
    k = 2.0 / (t_max - t_min)
    b = -(t_max + t_min) / (t_max - t_min)
    return k, b


def to_transmission(w, *, k: float, b: float) -> np.ndarray:
    """Transmissions T = (W - b) / k for real weights W in [-1, 1]."""
    w = np.asarray(w, dtype=float)
    if np.any(np.abs(w) > 1 + 1e-12):
        raise ValueError(f"weights must lie in [-1, 1] before the linear map; got max |w| = {np.max(np.abs(w)):.4g}")
    return (w - b) / k


def stretch(y, x_sum, *, k: float, b: float) -> np.ndarray:
    """W x from the chip output y = T x: k y + b sum(x), with the bias added to every output.

    y : (..., rows) chip outputs; x_sum : (...) sum of the (non-negative) inputs of that pass.
    """
    return k * np.asarray(y, dtype=float) + b * np.asarray(x_sum, dtype=float)[..., None]


def split_signed(x) -> tuple[np.ndarray, np.ndarray]:
    """x = x_pos - x_neg with both parts >= 0 (paper: x = x+ + x-, x- <= 0; here x_neg = -x-)."""
    x = np.asarray(x, dtype=float)
    return np.maximum(x, 0.0), np.maximum(-x, 0.0)


def tile_slices(shape, *, rows: int, cols: int) -> list[tuple[slice, slice]]:
    """Row/column slices that cut a (m, n) matrix into tiles of at most rows x cols."""
    m, n = shape
    return [
        (slice(i, min(i + rows, m)), slice(j, min(j + cols, n))) for i in range(0, m, rows) for j in range(0, n, cols)
    ]


# ---------------------------------------------------------------------------------------------- range
@dataclass(frozen=True)
class TransmissionRange:
    """Transmission window [t_min, t_max] every ring was shown to reach on the chip.

    worst_error : largest |measured - probe| over all rings at the two probes (normalised).
    verified : True when every ring reached both probes within the tolerance.
    """

    t_min: float
    t_max: float
    worst_error: float = 0.0
    verified: bool = True
    counters: Counters = field(default_factory=Counters)

    @property
    def k(self) -> float:
        return linear_scaling(t_min=self.t_min, t_max=self.t_max)[0]

    @property
    def b(self) -> float:
        return linear_scaling(t_min=self.t_min, t_max=self.t_max)[1]


def measure_range(
    chip: Chip,
    model: OneRingModel,
    *,
    p0_mA2,
    low: float = 0.05,
    high: float = 0.95,
    tolerance: float = 0.01,
    shrink: float = 0.02,
    max_shrinks: int = 5,
    method: str = DEFAULT_METHOD,
    **options,
) -> TransmissionRange:
    """Find [t_min, t_max] on the chip: program every ring to ``low`` and to ``high`` (``method``,
    default :data:`chil.control.DEFAULT_METHOD`; ``options`` such as ``n_average`` go to
    :func:`chil.control.program`).

    If any ring misses a probe by more than ``tolerance`` the window is narrowed by ``shrink``
    at that end and probed again (at most ``max_shrinks`` times); ``verified`` says whether the
    final window was reached by every ring. The controls are left at ``p0_mA2`` afterwards.
    """
    start = chip.counters.snapshot()
    worst: dict[str, float] = {}
    for _ in range(max_shrinks + 1):
        if not 0 <= low < high <= 1:
            break
        errs = {}
        for name, level in (("low", low), ("high", high)):
            if name in worst and worst[name] <= tolerance:
                continue
            target = np.full(chip.control_shape, level)
            res = program(
                chip, target, model, method=method, p0_mA2=np.broadcast_to(p0_mA2, chip.control_shape), **options
            )
            errs[name] = float(np.max(np.abs(res.weights - level)))
        worst.update(errs)
        if worst["low"] <= tolerance and worst["high"] <= tolerance:
            break
        low = low + shrink if worst["low"] > tolerance else low
        high = high - shrink if worst["high"] > tolerance else high
    chip.set_controls(np.broadcast_to(p0_mA2, chip.control_shape))
    ok = worst["low"] <= tolerance and worst["high"] <= tolerance
    return TransmissionRange(
        t_min=float(low),
        t_max=float(high),
        worst_error=max(worst.values()),
        verified=ok,
        counters=chip.counters.since(start),
    )


# ---------------------------------------------------------------------------------------------- matrix
