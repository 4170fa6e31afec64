"""A second chip model, written independently of chil's twin, to check that controllers are not tuned to it.

It implements :class:`chil.chip.Chip` from scratch and differs from :mod:`chil.twin` on purpose:

* **rings**: a periodic Lorentzian through-port dip in *frequency* (resonances equally spaced in
  optical frequency, so the FSR in nm grows as lambda^2), with its own depth per ring (coupling
  spread: under- and over-coupled rings do not reach zero) -- not the add-drop formula;
* **heaters**: the shift grows slightly faster than P = I^2 (the heater's resistance rises with its
  temperature: shift = gamma H (1 + beta H), H the heat a ring receives in mA^2);
* **thermal crosstalk**: a 1 / d^2 kernel a / (1 + (d / l)^2), not an exponential plus a floor;
* **noise**: multiplicative laser noise plus a shot-like term that grows as sqrt(signal), plus a floor;
  spectra carry a smooth grating-coupler envelope and additive noise;
* **fabrication**: a per-row offset (one bus waveguide's width) plus a per-ring spread of the resonances
  (``sigma_nm``), its own channel spacing (0.8 nm) and ring resonance spacing (0.74 nm), Q and depth spread,
  a per-ring spread of the heaters' tuning efficiency (``gamma_spread_rel``) and resistance
  (``heater_ohm_spread_rel``);
* **limits**: a per-ring current limit and a total heater budget (``total_power_mW``, or
  ``power_budget_per_ring_mW`` per ring), refused before anything is written;
* **bench**: every row of a spectrum comes from one laser sweep (one count per call of
  ``read_spectra``), its own clock constants; the lasers are tunable only if asked.

Noise-free truth for tests: :meth:`IndependentChip.true_weights`. Run this file to reproduce the
finding of issue 13 on this model (``python -m tests.independent_chip``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from chil.chip import Chip, ChipLimits, Counters, LaserTuning, check_controls, check_wavelengths

__all__ = ["IndependentParams", "IndependentChip", "make_independent", "run_pipeline"]

C_NM_THZ = 299_792.458  # speed of light in nm * THz


@dataclass(frozen=True)
class IndependentParams:
    """Everything that defines an independent chip (units in the names)."""

    rows: int = 4
    cols: int = 4
    first_channel_nm: float = 1550.0
    channel_spacing_nm: float = 0.8
    ring_spacing_nm: float = 0.74  # design resonance step between columns (not the channel spacing)
    design_detuning_nm: float = -0.6  # column-0 design resonance relative to its channel
    sigma_nm: float = 0.12  # per-ring spread of cold resonances
    row_sigma_nm: float = 0.05  # per-row (bus waveguide) offset
    group_index: float = 4.3
    radius_um: float | None = None  # None: 18 um, or smaller so that one FSR spans 1.3 x the channel band
    q_loaded: float = 9000.0
    q_spread_rel: float = 0.08
    depth_min: float = 0.955  # dip depths drawn uniformly in [depth_min, depth_max] (extinction 13-23 dB)
    depth_max: float = 0.995
    gamma_nm_per_mA2: float = 0.022
    gamma_spread_rel: float = 0.04
    beta_per_mA2: float = 1e-3  # heater nonlinearity
    pitch_x_um: float = 45.0
    pitch_y_um: float = 70.0
    crosstalk_a: float = 0.04
    crosstalk_length_um: float = 35.0
    dlambda_dT_nm_per_K: float = 0.075
    temperature_offset_K: float = 0.0
    noise_multiplicative: float = 0.0012
    noise_shot: float = 0.0012  # rms of the shot-like term at full transmission (normalised units)
    noise_floor: float = 1e-5
    spectrum_noise: float = 1.5e-3
    i_max_mA: float = 10.0
    heater_ohm: float = 400.0
    heater_ohm_spread_rel: float = 0.0  # per-ring spread of heater resistance (the budget counts R I^2 per ring)
    power_budget_per_ring_mW: float = 50.0
    total_power_mW: float | None = None  # the bank's total heater budget; None: power_budget_per_ring_mW x rings
    tunable: bool = False
    laser_min_nm: float = 1500.0
    laser_max_nm: float = 1600.0
    laser_step_nm: float = 0.001
    settle_s: float = 0.02
    reading_s: float = 0.002
    sweep_s: float = 1.0
    laser_s: float = 2.0

    @property
    def ring_radius_um(self) -> float:
        if self.radius_um is not None:
            return float(self.radius_um)
        fsr_needed_nm = 1.3 * self.channel_spacing_nm * self.cols
        return min(18.0, self.first_channel_nm**2 / (self.group_index * 2 * np.pi * 1e3 * fsr_needed_nm))

    def with_(self, **kw) -> IndependentParams:
        return dataclasses.replace(self, **kw)


def _kernel(d_um, a, length_um):
    return a / (1.0 + (np.asarray(d_um) / length_um) ** 2)


@dataclass(frozen=True, eq=False)
class _Fab:
    """One fabricated die: per-ring arrays (rows, cols) and the crosstalk matrix (N, N)."""

    lambda0_nm: np.ndarray
    fsr_thz: np.ndarray
    fwhm_thz: np.ndarray
    depth: np.ndarray
    gamma: np.ndarray
    xt: np.ndarray
    heater_ohm: np.ndarray

    @classmethod
    def draw(cls, p: IndependentParams, rng: np.random.Generator) -> _Fab:
        m, n = p.rows, p.cols
        ch0 = p.first_channel_nm
        design = ch0 + p.design_detuning_nm + p.ring_spacing_nm * np.arange(n)[None, :]
        lam0 = design + p.row_sigma_nm * rng.standard_normal((m, 1)) + p.sigma_nm * rng.standard_normal((m, n))
        nu0 = C_NM_THZ / lam0
        fsr = C_NM_THZ / (p.group_index * 2 * np.pi * p.ring_radius_um * 1e3)  # THz, equal spacing in frequency
        q = p.q_loaded * (1 + p.q_spread_rel * rng.standard_normal((m, n)))
        depth = rng.uniform(p.depth_min, p.depth_max, (m, n))
        gamma = p.gamma_nm_per_mA2 * (1 + p.gamma_spread_rel * rng.standard_normal((m, n)))
        ii, jj = np.meshgrid(np.arange(m), np.arange(n), indexing="ij")
        pos = np.stack([jj.ravel() * p.pitch_x_um, ii.ravel() * p.pitch_y_um], -1)
        d = np.sqrt(np.sum((pos[:, None] - pos[None]) ** 2, -1))
        xt = _kernel(d, p.crosstalk_a, p.crosstalk_length_um)
        np.fill_diagonal(xt, 1.0)
        ohm = p.heater_ohm * np.ones((m, n))
        if p.heater_ohm_spread_rel > 0:  # drawn last: chips of the default parameters stay the same
            ohm = ohm * (1 + p.heater_ohm_spread_rel * rng.standard_normal((m, n)))
        return cls(lam0, np.full((m, n), fsr), nu0 / q, depth, gamma, xt, ohm)


class IndependentChip(Chip):
    """An independent ring-bank model behind the chip interface (see the module docstring)."""

    def __init__(
        self,
        params: IndependentParams,
        *,
        seed: int = 0,
        batch: int | None = None,
        fab: _Fab | None = None,
        channels_nm=None,
    ):
        self.params = p = params
        fab_ss, noise_ss = np.random.SeedSequence([seed, 4242]).spawn(2)
        self.fab = fab if fab is not None else _Fab.draw(p, np.random.default_rng(fab_ss))
        self.rng = np.random.default_rng(noise_ss if batch is None else [seed, 4243, batch])
        self.rows, self.cols = p.rows, p.cols
        self.batch_shape = () if batch is None else (int(batch),)
        nominal = p.first_channel_nm + p.channel_spacing_nm * np.arange(p.cols)
        self.channel_wavelengths_nm = np.array(nominal if channels_nm is None else channels_nm, dtype=float)
        n = p.rows * p.cols
        self.limits = ChipLimits(
            p_max_mA2=np.full((p.rows, p.cols), p.i_max_mA**2),
            heater_resistance_ohm=self.fab.heater_ohm.copy(),
            total_power_mW=p.power_budget_per_ring_mW * n if p.total_power_mW is None else float(p.total_power_mW),
        )
        self.counters = Counters()
        self._p = np.zeros(self.control_shape)

    def for_trials(self, batch: int, *, seed: int) -> IndependentChip:
        """A batched copy (same die, same channels, controls as now) with independent noise per trial."""
        other = IndependentChip(
            self.params, seed=seed, batch=batch, fab=self.fab, channels_nm=self.channel_wavelengths_nm
        )
        other.counters.lab_time_s = self.counters.lab_time_s
        other.set_controls(np.broadcast_to(self._p if self._p.ndim == 2 else self._p[0], other.control_shape))
        return other

    # ---------------------------------------------------------------- physics
    def resonances_nm(self, p_mA2) -> np.ndarray:
        p = np.asarray(p_mA2, dtype=float)
        m, n = self.rows, self.cols
        heat = (p.reshape(p.shape[:-2] + (m * n,)) @ self.fab.xt.T).reshape(p.shape)
        f, q = self.fab, self.params
        warm = q.dlambda_dT_nm_per_K * q.temperature_offset_K
        return f.lambda0_nm + warm + f.gamma * heat * (1 + q.beta_per_mA2 * heat)

    def _transmission(self, wl_nm, res_nm, rows=slice(None)) -> np.ndarray:
        """Per-ring transmission (..., rows, ring, L) at wavelengths ``wl_nm`` (L,)."""
        f = self.fab
        nu = C_NM_THZ / np.asarray(wl_nm, dtype=float)
        nu_r = C_NM_THZ / res_nm[..., rows, :, None]
        fsr, fwhm, depth = (x[rows, :, None] for x in (f.fsr_thz, f.fwhm_thz, f.depth))
        s = (2 * fsr / (np.pi * fwhm)) * np.sin(np.pi * (nu - nu_r) / fsr)
        return 1.0 - depth / (1.0 + s**2)

    def true_weights(self, p_mA2=None) -> np.ndarray:
        """Noise-free weight matrix (..., rows, cols) at ``p_mA2`` (default: the controls now set)."""
        res = self.resonances_nm(self._p if p_mA2 is None else p_mA2)
        return np.prod(self._transmission(self.channel_wavelengths_nm, res), axis=-2)

    # ---------------------------------------------------------------- Chip interface
    def set_controls(self, p_mA2) -> None:
        self._p = check_controls(p_mA2, shape=self.control_shape, limits=self.limits).copy()
        self.counters.control_updates += 1
        self.counters.lab_time_s += self.params.settle_s

    def controls(self) -> np.ndarray:
        return self._p.copy()

    def measure(self, x, *, n_average: int | None = None) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape not in ((self.cols,), self.batch_shape + (self.cols,)) or np.any((x < 0) | (x > 1)):
            raise ValueError(f"input must be ({self.cols},) relative powers in [0, 1]")
        k = 1 if n_average is None else int(n_average)
        if k < 1:
            raise ValueError("n_average must be >= 1")
        p, rng = self.params, self.rng
        w = self.true_weights()
        lit = w * x[..., None, :] * (1 + p.noise_multiplicative / np.sqrt(k) * rng.standard_normal(w.shape))
        y = np.sum(lit, axis=-1)
        y = y + (
            p.noise_shot * np.sqrt(np.maximum(y, 0.0)) * rng.standard_normal(y.shape)
            + p.noise_floor * rng.standard_normal(y.shape)
        ) / np.sqrt(k)
        self.counters.readings += 1
        self.counters.raw_readings += k
        self.counters.lab_time_s += p.reading_s * k
        return y

    def _spectra(self, rows, wl) -> np.ndarray:
        res = self.resonances_nm(self._p)
        t = np.prod(self._transmission(wl, res, rows), axis=-2)  # (..., R, L)
        span = max(float(np.ptp(wl)), 1.0)
        envelope = 1.0 - 0.03 * ((wl - np.mean(wl)) / span) ** 2 * 4
        t = np.moveaxis(t * envelope, -2, 0)
        return t + self.params.spectrum_noise * self.rng.standard_normal(t.shape)

    def read_spectrum(self, row: int, wavelengths_nm) -> np.ndarray:
        return self.read_spectra(wavelengths_nm, rows=[row])[0]

    def read_spectra(self, wavelengths_nm, *, rows=None) -> np.ndarray:
        rows = list(range(self.rows)) if rows is None else [int(r) for r in rows]
        if not rows or any(not 0 <= r < self.rows for r in rows):
            raise ValueError(f"rows must be in 0..{self.rows - 1}")
        out = self._spectra(rows, np.asarray(wavelengths_nm, dtype=float))
        self.counters.spectra += 1  # one laser sweep, every row's meter channel at once
        self.counters.lab_time_s += self.params.sweep_s
        return out

    @property
    def laser_tuning(self) -> LaserTuning | None:  # type: ignore[override]
        p = self.params
        if not p.tunable:
            return None
        return LaserTuning(np.full(self.cols, p.laser_min_nm), np.full(self.cols, p.laser_max_nm), p.laser_step_nm)

    def set_channel_wavelengths(self, wavelengths_nm) -> None:
        self.channel_wavelengths_nm = check_wavelengths(wavelengths_nm, cols=self.cols, tuning=self.laser_tuning)
        self.counters.lab_time_s += self.params.laser_s


def make_independent(rows: int = 4, cols: int = 4, *, seed: int = 0, **overrides) -> IndependentChip:
    """An independent chip of ``rows`` x ``cols`` rings, fabricated with ``seed``."""
    return IndependentChip(IndependentParams(rows=rows, cols=cols).with_(**overrides), seed=seed)


def run_pipeline(chip, *, plan: bool, trials: int = 6, seed: int = 0) -> dict:
    """One-ring model -> (ring identification + channel plan) -> initialisation -> default programming.

    ``plan=False`` is the pipeline without bring-up (dips assigned to rings by order, lasers as they
    are); ``plan=True`` is :func:`chil.control.bringup.bring_up.bring_up`. ``chip`` needs ``for_trials`` (this
    model) or is a twin. Returns true bits pooled over ``trials`` random targets, the plan (or None),
    the initialisation and the method.
    """
    from chil import prepare
    from chil.control import DEFAULT_METHOD
    from chil.experiments.targets import random_targets
    from chil.metrics import bit_precision

    prep = prepare(chip, bringup="auto" if plan else "none")  # what `chil program --plan auto|none` runs
    init, the_plan = prep.init, prep.plan
    targets = random_targets(np.random.default_rng([seed, 2]), (trials, chip.rows, chip.cols))
    if hasattr(chip, "for_trials"):
        trial = chip.for_trials(trials, seed=seed + 1)
    else:
        from chil.twin import TwinChip

        trial = TwinChip(chip.bank, np.random.default_rng([seed, 3]), batch=trials)
        trial.set_controls(np.broadcast_to(init.p_mA2, trial.control_shape))
    res = prep.on(trial).program(targets, target_bits=9.0)
    true_bits = float(bit_precision(trial.true_weights(res.p_mA2), targets, axis=None))
    return {
        "true_bits": true_bits,
        "bits": res.bits,
        "plan": the_plan,
        "init": init,
        "method": DEFAULT_METHOD,
        "result": res,
    }


if __name__ == "__main__":  # the finding of issue 13 on this model, with and without bring-up
    import sys

    sigma = float(sys.argv[1]) if len(sys.argv) > 1 else 0.4
    lines = []
    for seed in range(8):
        chip_args = dict(rows=4, cols=4, seed=seed, sigma_nm=sigma, tunable=True)
        plain = run_pipeline(make_independent(**chip_args), plan=False, seed=seed)["true_bits"]
        planned = run_pipeline(make_independent(**chip_args), plan=True, seed=seed)
        bad = planned["plan"].unreachable_rings()
        lines.append(
            (
                plain,
                planned["true_bits"],
                f"seed {seed}: without bring-up {plain:5.2f} true bits; "
                f"identified + planned {planned['true_bits']:5.2f} (rings the plan rules out: {bad or 'none'})",
            )
        )
    text = [t for _, _, t in lines]
    from chil.control import DEFAULT_METHOD

    plain_med, plan_med = np.median([a for a, _, _ in lines]), np.median([b for _, b, _ in lines])
    text.append(
        f"sigma = {sigma} nm, 8 chips, method {DEFAULT_METHOD}: median {plain_med:.2f} true bits without "
        f"bring-up, {plan_med:.2f} with it; {sum(a >= 9 for a, _, _ in lines)} / 8 and "
        f"{sum(b >= 9 for _, b, _ in lines)} / 8 chips reach 9 bits"
    )
    print("\n".join(text))
    if len(sys.argv) > 2:  # write the record the docs cite
        from chil.files import atomic_write_text

        atomic_write_text(
            sys.argv[2], f"python -m tests.independent_chip {sigma} {sys.argv[2]}\n" + "\n".join(text) + "\n"
        )
