"""The output rows on their power-meter channels (one meter or several).

* ``configure()``: every meter in W, fixed range, calibration wavelength, averaging time, with
  its trigger state set explicitly (the driver's ``configure_meter``);
* ``read_W()``: one fresh reading of every row (each meter reads its channels in one call;
  meters are read one after the other), over-range checked, and refused as *stale* when the
  bench state changed since the previous reading but every nonzero value came back bit for
  bit the same (a meter that was never re-triggered);
* ``set_averaging(seconds)``, and for laser sweeps ``arm_logging``, ``logging_done``,
  ``logged_W``, ``stop_logging`` over every meter at once.
"""

from __future__ import annotations

import numpy as np

from chil.bench.drivers.meter import check_power
from chil.bench.drivers.source import raise_errors
from chil.bench.errors import InstrumentError
from chil.bench.link.adapters import ensure_timeout

__all__ = ["Detectors"]


class Detectors:
    """Power-meter channels of the output rows of ``config`` on the connected ``instruments``."""

    def __init__(self, config, instruments: dict):
        self.config, self.instruments = config, instruments
        self.groups: dict[str, tuple[list, list]] = {}
        for i, ref in enumerate(config.row_refs):
            rows, ids = self.groups.setdefault(ref.instrument, ([], []))
            rows.append(i)
            ids.append(ref.id)
        self.averaging_s: float | None = None
        self._last: tuple | None = None

    @property
    def can_log(self) -> bool:
        return all(self.instruments[n].can_log for n in self.groups)

    def meters(self):
        return [(self.instruments[n], rows, ids) for n, (rows, ids) in self.groups.items()]

    def configure(self) -> None:
        c = self.config
        for meter, _, ids in self.meters():
            meter.configure_meter(
                ids, range_dBm=c.range_dBm, wavelength_nm=c.meter_wavelength_nm, averaging_time_s=c.averaging_time_s
            )
            ensure_timeout(meter, 2 * c.averaging_time_s + 2.0)
            raise_errors(meter)
        self.averaging_s = c.averaging_time_s

    def set_averaging(self, seconds: float) -> None:
        """Averaging time of every row's channel, s (re-sent after logging changed hidden settings)."""
        if self.averaging_s == seconds:
            return
        for meter, _, ids in self.meters():
            meter.set_averaging_time(ids, seconds)
            ensure_timeout(meter, 2 * seconds + 2.0)
        self.averaging_s = seconds

    def read_W(self, *, state=None) -> np.ndarray:
        """Power at every row's meter channel (rows,), W. ``state``: anything that identifies the bench state
        (inputs, controls); a changed state with bit-identical nonzero readings raises InstrumentError."""
        out = np.zeros(self.config.rows)
        for meter, rows, ids in self.meters():
            values = np.asarray(meter.read_powers_W(ids), dtype=float)
            out[rows] = check_power(values, range_dBm=self.config.range_dBm, where=meter.name)
        last, self._last = self._last, (state, out.copy())
        if last is not None and state is not None and last[0] != state:
            nonzero = out != 0
            if np.any(nonzero) and np.array_equal(last[1][nonzero], out[nonzero]):
                raise InstrumentError(
                    "stale reading: the bench changed but every power meter channel returned "
                    f"exactly its previous value ({out.tolist()} W); is the meter re-triggered?"
                )
        return out

    # ------------------------------------------------------------------ logging
    def arm_logging(self, points: int, averaging_time_s: float) -> None:
        for meter, _, _ids in self.meters():
            if points > meter.max_logging_points:
                raise ValueError(f"{meter.name} logs at most {meter.max_logging_points} points; {points} requested")
        for meter, _, ids in self.meters():
            meter.arm_logging(ids, points, averaging_time_s)
        self.averaging_s = None  # logging may change hidden averaging settings: re-send before the next reading

    def logging_done(self) -> bool:
        return all(meter.logging_done(ids) for meter, _, ids in self.meters())

    def logged_W(self) -> np.ndarray:
        """Logged samples of every row (rows, points), W, over-range checked."""
        out: list = [None] * self.config.rows
        for meter, rows, ids in self.meters():
            for i, values in zip(rows, meter.logged_W(ids), strict=True):
                out[i] = check_power(values, range_dBm=self.config.range_dBm, where=f"{meter.name} row {i}")
        lengths = {len(v) for v in out}
        if len(lengths) != 1:
            raise InstrumentError(f"the rows logged different numbers of samples: {[len(v) for v in out]}")
        return np.asarray(out)

    def stop_logging(self) -> None:
        for meter, _, ids in self.meters():
            meter.stop_logging(ids)
            raise_errors(meter)
