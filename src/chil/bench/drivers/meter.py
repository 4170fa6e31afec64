"""What every power-meter driver offers chil, and the over-range check of its readings.

A meter driver (N77xx, 816x modules, PM100) has string channel ids and

* ``configure_meter(ids, *, range_dBm, wavelength_nm, averaging_time_s)`` - W units, fixed range,
  and the trigger state set explicitly (no continuous triggering, input trigger ignored);
* ``set_averaging_time(ids, seconds)``;
* ``read_powers_W(ids)`` - one fresh reading of every listed channel, triggered and completed
  by the call itself (never a value left from an earlier trigger);
* ``can_log`` and, where True, ``arm_logging(ids, points, averaging_time_s)``,
  ``logging_done(ids)``, ``logged_W(ids)``, ``stop_logging(ids)`` - one sample per input trigger.

:func:`check_power` turns over-range markers into :class:`~chil.bench.errors.OverRangeError`.
"""

from __future__ import annotations

import numpy as np

from chil.bench.errors import OverRangeError

__all__ = ["check_power", "OVER_RANGE_W", "RANGES_DBM", "RANGE_HEADROOM"]

#: Replies at or above this (W) are over-range markers (SCPI 9.91E37, float32 max 3.4E38), not powers.
OVER_RANGE_W = 1e37

#: Power ranges of InGaAs heads (dBm), in 10 dB steps.
RANGES_DBM = (-30, -20, -10, 0, 10)

#: A range's upper linear limit over its nominal value (N77xx guide: +10 dBm range reads up to 19.999 mW).
RANGE_HEADROOM = 2.0


def check_power(values_W, *, range_dBm: float | None, where: str) -> np.ndarray:
    """Raise OverRangeError if any reading is an over-range marker, not finite, or above the fixed range (W)."""
    v = np.asarray(values_W, dtype=float)
    bad = ~np.isfinite(v) | (v >= OVER_RANGE_W)
    if range_dBm is not None:
        bad |= v > 10 ** (range_dBm / 10) * 1e-3 * RANGE_HEADROOM
    if np.any(bad):
        k = int(np.argmax(bad.ravel()))
        raise OverRangeError(
            f"{where}: reading {k} is over range ({v.ravel()[k]:.4g} W); raise the power range or attenuate the input"
        )
    return v
