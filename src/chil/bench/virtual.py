"""The virtual bench: the instruments of a bench file, emulated and wired to a digital twin.

``VirtualBench(config, twin)`` builds one emulator per instrument (``chil.bench.emulators``) and
wires them as the bench file says - heater channel -> ring, VOA channel and laser -> input
column, meter channel -> output row - except where a ``swap`` fault rewires two channels.
Physics comes only from the twin's chip interface (``set_controls``, ``measure``,
``read_spectrum``), so the emulated bench is as noisy as the twin.

The bench watches what chil does: every change of a heater current is checked against its
ring's limit from the bench file (``violations``: a current that rises above the limit, or the
heaters together rising above the chip's power budget) and the largest step of the current that
flows in any heater is kept (``max_step_mA``: every change counts - a setpoint, a compliance, a mode,
an output switched); ``max_current_mA`` and ``max_total_power_mW`` record the largest values ever
applied.

Fault modes (``[virtual] faults``, or ``VirtualBench(..., faults=[...])``), for tests and
rehearsals:

* ``heater-above-limit:<source>:<channel>=<mA>`` - the channel is on at that current at power-up
  (current mode, compliance at the source's maximum);
* ``voltage-mode:<source>:<channel>=<V>`` - the channel is on in voltage mode at that voltage;
* ``open-heater:<source>:<channel>`` - its heater is open (no current; compliance trips);
* ``stale-reading:<meter>`` - the meter's readings are never refreshed;
* ``drop-connection:<instrument>[:<n>]`` - the server drops the link after n messages (default 50);
* ``hang:<instrument>[:<n>]`` - after n messages (default 50) the instrument stops answering and keeps the
  link open;
* ``swap:<instrument>:<a>,<instrument>:<b>`` - channels a and b are physically swapped (miswiring);
* ``laser-locked:<laser>`` - the laser starts locked.

``VirtualBenchServer`` (``chil.bench.server``) serves it over loopback TCP.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from chil.bench.config import BenchConfig, ChannelRef
from chil.bench.emulators import EMULATORS
from chil.bench.faults import check_fault

__all__ = ["VirtualBench", "virtual_twin"]


def virtual_twin(config: BenchConfig, *, seed: int | None = None):
    """The twin named by the bench file's ``[virtual]`` table (preset, seed, params)."""
    from chil.twin import make_twin
    from chil.twin.params import parse_param
    from chil.twin.presets import preset

    v = config.virtual
    overrides = dict(parse_param(p) for p in v.get("params", []))
    overrides.setdefault("laser_power_dBm", config.reference_power_dBm)
    if np.allclose(config.insertion_loss_dB, config.insertion_loss_dB[0]):
        overrides.setdefault("insertion_loss_dB", float(config.insertion_loss_dB[0]))
    params = preset(v.get("preset", "paper-4x4"), **overrides)
    return make_twin(params, seed=int(v.get("seed", 0)) if seed is None else seed)


def _ref(text: str) -> ChannelRef:
    name, _, cid = text.partition(":")
    return ChannelRef(name, cid)


class _Responder:
    def __init__(self, bench, name):
        self.bench, self.name = bench, name

    def handle(self, message: str):
        return self.bench.handle(self.name, message)


