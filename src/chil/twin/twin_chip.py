"""The digital twin as a :class:`chil.chip.Chip`: a fabricated bank on a simulated bench.

``TwinChip`` adds to a :class:`WeightBank` what a real bench adds to a chip:
heater limits, laser-power / polarisation fluctuation and detector noise on every
reading, optional averaging, an ambient-temperature profile with random wander,
tunable channel lasers (``laser_tuning``, ``set_channel_wavelengths``: the bank is then
evaluated at the new channel wavelengths), and a bench clock that charges settle time per
heater update, integration time per reading, sweep time per spectrum sweep (one row per
sweep, as ASE + OSA, or ``spectrum_rows_per_sweep`` rows at once, as a swept laser with a
multiport meter) and settle time per laser retuning. ``measure_sequence`` takes the readings of many
control settings in one call (a tiled matrix product), with the numbers of the calls one by one.

Only the experiment layer may call the ``true_*`` methods (noise-free weights for
"true bits"); controllers see the chip through the :class:`Chip` interface only.
"""

from __future__ import annotations

import math

import numpy as np

from chil.chip import Chip, ChipLimits, Counters, LaserTuning, check_controls, check_wavelengths
from chil.twin.ambient import ConstantTemperature
from chil.twin.bank import SERIES_MIN_RINGS, WeightBank
from chil.twin.params import BankParams

__all__ = ["TwinChip", "make_twin"]

#: Rows of the sweeps of one ``read_spectra`` evaluated together on banks of SERIES_MIN_RINGS rings and more
#: (their clock and noise are taken sweep by sweep first; the same numbers). Smaller banks: sweep by sweep.
_ROWS_PER_EVALUATION = 256


