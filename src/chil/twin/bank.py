"""A fabricated broadcast-and-weight ring bank: built once, evaluated many times.

``WeightBank.fabricate(params, rng)`` draws one fabrication sample (resonance
offsets, tuning efficiencies, Q and dlambda/dT spreads, and the direction of the
systematic die tilt) and builds the crosstalk operator from the ring layout.
Evaluation methods are pure functions of the control powers and the temperature offset; they broadcast over any leading
batch dimensions (independent trials on copies of the same chip). What does not change between evaluations is
computed once: the per-ring constants of the through-port formula at the channel wavelengths, and the crosstalk
heating X @ p of the last controls (every reading at one setting needs it); a reading evaluates only the lit
channels, a spectrum only the swept rows (the same numbers as the whole evaluation, bit for bit).

Row i is one bus waveguide with n rings; channel j (wavelength lambda_j) passes
every ring of the row, so

    W[i, j] = prod_k T_through(lambda_j; ring (i, k)),

which includes the spectral tails of the row's other rings.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chil.physics import ring as ringphys
from chil.physics.grid_spectra import through_product_on_grid, uniform_step_nm
from chil.twin.layout import DenseCrosstalk, build_crosstalk, die_gradient_nm, ring_positions_um
from chil.twin.params import BankParams
from chil.twin.phase import rotated

__all__ = ["WeightBank", "SERIES_MIN_RINGS"]

#: Smallest bank whose readings turn the heater's cached phase by the temperature's (chil.twin.phase) and whose
#: uniform-grid spectra use chil.physics.grid_spectra: both equal to rounding; smaller banks keep the direct way.
SERIES_MIN_RINGS = 1024


@dataclass(frozen=True, eq=False)
class WeightBank:
    """One fabricated bank. Arrays have shape (rows, cols) unless noted."""

    params: BankParams
    channel_nm: np.ndarray  # (cols,) laser wavelengths
    lambda0_nm: np.ndarray  # zero-current resonance at the reference temperature
    fsr_nm: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    a: np.ndarray
    gamma_nm_per_mA2: np.ndarray
    dlambda_dT_nm_per_K: np.ndarray
    positions_um: np.ndarray  # (rows * cols, 2)
    crosstalk: Any  # has apply(p_flat) -> X @ p_flat (and .matrix for dense banks)
    # "heat": (p, X @ p) of the last evaluation; a cache, the same p always gives the same heat
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.params.rows, self.params.cols)

    @classmethod
    def fabricate(cls, params: BankParams, rng: np.random.Generator, *, crosstalk=None) -> WeightBank:
        """Draw one fabrication sample of the bank described by ``params``."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator, e.g. numpy.random.default_rng(seed)")
        p = params
        m, n = p.rows, p.cols
        channel = np.asarray(p.wavelengths_nm, dtype=float)
        radius = np.broadcast_to(np.asarray(p.radius_um, dtype=float), (m, n))
        design = (
            channel[0]
            + p.design_detuning_nm
            + ringphys.resonance_shift_from_radius_nm(
                wavelength_nm=channel[0],
                delta_radius_um=radius - radius[:, :1],
                radius_um=radius[:, :1],
                effective_index=p.effective_index,
                group_index=p.group_index,
            )
        )
        lambda0 = design + p.fab_resonance_sigma_nm * rng.standard_normal((m, n))
        fsr = ringphys.fsr_nm(wavelength_nm=lambda0, group_index=p.group_index, radius_um=radius)
        a = ringphys.round_trip_amplitude(loss_dB_per_cm=p.loss_dB_per_cm, radius_um=radius)
        q = p.q_loaded * (1.0 + p.q_spread_rel * rng.standard_normal((m, n)))
        r = ringphys.self_coupling_for_q(q_loaded=q, wavelength_nm=lambda0, fsr_nm=fsr, a=a)
        gamma = p.gamma_nm_per_mA2 * (1.0 + p.gamma_spread_rel * rng.standard_normal((m, n)))
        dldt = p.dlambda_dT_nm_per_K * (1.0 + p.dlambda_dT_spread_rel * rng.standard_normal((m, n)))
        pos = ring_positions_um(rows=m, cols=n, pitch_x_um=p.pitch_x_um, pitch_y_um=p.pitch_y_um)
        if p.fab_tilt_nm_per_mm or p.fab_bow_nm_per_mm2:  # drawn last: dies without a gradient are unchanged
            direction = float(rng.uniform(0.0, 2.0 * np.pi)) if p.fab_tilt_nm_per_mm else 0.0
            lambda0 = lambda0 + die_gradient_nm(
                positions_um=pos,
                tilt_nm_per_mm=p.fab_tilt_nm_per_mm,
                bow_nm_per_mm2=p.fab_bow_nm_per_mm2,
                direction_rad=direction,
            ).reshape(m, n)
        xt = crosstalk if crosstalk is not None else build_crosstalk(p, pos)
        return cls(
            params=p,
            channel_nm=channel,
            lambda0_nm=lambda0,
            fsr_nm=fsr,
            r1=r,
            r2=r.copy(),
            a=a,
            gamma_nm_per_mA2=gamma,
            dlambda_dT_nm_per_K=dldt,
            positions_um=pos,
            crosstalk=xt,
        )

    def sub_bank(self, rows: int, cols: int) -> WeightBank:
        """The first ``rows`` x ``cols`` rings of this fabricated bank (same sample, same layout).

        Rings outside the sub-bank are treated as absent (dark and unpowered, not modelled).
        Needs a dense crosstalk matrix (banks up to ``chil.twin.layout.DENSE_CROSSTALK_MAX_RINGS`` rings).
        """
        m, n = self.shape
        if not (1 <= rows <= m and 1 <= cols <= n):
            raise ValueError(f"sub-bank {rows} x {cols} does not fit in the {m} x {n} bank")
        keep = (np.arange(m)[:, None] * n + np.arange(cols)[None, :])[:rows].ravel()
        params = self.params.with_overrides(
            rows=rows,
            cols=cols,
            wavelengths_nm=self.params.wavelengths_nm[:cols],
            radius_um=self.params.radius_um[:cols],
        )
        cut = lambda a: np.array(a[:rows, :cols])  # noqa: E731
        return WeightBank(
            params=params,
            channel_nm=self.channel_nm[:cols].copy(),
            lambda0_nm=cut(self.lambda0_nm),
            fsr_nm=cut(self.fsr_nm),
            r1=cut(self.r1),
            r2=cut(self.r2),
            a=cut(self.a),
            gamma_nm_per_mA2=cut(self.gamma_nm_per_mA2),
            dlambda_dT_nm_per_K=cut(self.dlambda_dT_nm_per_K),
            positions_um=self.positions_um[keep].copy(),
            crosstalk=DenseCrosstalk(self.crosstalk.matrix[np.ix_(keep, keep)]),
        )

    def with_channels(self, wavelengths_nm) -> WeightBank:
        """The same fabricated bank lit at other channel wavelengths (nm, one per column): tunable lasers."""
        wl = np.array(wavelengths_nm, dtype=float)
        if wl.shape != (self.params.cols,):
            raise ValueError(f"channel wavelengths have shape {wl.shape}; the bank has {self.params.cols} columns")
        return dataclasses.replace(self, channel_nm=wl)

    # ------------------------------------------------------------------ evaluation
    def crosstalk_heat(self, p_mA2) -> np.ndarray:
        """Crosstalk heating X @ p (..., rows, cols) in mA^2 for controls (..., rows, cols); read-only.

        Every reading and spectrum sweep at the same controls needs the same X @ p: it is kept for the
        last ``p`` (compared by value) and computed again only for new controls.
        """
        p = np.asarray(p_mA2, dtype=float)
        m, n = self.shape
        if p.shape[-2:] != (m, n):
            raise ValueError(f"p_mA2 must have shape (..., {m}, {n}), got {p.shape}")
        last = self._cache.get("heat")
        if last is not None and last[0].shape == p.shape and (last[0] == p).all():
            return last[1]
        heat = self.crosstalk.apply(p.reshape(p.shape[:-2] + (m * n,))).reshape(p.shape)
        heat.flags.writeable = False
        key = p.copy()
        key.flags.writeable = False
        self._cache["heat"] = (key, heat)
        return heat

    def resonance_from_heat(self, heat, delta_T_K=0.0, *, rows=None) -> np.ndarray:
        """Resonance wavelengths (nm) for a crosstalk heating (..., rows, cols) from :meth:`crosstalk_heat`.

        ``rows``: row indices to evaluate (default all); the result then has one row per index.
        """
        dT = np.asarray(delta_T_K, dtype=float)[..., None, None]
        if rows is None:
            return self.lambda0_nm + self.dlambda_dT_nm_per_K * dT + self.gamma_nm_per_mA2 * heat
        rows = np.asarray(rows, dtype=int)
        lam0, dldt, gamma = self.lambda0_nm[rows], self.dlambda_dT_nm_per_K[rows], self.gamma_nm_per_mA2[rows]
        return lam0 + dldt * dT + gamma * heat[..., rows, :]

    def resonance_nm(self, p_mA2, delta_T_K=0.0, *, rows=None) -> np.ndarray:
        """Resonance wavelengths (..., rows, cols) for control powers (..., rows, cols) in mA^2.

        ``rows``: row indices to evaluate (default all); the result then has one row per index.
        """
        return self.resonance_from_heat(self.crosstalk_heat(p_mA2), delta_T_K, rows=rows)

    def _through(self, wavelength_nm, resonance_nm, ring_slice=(slice(None), slice(None))):
        fsr, r1, r2, a = (x[ring_slice][..., None] for x in (self.fsr_nm, self.r1, self.r2, self.a))
        phi = ringphys.round_trip_phase(wavelength_nm=wavelength_nm, resonance_nm=resonance_nm[..., None], fsr_nm=fsr)
        return ringphys.through_power(r1=r1, r2=r2, a=a, phi=phi)

    @functools.cached_property
    def _weight_constants(self):
        """Per-ring constants of the through-port formula at the channel wavelengths (computed once).

        T = (b - c cos phi) / (d - c cos phi) with phi = theta_laser - theta_res, so
        cos phi = cos theta_laser cos theta_res + sin theta_laser sin theta_res: only the
        resonance phase depends on the controls (2 N trig calls per evaluation, not N n).
        """
        x = self.r1 * self.r2 * self.a
        theta = 2.0 * np.pi * self.channel_nm / self.fsr_nm[..., None]  # (m, n_ring, n_channel)
        return (
            ((self.r2 * self.a) ** 2 + self.r1**2)[..., None],
            (2.0 * x)[..., None],
            (1.0 + x**2)[..., None],
            np.cos(theta),
            np.sin(theta),
        )

    @functools.cached_property
    def _constants_by_channel(self):
        """(b, c, d) per ring (m, n_ring) and cos, sin of the laser phases channel first (n_channel, m, n_ring)."""
        b, c, d, cos_l, sin_l = self._weight_constants
        return b[..., 0], c[..., 0], d[..., 0], np.moveaxis(cos_l, -1, 0).copy(), np.moveaxis(sin_l, -1, 0).copy()

    @functools.cached_property
    def _temperature_phase_per_K(self) -> np.ndarray:
        """d theta / dT (rad/K) of every ring: 2 pi (dlambda/dT) / FSR."""
        return 2.0 * np.pi * self.dlambda_dT_nm_per_K / self.fsr_nm

    def heater_phase(self, heat) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta, cos theta, sin theta) of the round-trip phase (rad) at dT = 0 for a crosstalk heating
        (..., rows, cols) from :meth:`crosstalk_heat`; kept for the last ``heat`` array (by identity), which
        every reading at one setting shares."""
        last = self._cache.get("phase")
        if last is not None and last[0] is heat:
            return last[1]
        theta = 2.0 * np.pi * (self.lambda0_nm + self.gamma_nm_per_mA2 * heat) / self.fsr_nm
        out = (theta, np.cos(theta), np.sin(theta))
        self._cache["phase"] = (heat, out)
        return out

    def weights_from_heat(self, heat, delta_T_K=0.0, *, channels=None, phase=None) -> np.ndarray:
        """Noise-free weights (..., rows, k) for a crosstalk heating (..., rows, cols) and temperature offsets
        ``delta_T_K`` (K, broadcast over the leading dimensions), as :meth:`weights` and every reading evaluate
        them: the heater's phase from :meth:`heater_phase` (or ``phase``, its result for these heatings) turned
        by the temperature's (:mod:`chil.twin.phase`). Equal to :meth:`weights_at` of :meth:`resonance_nm` to
        about 1e-12 (that rounds the phase, ~650 rad, to a double first). Banks of fewer than
        ``SERIES_MIN_RINGS`` rings take that evaluation itself (two trig calls are cheaper than the series there)."""
        if self.lambda0_nm.size < SERIES_MIN_RINGS:
            return self.weights_at(self.resonance_from_heat(heat, delta_T_K), channels=channels)
        theta, cos_h, sin_h = self.heater_phase(heat) if phase is None else phase
        x = self._temperature_phase_per_K * np.asarray(delta_T_K, dtype=float)[..., None, None]
        cos_r, sin_r = rotated(cos_rad=cos_h, sin_rad=sin_h, by_rad=x, theta_rad=theta)
        return self._weights_of_phase(cos_r, sin_r, channels)

    def weights_at(self, resonance_nm, *, channels=None) -> np.ndarray:
        """Noise-free weights (..., rows, k) at resonances (..., rows, cols) in nm, for the channel indices
        ``channels`` (default all k = cols); each column is exactly the one of the whole matrix.

        Small evaluations broadcast over the channels at once; larger ones take one channel at a time
        (contiguous arrays, the same operations on the same numbers).
        """
        theta_res = 2.0 * np.pi * resonance_nm / self.fsr_nm
        return self._weights_of_phase(np.cos(theta_res), np.sin(theta_res), channels)

    def _weights_of_phase(self, cos_r, sin_r, channels) -> np.ndarray:
        """:meth:`weights_at` from the cosine and sine of every ring's resonance phase."""
        chans = np.arange(self.params.cols) if channels is None else np.asarray(channels, dtype=int).ravel()
        if chans.size > 1 and cos_r.size < 1024:
            b, c, d, cos_l, sin_l = self._weight_constants
            if channels is not None:
                cos_l, sin_l = cos_l[..., chans], sin_l[..., chans]
            c_cos = c * (cos_l * cos_r[..., None] + sin_l * sin_r[..., None])
            t = (b - c_cos) / (d - c_cos)  # (..., m, n_ring, n_channel)
            return np.multiply.reduce(t, axis=-2)
        b, c, d, cos_by, sin_by = self._constants_by_channel
        out = np.empty(cos_r.shape[:-1] + (chans.size,))
        for k, j in enumerate(chans):
            c_cos = c * (cos_by[j] * cos_r + sin_by[j] * sin_r)
            out[..., k] = np.multiply.reduce((b - c_cos) / (d - c_cos), axis=-1)
        return out

    def weights(self, p_mA2, delta_T_K=0.0, *, channels=None) -> np.ndarray:
        """Noise-free weight matrix (..., rows, cols): through-port power at each channel / input.

        ``channels``: column (channel) indices to evaluate (default all); the result then has one
        column per index, (..., rows, len(channels)), each exactly as in the whole matrix.
        """
        return self.weights_from_heat(self.crosstalk_heat(p_mA2), delta_T_K, channels=channels)

    def through_spectrum(self, row: int, wavelengths_nm, p_mA2, delta_T_K=0.0) -> np.ndarray:
        """Through-port power transmission of one row over ``wavelengths_nm`` (..., L)."""
        return self.through_spectra([row], wavelengths_nm, p_mA2, delta_T_K)[..., 0, :]

    def through_spectra(self, rows, wavelengths_nm, p_mA2, delta_T_K=0.0, *, max_elements: int = 2**24) -> np.ndarray:
        """Through-port transmission of several rows over ``wavelengths_nm``: (..., len(rows), L); the resonances
        of these rows only (:meth:`spectra_at`)."""
        res = self.resonance_nm(p_mA2, delta_T_K, rows=np.atleast_1d(np.asarray(rows, dtype=int)))
        return self.spectra_at(rows, wavelengths_nm, res, max_elements=max_elements)

    def spectra_at(self, rows, wavelengths_nm, resonance_nm, *, max_elements: int = 2**24) -> np.ndarray:
        """Through-port transmission (..., len(rows), L) of ``rows`` whose rings resonate at ``resonance_nm``
        (..., len(rows), cols), nm. The product over each row's rings in chunks of rows of at most ``max_elements``
        numbers, or (``SERIES_MIN_RINGS`` rings and more, a uniform grid) by
        :func:`chil.physics.grid_spectra.through_product_on_grid`: the same to ~1e-12, about 12x faster."""
        rows = np.atleast_1d(np.asarray(rows, dtype=int))
        wl = np.asarray(wavelengths_nm, dtype=float)
        res = np.asarray(resonance_nm, dtype=float)
        grid_step = uniform_step_nm(wl) if self.lambda0_nm.size >= SERIES_MIN_RINGS else None
        if grid_step is not None:
            r1, r2, a, fsr = (x[rows] for x in (self.r1, self.r2, self.a, self.fsr_nm))
            kw: dict[str, Any] = {"start_nm": float(wl[0]), "step_nm": grid_step, "points": wl.size}
            return through_product_on_grid(r1=r1, r2=r2, a=a, resonance_nm=res, fsr_nm=fsr, **kw)
        per_row = max(1, int(np.prod(res.shape[:-2], dtype=int)) * res.shape[-1] * max(wl.size, 1))
        step = max(1, max_elements // per_row)
        parts = [
            np.prod(self._through(wl, res[..., k : k + step, :], (rows[k : k + step], slice(None))), axis=-2)
            for k in range(0, len(rows), step)
        ]
        return np.concatenate(parts, axis=-2)

    def heater_power_mW(self, p_mA2) -> np.ndarray:
        """Electrical power per heater (mW) for control powers in mA^2: R I^2."""
        return self.params.heater_resistance_ohm * np.asarray(p_mA2, dtype=float) * 1e-3