class VirtualBench:
    """Emulated instruments of ``config`` backed by ``twin`` (a :class:`chil.twin.TwinChip`)."""

    def __init__(self, config: BenchConfig, twin, *, faults=None):
        if (twin.rows, twin.cols) != (config.rows, config.cols) or twin.batch_shape != ():
            raise ValueError(
                f"the twin is {twin.rows} x {twin.cols}; the bench file maps {config.rows} x "
                f"{config.cols} rings (and the twin must be unbatched)"
            )
        if not np.allclose(twin.channel_wavelengths_nm, config.wavelengths_nm, atol=1e-6):
            raise ValueError(
                f"bench file input wavelengths {config.wavelengths_nm.tolist()} nm differ from the "
                f"twin's channels {twin.channel_wavelengths_nm.tolist()} nm"
            )
        self.config, self.twin = config, twin
        self.faults = list(config.virtual.get("faults", [])) if faults is None else list(faults)
        for f in self.faults:
            check_fault(f, config.instruments)
        self.lock = threading.RLock()
        self.violations: list[str] = []
        self.max_current_mA = self.max_total_power_mW = self.max_step_mA = 0.0
        self.messages = 0
        self._ready = False
        self._p_applied = None
        self._heaters_dirty = True
        self._powers: tuple | None = None  # (state, rows mW, meters served): one optical state read by every meter
        self._wiring()
        limit = config.virtual.get("current_limit_mA")
        self.instruments: dict[str, Any] = {
            name: EMULATORS[spec.driver](self, spec) for name, spec in config.instruments.items()
        }
        if limit is not None:
            for o in self.outputs():
                o.range_A = min(o.range_A, float(limit) * 1e-3)
        self._apply_faults()
        self._ready = True
        self._total_mW = float(self.twin.limits.total_power(self.heater_currents_mA() ** 2))

    # ---------------------------------------------------------------------------- wiring and faults
    def _wiring(self) -> None:
        c = self.config
        swap: dict = {}
        for f in self.faults:
            if f.startswith("swap:"):
                a, b = (_ref(t) for t in f[5:].split(","))
                swap[a], swap[b] = b, a
        self.ring_of = {swap.get(r, r): (i, j) for i, row in enumerate(c.heater_refs) for j, r in enumerate(row)}
        self.row_of = {swap.get(r, r): i for i, r in enumerate(c.row_refs)}
        self.open_heaters = {_ref(f.split(":", 1)[1]) for f in self.faults if f.startswith("open-heater:")}
        self.drops: dict[str, int] = {}
        self.hangs: dict[str, int] = {}
        for f in self.faults:
            if f.startswith(("drop-connection:", "hang:")):
                parts = f.split(":")
                (self.drops if f.startswith("drop") else self.hangs)[parts[1]] = int(parts[2]) if len(parts) > 2 else 50

    def _apply_faults(self) -> None:
        for f in self.faults:
            kind, _, arg = f.partition(":")
            if kind == "heater-above-limit":
                target, _, mA = arg.partition("=")
                o = self._output(_ref(target))
                if float(mA) * 1e-3 > o.range_A * (1 + 1e-9):
                    raise ValueError(f"fault {f!r}: {target} cannot carry {mA} mA (range {o.range_A * 1e3:g} mA)")
                o.mode, o.on, o.comp_V, o.set_A = "CURR", True, o.max_V, float(mA) * 1e-3
            elif kind == "voltage-mode":
                target, _, volts = arg.partition("=")
                o = self._output(_ref(target))
                o.mode, o.on, o.set_V, o.comp_A = "VOLT", True, float(volts), o.range_A
            elif kind == "stale-reading":
                self.instruments[arg].stale = True
            elif kind == "laser-locked":
                self.instruments[arg].locked = True

    def _output(self, ref: ChannelRef):
        em = self.instruments[ref.instrument]
        return em.outputs[ref.id] if hasattr(em, "outputs") else em.output

    def outputs(self):
        for em in self.instruments.values():
            if hasattr(em, "outputs"):
                yield from em.outputs.values()
            elif hasattr(em, "output"):
                yield em.output

    def load_ohm(self, name: str, id: str) -> float:
        """Heater load of a source channel (ohm): its ring's heater, inf if open, NaN if unconnected."""
        ref = ChannelRef(name, str(id))
        ring = self.ring_of.get(ref)
        if ring is None:
            return float("nan")
        return float("inf") if ref in self.open_heaters else float(self.twin.limits.heater_resistance_ohm[ring])

    # ---------------------------------------------------------------------------- messages
    def handle(self, name: str, message: str):
        with self.lock:
            self.messages += 1
            return self.instruments[name].handle(message)

    def responder(self, name: str) -> _Responder:
        """Object with ``handle(message)`` for :class:`chil.bench.link.adapters.EmulatorAdapter`."""
        if name not in self.instruments:
            raise ValueError(f"no instrument {name!r} on this bench")
        return _Responder(self, name)

    def violation(self, text: str) -> None:
        self.violations.append(text)

    # ---------------------------------------------------------------------------- heaters
    def heater_currents_mA(self) -> np.ndarray:
        """Current flowing in every ring's heater (rows, cols), mA."""
        i = np.zeros((self.config.rows, self.config.cols))
        for ref, ring in self.ring_of.items():
            i[ring] = self._output(ref).actual_A() * 1e3
        return i

    def output_changed(self, output, old_A: float, old_on: bool, *, setpoint: bool = False) -> None:
        """A source output changed: check its ring's limit and the step of the current that flows (whatever
        changed: setpoint, compliance, mode or output), then the bank's totals."""
        if not getattr(self, "_ready", False):
            return
        new_mA, old_mA = output.actual_A() * 1e3, old_A * 1e3
        ring = self.ring_of.get(ChannelRef(output.name, output.id))
        if ring is not None:
            limit = float(self.config.i_max_mA[ring])
            if abs(new_mA) > limit * (1 + 1e-9) and abs(new_mA) > abs(old_mA) + 1e-9:
                self.violation(
                    f"{output.name}:{output.id} (ring {ring}): {new_mA:.4g} mA, above its limit {limit:.4g} mA"
                )
            self.max_step_mA = max(self.max_step_mA, abs(new_mA - old_mA))
        self._heaters_dirty = True
        self.heaters_changed()

    def heaters_changed(self) -> None:
        i = self.heater_currents_mA()
        total = float(self.twin.limits.total_power(i**2))
        self.max_current_mA = max(self.max_current_mA, float(np.max(np.abs(i))))
        self.max_total_power_mW = max(self.max_total_power_mW, total)
        if total > self.config.total_power_mW * (1 + 1e-9) and total > self._total_mW * (1 + 1e-12):
            self.violation(f"heaters dissipate {total:.4g} mW, above the budget {self.config.total_power_mW:.4g} mW")
        self._total_mW = total

    def _apply_heaters(self) -> None:
        if not self._heaters_dirty:
            return
        self._heaters_dirty = False
        p = self.twin.limits.clip(self.heater_currents_mA() ** 2)
        if self._p_applied is None or not np.array_equal(p, self._p_applied):
            self.twin.set_controls(p)
            self._p_applied = p

    # ---------------------------------------------------------------------------- optics
    def n_average(self, averaging_time_s: float) -> int:
        """Twin readings averaged by one meter reading of ``averaging_time_s``."""
        return max(1, int(round(averaging_time_s / self.twin.params.integration_time_s)))

    def laser_changed(self, name: str, tuned: bool = False) -> None:
        """A laser's output or wavelength changed; a set wavelength retunes the twin's channel if it can."""
        if not getattr(self, "_ready", False) or not tuned:
            return
        setter = getattr(self.twin, "set_channel_wavelengths", None)
        wl = np.array([self.instruments[i.laser].wl_m * 1e9 for i in self.config.inputs])
        tuning = getattr(self.twin, "laser_tuning", None)
        if setter is None or tuning is None or np.allclose(wl, self.twin.channel_wavelengths_nm, atol=1e-6):
            return
        if np.all(np.diff(wl) > 0) and np.all(wl >= tuning.min_nm - 1e-9) and np.all(wl <= tuning.max_nm + 1e-9):
            setter(wl)

    def _inputs(self):
        """Relative power x_j of every input at the chip, whether it sits on its channel, its wavelength."""
        cols = self.config.cols
        x, on_grid, wl = np.zeros(cols), np.ones(cols, dtype=bool), np.zeros(cols)
        for j, inp in enumerate(self.config.inputs):
            laser, voa = self.instruments[inp.laser], self.instruments[inp.voa]
            if laser.on:
                rel = 10 ** ((laser.power_dBm - self.twin.params.laser_power_dBm) / 10)
                x[j] = rel * voa.transmission(inp.voa_channel)
            wl[j] = laser.wl_m * 1e9
            on_grid[j] = abs(wl[j] - self.twin.channel_wavelengths_nm[j]) < 1e-3
        return x, on_grid, wl

    def _row_powers_mW(self, x, on_grid, wl, n_avg) -> np.ndarray:
        self._apply_heaters()
        p_ch = self.twin.params.channel_power_mW
        y = np.zeros(self.config.rows)
        xg = np.where(on_grid, x, 0.0)
        if np.any(xg > 0):
            scale = max(1.0, float(xg.max()))
            y = y + self.twin.measure(xg / scale, n_average=n_avg) * scale * p_ch
        for j in np.nonzero((x > 0) & ~on_grid)[0]:  # a lit laser off its channel: through-port transmission
            y = y + np.array([self.twin.read_spectrum(i, [wl[j]])[0] for i in range(self.config.rows)]) * x[j] * p_ch
        return y

    def meter_powers_W(self, meter: str, n_avg: int) -> dict:
        """Power at every wired channel of ``meter``: channel id -> W."""
        refs = [(r, i) for r, i in self.row_of.items() if r.instrument == meter]
        if not refs:
            return {}
        x, on_grid, wl = self._inputs()
        self._apply_heaters()
        state = (np.asarray(self._p_applied).tobytes(), x.tobytes(), wl.tobytes(), n_avg)
        if self._powers is not None and self._powers[0] == state and meter not in self._powers[2]:
            y = self._powers[1]  # the other meters read the same light at the same moment
            self._powers[2].add(meter)
        else:
            y = self._row_powers_mW(x, on_grid, wl, n_avg) * 1e-3
            self._powers = (state, y, {meter})
        return {r.id: float(y[i]) for r, i in refs}

    def sweep(self, laser: str, wavelengths_m: np.ndarray, *, spacing_s: float) -> None:
        """A laser sweep, one trigger per wavelength every ``spacing_s``: armed meter channels log a sample each."""
        armed = [
            (em, k, self.row_of.get(ChannelRef(em.spec.name, k)))
            for em in self.instruments.values()
            if hasattr(em, "armed")
            for k in em.armed()
        ]
        if not armed:
            return
        x, on_grid, wl = self._inputs()
        j = next((k for k, inp in enumerate(self.config.inputs) if inp.laser == laser), None)
        x_sweep = 0.0
        if j is not None:
            x_sweep, x[j] = x[j], 0.0
        others = self._row_powers_mW(x, on_grid, wl, 1) if np.any(x > 0) else np.zeros(self.config.rows)
        self._apply_heaters()
        wl_nm = np.asarray(wavelengths_m) * 1e9
        times = spacing_s * np.arange(len(wl_nm))
        p_ch = self.twin.params.channel_power_mW
        for em, k, i in armed:
            if i is None:
                em.add_samples(k, np.zeros(len(wl_nm)), times)
                continue
            t = self.twin.read_spectrum(i, wl_nm) if x_sweep > 0 else np.zeros(len(wl_nm))
            em.add_samples(k, (t * x_sweep * p_ch + others[i]) * 1e-3, times)


def __getattr__(name):  # the server lives in its own module; keep the old import path working
    if name == "VirtualBenchServer":
        from chil.bench.server import VirtualBenchServer

        return VirtualBenchServer
    raise AttributeError(name)
