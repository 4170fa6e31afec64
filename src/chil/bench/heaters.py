"""The bank's heaters on their source channels: limits, ramps, checks and the safe state.

:class:`HeaterBank` maps every ring to its source channel (one or several sources), and

* ``apply_limits()`` gives every channel its ring's limit (the driver enforces it on every write);
* ``arm()`` (at connect) first *measures* what every channel carries (output, mode, measured
  current - read only where the output is on - and setpoint; the "heaters found" event), then
  makes it safe without a step: a channel found on in voltage mode has its voltage stepped to 0 V
  (each step lowering the measured current by at most ``ramp_step_mA``) and is switched to current
  mode at 0 mA; a Qontrol channel is taken over in current mode at the current it carries; a
  channel on with its current or setpoint above its ring's limit is ramped to zero from its
  measured current *before* its compliance is touched. Only then are the compliance, current mode
  and output set (a current at or below the limit always fits the bench file's compliance, which
  the bench file check makes at least 1.05 I_max R);
* ``ramp(target)`` moves every heater in steps of at most ``ramp_step_mA`` - within a step the
  currents that fall are written before those that rise, so the total heater power between
  steps never exceeds that of the two end points;
* ``check()`` after every update: every channel's measured current must be within
  ``current_tolerance_mA`` of its setpoint and no channel may be in compliance, else a
  :class:`~chil.bench.errors.HeaterFault` naming the ring;
* ``zero()`` (the safe state) works source by source and trusts only read-backs: read back every
  setpoint, ramp from what is there to zero, read back again; a source that fails (a dead link, a
  refused command) is recorded and skipped, every other source is still brought to zero, then
  :class:`~chil.bench.errors.InstrumentError` names the sources that were not.
"""

from __future__ import annotations

import math

import numpy as np