class TwinChip(Chip):
    """A simulated chip on a simulated bench.

    Parameters
    ----------
    bank : the fabricated bank (build once with ``WeightBank.fabricate``).
    rng : generator for all measurement noise and temperature wander.
    batch : number of independent trials run in lock-step on copies of this chip, or None.
    ambient : temperature profile (object with ``offset_K(t_s)``); default: constant
        ``params.ambient_offset_K``.
    """

    def __init__(self, bank: WeightBank, rng: np.random.Generator, *, batch: int | None = None, ambient=None):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator, e.g. numpy.random.default_rng(seed)")
        self.bank = bank
        self.params: BankParams = bank.params
        self.rng = rng
        self.rows, self.cols = bank.shape
        self.batch_shape = () if batch is None else (int(batch),)
        self.channel_wavelengths_nm = bank.channel_nm.copy()
        p = self.params
        self.limits = ChipLimits(
            p_max_mA2=np.full(bank.shape, p.p_max_mA2),
            heater_resistance_ohm=np.full(bank.shape, p.heater_resistance_ohm),
            total_power_mW=p.total_power_budget_mW,
        )
        self.ambient = ambient if ambient is not None else ConstantTemperature(p.ambient_offset_K)
        self.counters = Counters()
        self._p = np.zeros(self.control_shape)
        self._wander_K = np.zeros(self.batch_shape)
        self._wander_time_s = 0.0
        self.faults: list = []  # fault injectors (chil.twin.faults), applied in order; hooks are optional

    # ------------------------------------------------------------------ clock and temperature
    @property
    def time_s(self) -> float:
        """Lab time elapsed (s)."""
        return self.counters.lab_time_s

    def advance(self, dt_s: float) -> None:
        """Advance the bench clock by ``dt_s`` seconds (idle time, e.g. between experiments)."""
        if dt_s < 0:
            raise ValueError(f"dt_s must be >= 0 s, got {dt_s}")
        self.counters.lab_time_s += dt_s

    def wait(self, seconds: float) -> None:
        """The twin's lab time passes at once (:meth:`advance`)."""
        self.advance(seconds)

    def start_clock_at(self, t_s: float) -> None:
        """Start this (fresh) bench's clock at ``t_s`` (s), e.g. a trial bench continuing the
        characterisation bench's time; the temperature wander starts there, from zero."""
        if self.counters.lab_time_s != 0.0:
            raise ValueError("start_clock_at is for a fresh chip whose clock has not run yet")
        self.counters.lab_time_s = float(t_s)
        self._wander_time_s = float(t_s)

    def delta_T_K(self) -> np.ndarray:
        """Chip temperature offset from the reference (K) at the current lab time, per trial."""
        t = self.counters.lab_time_s
        dt = t - self._wander_time_s
        sigma = self.params.ambient_wander_K_per_sqrt_s
        if dt > 0 and sigma > 0:
            self._wander_K = self._wander_K + sigma * math.sqrt(dt) * self.rng.standard_normal(self.batch_shape)
        self._wander_time_s = t
        return self._fault_hook("temperature_K", np.asarray(self.ambient.offset_K(t), dtype=float) + self._wander_K, t)

    def _fault_hook(self, name, value, *args):
        """Pass ``value`` through the optional hook ``name`` of every injected fault, in order."""
        for fault in self.faults:
            hook = getattr(fault, name, None)
            if hook is not None:
                value = hook(value, *args)
        return value

    def _before_reading(self) -> None:
        for fault in self.faults:
            hook = getattr(fault, "before_reading", None)
            if hook is not None:
                hook(self.counters.lab_time_s)

    # ------------------------------------------------------------------ Chip interface
    def set_controls(self, p_mA2) -> None:
        p = check_controls(p_mA2, shape=self.control_shape, limits=self.limits)
        self._p = p.copy()
        self.counters.control_updates += 1
        self.counters.lab_time_s += self.params.settle_time_s

    def controls(self) -> np.ndarray:
        return self._p.copy()

    def applied_controls(self) -> np.ndarray:
        """What the heaters really dissipate (differs from ``controls`` only under injected faults)."""
        p = self._p
        for fault in self.faults:
            p = fault.heater(p)
        return p

    def _check_input(self, x):
        x = np.asarray(x, dtype=float)
        if x.shape not in ((self.cols,), self.batch_shape + (self.cols,)):
            raise ValueError(f"input vector has shape {x.shape}; expected ({self.cols},) relative channel powers")
        if not (x.min() >= 0 and x.max() <= 1):  # NaN fails both comparisons
            raise ValueError("input powers must be finite relative powers in [0, 1] per channel")
        return x

    def _lit_weights(self, p_mA2, delta_T_K, x_lit) -> tuple[np.ndarray, np.ndarray]:
        """(lit channel indices, weights (..., m, n)) of the channels lit in ``x_lit``: a dark channel adds
        nothing to a reading, so only the lit columns are evaluated (one of n for an identity input; the
        dark columns are 0)."""
        lit = x_lit != 0
        lit = (lit if lit.ndim == 1 else np.logical_or.reduce(lit.reshape(-1, self.cols), axis=0)).nonzero()[0]
        heat = self.bank.crosstalk_heat(p_mA2)
        if lit.size == self.cols:
            return lit, self.bank.weights_from_heat(heat, delta_T_K)
        w = np.zeros(np.broadcast_shapes(heat.shape, np.shape(delta_T_K) + (1, 1)))
        if lit.size:
            w[..., lit] = self.bank.weights_from_heat(heat, delta_T_K, channels=lit)
        return lit, w

    def _noisy_reading(self, lit, w, x_lit, n_avg: int) -> np.ndarray:
        """Detected powers (mW) of one reading: every lit channel fluctuates independently at every row
        (laser power + polarisation at the row's input coupler), then the power meter's additive noise;
        draws (*batch, m, n) then (*batch, m) normals from ``rng``."""
        p = self.params
        shape = self.batch_shape + (self.rows, self.cols)
        scale = p.relative_power_noise / math.sqrt(n_avg)
        z = self.rng.standard_normal(shape)
        if lit.size == 1 and not np.signbit(x_lit).any():
            # one lit channel: the sum over channels adds +0.0 for every dark one, so it is that channel's term
            j = int(lit[0])
            y_mW = p.channel_power_mW * (w[..., j] * (1.0 + scale * z[..., j]) * x_lit[..., None, j])
        else:
            y_mW = p.channel_power_mW * np.add.reduce(w * (1.0 + scale * z) * x_lit[..., None, :], axis=-1)
        return y_mW + p.detector_noise_mW / math.sqrt(n_avg) * self.rng.standard_normal(y_mW.shape)

    def measure(self, x, *, n_average: int | None = None) -> np.ndarray:
        x = self._check_input(x)
        n_avg = self.params.n_average if n_average is None else int(n_average)
        if n_avg < 1:
            raise ValueError(f"n_average must be >= 1, got {n_average}")
        self._before_reading()
        p_applied, dT = self.applied_controls(), self.delta_T_K()
        p = self.params
        x_lit = np.asarray(self._fault_hook("light", x, self.counters.lab_time_s))  # what reaches the chip
        y_mW = self._noisy_reading(*self._lit_weights(p_applied, dT, x_lit), x_lit, n_avg)
        for fault in self.faults:
            y_mW = fault.reading(y_mW, x)
        self.counters.readings += 1
        self.counters.raw_readings += n_avg
        self.counters.lab_time_s += p.integration_time_s * n_avg
        return y_mW / p.channel_power_mW

    def measure_sequence(self, p_mA2, x, *, n_average=None, take=None, apply=None) -> np.ndarray:
        """Readings at K control settings in one call: the same numbers, noise and clock as

            for k in range(K):
                if apply[k]: set_controls(p_mA2[k])
                for j in range(J):
                    if take[k, j]: y[k, j] = measure(x[k, j], n_average=n_average[j])

        p_mA2 (K, *control_shape) in mA^2; x (K, J, cols) or (K, J, *batch, cols) relative powers;
        n_average None, one count or (J,) counts; take (K, J) and apply (K,) bools (default all).
        Returns (K, J, *batch, rows); a reading not taken is 0. Every setting is checked against the
        limits before anything is applied. See :mod:`chil.twin.sequence`.
        """
        from chil.twin.sequence import measure_sequence

        return measure_sequence(self, p_mA2, x, n_average=n_average, take=take, apply=apply)

    def read_spectrum(self, row: int, wavelengths_nm) -> np.ndarray:
        if not 0 <= int(row) < self.rows:
            raise ValueError(f"row {row} out of range 0..{self.rows - 1}")
        wl = np.asarray(wavelengths_nm, dtype=float)
        self._before_reading()
        t = self.bank.through_spectrum(int(row), wl, self.applied_controls(), self.delta_T_K())
        t = t + self.params.osa_noise * self.rng.standard_normal(t.shape)
        self.counters.spectra += 1
        self.counters.lab_time_s += self.params.spectrum_time_s
        return t

    def read_spectra(self, wavelengths_nm, *, rows=None) -> np.ndarray:
        """Spectra of ``rows`` (default all): (n_rows, …, L), ``spectrum_rows_per_sweep`` rows per sweep.

        Each sweep is charged one ``spectrum_time_s`` and one count in ``counters.spectra`` and sees the
        temperature of its own time; with one row per sweep (the default, the paper's ASE + OSA) the result is
        the same as ``read_spectrum`` row by row. (The sweeps' clock and noise are taken one sweep after the
        other; the rows of sweeps at the same controls are then evaluated together, the same numbers.)
        """
        rows = list(range(self.rows)) if rows is None else [int(r) for r in rows]
        bad = [r for r in rows if not 0 <= r < self.rows]
        if bad or not rows:
            raise ValueError(f"rows {bad or rows} out of range 0..{self.rows - 1} (give at least one row)")
        wl = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float))
        per_sweep = int(self.params.spectrum_rows_per_sweep)
        out = None  # (rows, …, L): each sweep's noise first, the transmissions added as they are evaluated
        pending: list = []  # sweeps at the same applied controls, evaluated together: (first row, resonances)
        waiting, together = 0, _ROWS_PER_EVALUATION if self.bank.lambda0_nm.size >= SERIES_MIN_RINGS else 1
        heat = None  # (the applied controls, their crosstalk heating)
        for k in range(0, len(rows), per_sweep):
            self._before_reading()
            p = self.applied_controls()
            if pending and (p is not pending[0][2] or waiting >= together):
                self._add_spectra(out, rows, wl, pending)
                waiting = 0
            if heat is None or p is not heat[0]:  # X @ p once per controls, not once per sweep
                heat = (p, self.bank.crosstalk_heat(p))
            res = self.bank.resonance_from_heat(heat[1], self.delta_T_K(), rows=rows[k : k + per_sweep])  # (…, R, n)
            if out is None:
                out = np.empty((len(rows),) + res.shape[:-2] + wl.shape)
            part = out[k : k + res.shape[-2]]
            self.rng.standard_normal(out=part)  # the generator's stream in the array's order, as a fresh draw
            part *= self.params.osa_noise
            pending.append((k, res, p))
            waiting += res.shape[-2]
            self.counters.spectra += 1
            self.counters.lab_time_s += self.params.spectrum_time_s
        assert out is not None  # rows is not empty
        self._add_spectra(out, rows, wl, pending)
        return out

    def _add_spectra(self, out, rows, wl, pending: list) -> None:
        """Add the transmission of the ``pending`` sweeps' rows to their noise in ``out``, and empty the list."""
        k0 = pending[0][0]
        res = np.concatenate([r for _, r, _ in pending], axis=-2)
        t = self.bank.spectra_at(rows[k0 : k0 + res.shape[-2]], wl, res)  # (…, R, L)
        out[k0 : k0 + res.shape[-2]] += np.moveaxis(t, -2, 0)
        pending.clear()

    # ------------------------------------------------------------------ tunable lasers
    @property
    def laser_tuning(self) -> LaserTuning | None:  # type: ignore[override]
        """Tuning of the channel lasers (``laser_min_nm`` .. ``laser_max_nm`` in ``laser_step_nm``), or None."""
        p = self.params
        if not p.tunable_lasers:
            return None
        return LaserTuning(
            min_nm=np.full(self.cols, p.laser_min_nm),
            max_nm=np.full(self.cols, p.laser_max_nm),
            step_nm=p.laser_step_nm,
        )

    def set_channel_wavelengths(self, wavelengths_nm) -> None:
        """Tune channel j's laser to ``wavelengths_nm[j]`` (nm, rounded to the step); the bank is evaluated
        there from now on. Raises LimitError (nothing tuned) outside the tuning range or for fixed lasers."""
        wl = check_wavelengths(wavelengths_nm, cols=self.cols, tuning=self.laser_tuning)
        self.bank = self.bank.with_channels(wl)
        self.channel_wavelengths_nm = wl.copy()
        self.counters.lab_time_s += self.params.laser_settle_time_s

    # ------------------------------------------------------------------ twin-only ground truth
    def true_weights(self, p_mA2=None) -> np.ndarray:
        """Noise-free weights at commanded controls ``p_mA2`` (default: the controls now set) and the current
        temperature; injected heater faults act on them as on the real heaters."""
        p = self._p if p_mA2 is None else np.asarray(p_mA2, dtype=float)
        for fault in self.faults:
            p = fault.heater(p)
        return self.bank.weights(p, self.delta_T_K())


def make_twin(params: BankParams, *, seed: int = 0, batch: int | None = None, ambient=None) -> TwinChip:
    """Fabricate a bank from ``params`` with ``seed`` and put it on a simulated bench.

    The fabrication sample and the measurement noise use independent streams of the same
    seed, so the same seed always gives the same chip.
    """
    fab_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    bank = WeightBank.fabricate(params, fab_rng)
    return TwinChip(bank, noise_rng, batch=batch, ambient=ambient)
