"""The bank's heaters on their source channels: limits, ramps, checks and the safe state.

:class:`HeaterBank` maps every ring to its source channel (one or several sources), and

* ``apply_limits()`` gives every channel its ring's limit (the driver enforces it on every write);
* ``arm()`` (at connect) switches the channels to current mode with the compliance of the
  bench file, reads back what they carry and, if any is above its ring's limit, ramps every
  heater to zero from those read-backs (steps toward zero are always allowed by the limit);
* ``ramp(target)`` moves every heater in steps of at most ``ramp_step_mA`` - within a step the
  currents that fall are written before those that rise, so the total heater power between
  steps never exceeds that of the two end points;
* ``check()`` after every update: every channel's measured current must be within
  ``current_tolerance_mA`` of its setpoint and no channel may be in compliance, else a
  :class:`~chil.bench.errors.HeaterFault` naming the ring;
* ``zero()`` (the safe state) trusts only read-backs: read back every setpoint, ramp from what
  is there to zero, read back again and raise unless every heater is at zero.
"""

from __future__ import annotations

import math

import numpy as np

from chil.bench.drivers.heater import raise_errors
from chil.bench.errors import HeaterFault, InstrumentError

__all__ = ["HeaterBank"]


class HeaterBank:
    """Heaters of ``config`` on the connected ``instruments`` (name -> driver)."""

    def __init__(self, config, instruments: dict, *, sleep, events: list):
        self.config, self.instruments, self._sleep, self.events = config, instruments, sleep, events
        self.shape = (config.rows, config.cols)
        self.groups: dict[str, tuple[list, list]] = {}
        for i, row in enumerate(config.heater_refs):
            for j, ref in enumerate(row):
                ks, ids = self.groups.setdefault(ref.instrument, ([], []))
                ks.append(i * config.cols + j)
                ids.append(ref.id)
        self.i_mA = np.zeros(self.shape)

    def channel(self, ring):
        ref = self.config.heater_refs[ring[0]][ring[1]]
        return self.instruments[ref.instrument].heater(ref.id)

    def rings(self):
        return [(i, j) for i in range(self.shape[0]) for j in range(self.shape[1])]

    def apply_limits(self) -> None:
        """Every channel carries its ring's I_max (mA) from the bench file."""
        for ring in self.rings():
            lim = self.channel(ring).limit
            lim.limit_mA, lim.ring = float(self.config.i_max_mA[ring]), ring

    # ------------------------------------------------------------------ bulk reads
    def _gather(self, method: str, dtype=float) -> np.ndarray:
        out = np.zeros(self.shape[0] * self.shape[1], dtype=dtype)
        for name, (ks, ids) in self.groups.items():
            out[ks] = getattr(self.instruments[name], method)(ids)
        return out.reshape(self.shape)

    def read_back_mA(self) -> np.ndarray:
        """Setpoints read back from the sources (rows, cols), mA."""
        return self._gather("read_setpoints_mA")

    def measure_mA(self) -> np.ndarray:
        """Measured heater currents (rows, cols), mA."""
        return self._gather("measure_currents_mA")

    def tripped(self) -> np.ndarray:
        """Channels limited by their compliance voltage (rows, cols)."""
        return self._gather("compliance_tripped", dtype=bool)

    def check_errors(self) -> None:
        for name in self.groups:
            raise_errors(self.instruments[name])

    # ------------------------------------------------------------------ writes
    def _write(self, new_mA: np.ndarray) -> None:
        changed = [k for k in self.rings() if new_mA[k] != self.i_mA[k]]
        down = [k for k in changed if abs(new_mA[k]) < abs(self.i_mA[k])]
        up = [k for k in changed if abs(new_mA[k]) >= abs(self.i_mA[k])]
        for k in down + up:
            self.channel(k).current_mA = float(new_mA[k])
            self.i_mA[k] = new_mA[k]

    def present_mA(self) -> np.ndarray:
        """What every channel last read back or was set to through its driver, by anyone (rows, cols), mA."""
        return np.array(
            [[self.channel((i, j)).limit.present_mA for j in range(self.shape[1])] for i in range(self.shape[0])]
        )

    def ramp(self, target_mA, *, start_mA=None) -> None:
        """Ramp to ``target_mA`` from ``start_mA`` (default: what every channel's driver last read back or
        wrote), in steps of at most ``ramp_step_mA``, waiting ``ramp_dwell_s`` between steps."""
        target = np.asarray(target_mA, dtype=float)
        self.i_mA = (self.present_mA() if start_mA is None else np.asarray(start_mA, dtype=float)).copy()
        start = self.i_mA.copy()
        delta = target - start
        steps = max(1, math.ceil(float(np.max(np.abs(delta))) / self.config.ramp_step_mA - 1e-9))
        for s in range(1, steps + 1):
            self._write(target if s == steps else start + delta * (s / steps))
            if s < steps and self.config.ramp_dwell_s > 0:
                self._sleep(self.config.ramp_dwell_s)

    # ------------------------------------------------------------------ connect, check, safe state
    def arm(self) -> np.ndarray:
        """Current mode, compliance and output on for every heater channel; returns the currents found (mA).

        Heaters found above their ring's limit are ramped to zero first (from their read-backs)."""
        self.apply_limits()
        found = self.read_back_mA()  # before anything is changed: what the heaters carried
        self.events.append({"event": "heaters found", "currents_mA": found.tolist()})
        for name, (_, ids) in self.groups.items():
            self.instruments[name].arm_heaters(ids, compliance_V=self.config.compliance_V)
        self.i_mA = self.read_back_mA()
        over = np.maximum(np.abs(found), np.abs(self.i_mA)) > self.config.i_max_mA * (1 + 1e-9)
        if np.any(over):
            rings = [tuple(int(v) for v in k) for k in np.argwhere(over)]
            self.events.append(
                {
                    "event": "heaters above their limits at connect; ramping every heater to zero",
                    "rings": rings,
                    "currents_mA": found[over].tolist(),
                }
            )
            self.zero()
        self.check_errors()
        return found

    def check(self) -> None:
        """Raise HeaterFault if a measured current differs from its setpoint or a channel is in compliance."""
        measured, tripped = self.measure_mA(), self.tripped()
        tol = self.config.current_tolerance_mA + 0.01 * np.abs(self.i_mA)
        bad = tripped | (np.abs(measured - self.i_mA) > tol)
        if np.any(bad):
            k = tuple(int(v) for v in np.argwhere(bad)[0])
            ref = self.config.heater_refs[k[0]][k[1]]
            why = "is in compliance (open or high-resistance heater?)" if tripped[k] else "does not carry its setpoint"
            raise HeaterFault(
                f"heater of ring {k} on {ref} {why}: set {self.i_mA[k]:.4g} mA, measured "
                f"{measured[k]:.4g} mA (tolerance {tol[k]:.3g} mA); check its wiring",
                ring=k,
                channel=str(ref),
                set_mA=self.i_mA[k],
                measured_mA=measured[k],
                tripped=bool(tripped[k]),
            )

    def zero(self) -> np.ndarray:
        """Safe state: read back, ramp from there to zero, confirm by reading back; returns the read-back (mA)."""
        try:
            start = self.read_back_mA()
        except Exception as e:  # the source may still accept writes: ramp from what was last written
            self.events.append({"event": "read-back failed before the safe-state ramp", "error": repr(e)})
            start = self.i_mA.copy()
        self.ramp(np.zeros(self.shape), start_mA=start)
        after = self.read_back_mA()
        if np.any(np.abs(after) > self.config.current_tolerance_mA):
            k = tuple(int(v) for v in np.argwhere(np.abs(after) > self.config.current_tolerance_mA)[0])
            ref = self.config.heater_refs[k[0]][k[1]]
            raise InstrumentError(
                f"safe state not confirmed: heater of ring {k} on {ref} reads back {after[k]:.4g} mA "
                "after the ramp to zero"
            )
        self.i_mA = after.copy()
        return after

    def outputs_off(self) -> None:
        """Switch every heater channel's output off (``[safety] outputs_off``)."""
        for name, (_, ids) in self.groups.items():
            self.instruments[name].outputs_off(ids)