from chil.bench.drivers.source import raise_errors
from chil.bench.errors import HeaterFault, InstrumentError, LinkError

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
        """The driver channel of ring (row, column)."""
        ref = self.config.heater_refs[ring[0]][ring[1]]
        return self.instruments[ref.instrument].heater(ref.id)

    def rings(self, source: str | None = None):
        """Every ring (row, column), or those on ``source``."""
        if source is None:
            return [(i, j) for i in range(self.shape[0]) for j in range(self.shape[1])]
        return [divmod(k, self.shape[1]) for k in self.groups[source][0]]

    def apply_limits(self) -> None:
        """Every channel carries its ring's I_max (mA) from the bench file."""
        for ring in self.rings():
            lim = self.channel(ring).limit
            lim.limit_mA, lim.ring = float(self.config.i_max_mA[ring]), ring

    # ------------------------------------------------------------------ bulk reads
    def _gather(self, method: str, dtype=float, sources=None) -> np.ndarray:
        out = np.zeros(self.shape[0] * self.shape[1], dtype=dtype)
        for name, (ks, ids) in self.groups.items():
            if sources is None or name in sources:
                out[ks] = getattr(self.instruments[name], method)(ids)
        return out.reshape(self.shape)

    def read_back_mA(self, sources=None) -> np.ndarray:
        """Setpoints read back from the sources (rows, cols), mA (rings of other sources: 0)."""
        return self._gather("read_setpoints_mA", sources=sources)

    def measure_mA(self) -> np.ndarray:
        """Measured heater currents (rows, cols), mA."""
        return self._gather("measure_currents_mA")

    def tripped(self) -> np.ndarray:
        """Channels limited by their compliance voltage (rows, cols)."""
        return self._gather("compliance_tripped", dtype=bool)

    def check_errors(self) -> None:
        """Every source's error queue; InstrumentError if one held an error."""
        for name in self.groups:
            raise_errors(self.instruments[name])

    # ------------------------------------------------------------------ writes
    def _write(self, new_mA: np.ndarray, rings) -> None:
        changed = [k for k in rings if new_mA[k] != self.i_mA[k]]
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

    def ramp(self, target_mA, *, start_mA=None, source: str | None = None) -> int:
        """Ramp to ``target_mA`` from ``start_mA`` (default: what every channel's driver last read back or
        wrote), in steps of at most ``ramp_step_mA``, waiting ``ramp_dwell_s`` between steps; only the rings
        of ``source`` when given. Returns the number of steps."""
        rings = self.rings(source)
        target = np.asarray(target_mA, dtype=float)
        start = (self.present_mA() if start_mA is None else np.asarray(start_mA, dtype=float)).copy()
        for k in rings:
            self.i_mA[k] = start[k]
        delta = np.array([target[k] - start[k] for k in rings] or [0.0])
        steps = max(1, math.ceil(float(np.max(np.abs(delta))) / self.config.ramp_step_mA - 1e-9))
        for s in range(1, steps + 1):
            self._write(target if s == steps else start + (target - start) * (s / steps), rings)
            if s < steps and self.config.ramp_dwell_s > 0:
                self._sleep(self.config.ramp_dwell_s)
        return steps

    # ------------------------------------------------------------------ connect, check, safe state
    def prepare(self) -> None:
        """Every source's own settings that make reading it safe (e.g. the B2900's automatic output-on off)."""
        for name in self.groups:
            self.instruments[name].prepare()

    def found(self) -> dict:
        """ring -> :class:`~chil.bench.drivers.heater.FoundState`, measured before anything is changed."""
        out = {}
        for name, (ks, ids) in self.groups.items():
            for k, state in zip(ks, self.instruments[name].found_states(ids), strict=True):
                out[divmod(k, self.shape[1])] = state
        return out

    def arm(self) -> np.ndarray:
        """Measure, make safe without a step, then current mode, compliance and output on; returns the
        currents found (measured, mA; 0 where an output was off)."""
        self.apply_limits()
        states = self.found()
        found = np.zeros(self.shape)
        for ring, st in states.items():
            found[ring] = st.measured_mA
        self.events.append(
            {
                "event": "heaters found",
                "currents_mA": found.tolist(),
                "channels": {str(self.config.heater_refs[r[0]][r[1]]): st.as_dict() for r, st in states.items()},
            }
        )
        flowing = found.copy()
        for ring, st in states.items():
            note = self.channel(ring).make_current_mode(
                st, step_mA=self.config.ramp_step_mA, dwell_s=self.config.ramp_dwell_s, sleep=self._sleep
            )
            if note is not None:
                self.events.append({"event": "heater taken over", "ring": list(ring), "detail": note})
                flowing[ring] = self.channel(ring).limit.present_mA
        limit = self.config.i_max_mA * (1 + 1e-9)
        over = np.zeros(self.shape, dtype=bool)
        for ring, st in states.items():
            on = st.on and st.mode != "voltage"
            over[ring] = on and (abs(flowing[ring]) > limit[ring] or abs(st.setpoint_mA) > limit[ring])
        if np.any(over):
            rings = [tuple(int(v) for v in k) for k in np.argwhere(over)]
            self.events.append(
                {
                    "event": "heaters above their limits at connect; ramped to zero before the compliance is set",
                    "rings": rings,
                    "currents_mA": found[over].tolist(),
                }
            )
            self.ramp(np.where(over, 0.0, flowing), start_mA=flowing)
        for name, (_, ids) in self.groups.items():
            self.instruments[name].arm_heaters(ids, compliance_V=self.config.compliance_V)
        self.i_mA = self.read_back_mA()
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

    def _zero_source(self, name: str) -> None:
        try:
            start = self.read_back_mA([name])
        except LinkError:  # no link: nothing to ramp through
            raise
        except InstrumentError as e:  # a refused read: the source may still accept writes
            self.events.append({"event": f"read-back of {name} failed before the safe-state ramp", "error": repr(e)})
            start = self.i_mA.copy()
        self.ramp(np.zeros(self.shape), start_mA=start, source=name)
        after = self.read_back_mA([name])
        rings = self.rings(name)
        bad = [k for k in rings if abs(after[k]) > self.config.current_tolerance_mA]
        if bad:
            k = bad[0]
            raise InstrumentError(
                f"safe state not confirmed: heater of ring {k} on {self.config.heater_refs[k[0]][k[1]]} reads back "
                f"{after[k]:.4g} mA after the ramp to zero"
            )
        for k in rings:
            self.i_mA[k] = after[k]

    def zero(self, *, skip=()) -> dict:
        """Safe state, source by source: read back, ramp to zero, confirm. Sources in ``skip`` are not touched.
        Returns {source: error} of the sources that failed (after trying every other); raises InstrumentError
        naming them."""
        failed: dict = {}
        for name in self.groups:
            if name in skip:
                failed[name] = InstrumentError(f"{name} was not reachable")
                continue
            try:
                self._zero_source(name)
            except Exception as e:  # this source failed: the others must still reach zero
                failed[name] = e
                self.events.append({"event": f"safe state of {name} failed", "error": repr(e)})
        if failed:
            err = InstrumentError(
                "safe state not reached on "
                + "; ".join(f"{n} ({e})" for n, e in failed.items())
                + (
                    f"; every other source ({', '.join(n for n in self.groups if n not in failed)}) is at zero"
                    if len(failed) < len(self.groups)
                    else ""
                )
            )
            err.failed = failed  # type: ignore[attr-defined]
            raise err
        return failed

    def outputs_off(self, source: str | None = None) -> None:
        """Switch every heater channel's output off (of ``source`` when given)."""
        for name, (_, ids) in self.groups.items():
            if source is None or name == source:
                self.instruments[name].outputs_off(ids)
