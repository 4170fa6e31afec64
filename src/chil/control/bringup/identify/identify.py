"""Ring identification by the chip: which dip belongs to which heater (issue 13).

Assigning dips to rings by their wavelength order, or to the nearest laser, fails as soon as the
fabrication spread is comparable with the channel spacing: a ring may start blue of its
neighbour's channel, two dips may merge, a ring's resonance may sit beyond the edge of the scan
and show up one FSR away. Here the chip tells us instead, with coded heater perturbations:

1. one cold spectrum of every row (all heaters at 0) over a window wider than one FSR;
2. for each of B code bits (B ~ log2(cols) + 1, :func:`column_codes`) a direct pattern heats every ring
   whose column code has the bit set, by about three line widths, and a complementary pattern heats
   the others, by 1.3-1.8 times that -- both chosen from the cold sweep where its dips have the fewest
   neighbours that far away (:func:`choose_shifts`) -- all rows at once, so the cost is 2 B + 1
   multi-row sweeps (``chip.read_spectra``) whatever the number of rings;
3. per row and pattern, the common red shift of the unheated rings (crosstalk) and the shift of the
   heated ones are measured from the spectra themselves (cross-correlation with the cold spectrum);
4. every wavelength inside a cold dip is decoded: in each pattern the absorption is looked up where
   the ring would be if it stayed and where it would be if it moved; the larger one gives the bit.
   The code read at a wavelength names the column whose heater moves the dip there. Two rings of
   one dip (merged resonances) decode to their own columns on their own side of the dip, because
   in every pattern where only one of them moves, the other one is left alone at its own
   wavelength. Each column's code marks one region per resonance order: its cold resonance and,
   where two orders are seen, its FSR.

The confidence of a ring combines how deep its decoded dip is (relative to the other rings) with
the smallest bit margin (how clearly every pattern said moved / stayed). A dip that no heater moves
(code 0: an open heater, or a resonance of something else) is reported, not assigned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chil.chip import Chip, Counters
from chil.control.bringup.identify.binary_codes import choose_shifts, column_codes, probe_patterns
from chil.control.bringup.identify.decode import decode_rows
from chil.control.bringup.identify.ringmap_merge import IDENTIFY_BLOCK_ROWS, merge_ring_maps
from chil.control.model.lineshape import SCAN_STEP_NM, LineShape
from chil.control.model.one_ring import OneRingModel

__all__ = ["RingMap", "identify", "identification_grid", "column_codes", "probe_patterns"]


#: Largest ratio of a ring's own measured crosstalk fraction to the chip's median that is taken as real.
CROSSTALK_SPREAD = 2.5


@dataclass(frozen=True)
class RingMap:
    """Identified cold resonances of every ring (arrays (rows, cols) unless noted; nm).

    lambda0_nm : each ring's cold (all heaters off) resonance: of the orders seen, the one nearest its
        column's channel at identification time; NaN where the ring was not found.
    orders_nm : (rows, cols, K) every order of the ring seen in the window, ascending, NaN-padded.
    fsr_nm : FSR of the ring where two orders were seen, else NaN. ``fsr_estimate_nm``: median of those.
    confidence : 0..1 (see the module docstring); ``found``: lambda0 is known.
    depth : absorption (1 - transmission) at the decoded dip.
    shift_per_mA2_nm : measured red shift of a heated ring per mA^2 of its own heater beyond the common
        crosstalk shift of the row, median over rings and patterns.
    fwhm_nm : the rings' line width: ``cold_fwhm_nm``, the width of the cold dips that hold one ring each;
        the model's (in mA^2) at the measured shift per mA^2 only where the cold spectra gave none.
    ring_shift_per_mA2_nm : (rows, cols) each ring's own measured shift per mA^2 (NaN where its dip was
        shared; ``shift_per_mA2_nm`` stands in), so the plan knows each heater's reach.
    ring_crosstalk_fraction : (rows, cols) the crosstalk each isolated ring itself felt, as the fraction
        of the total P on the heated rings (rings at the die's edge feel less than central ones);
        NaN where its dip was shared (``crosstalk_fraction`` stands in).
    crosstalk_fraction : measured shift of an unheated ring per unit of the total P on the heated
        rings, divided by the model's gamma: the mean fraction of a heater's shift that reaches
        another ring (a uniform crosstalk estimate, used by the channel plan).
    unassigned_nm : per row, the cold dips that no heater moved (open heater or foreign resonance).
    """

    lambda0_nm: np.ndarray
    orders_nm: np.ndarray
    fsr_nm: np.ndarray
    fsr_estimate_nm: float
    confidence: np.ndarray
    depth: np.ndarray
    shift_per_mA2_nm: float
    crosstalk_fraction: float
    probe_mA2: float
    fwhm_nm: float
    cold_fwhm_nm: float
    ring_shift_per_mA2_nm: np.ndarray
    ring_crosstalk_fraction: np.ndarray
    channel_wavelengths_nm: np.ndarray
    window_nm: tuple
    unassigned_nm: tuple
    counters: Counters = field(default_factory=Counters)

    @property
    def found(self) -> np.ndarray:
        return np.isfinite(self.lambda0_nm)

    @property
    def shape(self) -> tuple:
        return self.lambda0_nm.shape

    def ring_shift_measured(self) -> np.ndarray:
        """(rows, cols) bool: the ring's own shift per mA^2 was measured and is plausible (within 12 % of
        the chip's median: tuning efficiencies of one design differ by a few %, a larger deviation is a
        dip that collided with another in the coded spectra)."""
        own = np.asarray(self.ring_shift_per_mA2_nm, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.isfinite(own) & (np.abs(own / self.shift_per_mA2_nm - 1) <= 0.12)

    def ring_shift_nm_per_mA2(self) -> np.ndarray:
        """Each ring's shift per mA^2: its own where measured (and plausible), else the chip's median (nm/mA^2)."""
        return np.where(self.ring_shift_measured(), self.ring_shift_per_mA2_nm, self.shift_per_mA2_nm)

    def ring_crosstalk(self) -> np.ndarray:
        """Each ring's crosstalk fraction: its own where measured and plausible (at most ``CROSSTALK_SPREAD``
        times the median of the measured ones: rings at the die's edge feel less than central ones, but
        none feels several times the others -- a ring whose dip met another in a coded spectrum can read
        that), else the chip's."""
        own = np.asarray(self.ring_crosstalk_fraction, dtype=float)
        fallback = self.crosstalk_fraction if np.isfinite(self.crosstalk_fraction) else 0.0
        ok = np.isfinite(own) & (own >= 0)
        if np.any(ok & (own > 0)):
            typical = float(np.median(own[ok & (own > 0)]))
            ok &= own <= CROSSTALK_SPREAD * typical
        return np.where(ok, own, fallback)

    def ring_fsr_nm(self) -> np.ndarray:
        """FSR per ring: its own where seen, else its column's median, else the chip's (nm)."""
        fsr = np.array(self.fsr_nm, dtype=float)
        with np.errstate(all="ignore"):
            col = np.array([np.nanmedian(c) if np.any(np.isfinite(c)) else np.nan for c in fsr.T])
        fsr = np.where(np.isfinite(fsr), fsr, col[None, :])
        return np.where(np.isfinite(fsr), fsr, self.fsr_estimate_nm)

    def low_confidence(self, threshold: float = 0.5) -> list:
        """(row, col) of rings found with confidence below ``threshold`` or not found at all."""
        return [tuple(int(v) for v in ij) for ij in np.argwhere(~(self.confidence >= threshold))]

    def as_dict(self) -> dict:
        return {
            "lambda0_nm": self.lambda0_nm,
            "orders_nm": self.orders_nm,
            "fsr_nm": self.fsr_nm,
            "fsr_estimate_nm": self.fsr_estimate_nm,
            "confidence": self.confidence,
            "depth": self.depth,
            "shift_per_mA2_nm": self.shift_per_mA2_nm,
            "crosstalk_fraction": self.crosstalk_fraction,
            "probe_mA2": self.probe_mA2,
            "fwhm_nm": self.fwhm_nm,
            "cold_fwhm_nm": self.cold_fwhm_nm,
            "ring_shift_per_mA2_nm": self.ring_shift_per_mA2_nm,
            "ring_crosstalk_fraction": self.ring_crosstalk_fraction,
            "channel_wavelengths_nm": self.channel_wavelengths_nm,
            "window_nm": list(self.window_nm),
            "unassigned_nm": [list(u) for u in self.unassigned_nm],
            "counters": self.counters.as_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> RingMap:
        arr = lambda k: np.asarray(d[k], dtype=float)  # noqa: E731
        c = d.get("counters", {})
        return cls(
            lambda0_nm=arr("lambda0_nm"),
            orders_nm=arr("orders_nm"),
            fsr_nm=arr("fsr_nm"),
            fsr_estimate_nm=float(d["fsr_estimate_nm"] if d["fsr_estimate_nm"] is not None else np.nan),
            confidence=arr("confidence"),
            depth=arr("depth"),
            shift_per_mA2_nm=float(d["shift_per_mA2_nm"]),
            crosstalk_fraction=float(d["crosstalk_fraction"]),
            probe_mA2=float(d["probe_mA2"]),
            fwhm_nm=float(d["fwhm_nm"]),
            cold_fwhm_nm=float(d.get("cold_fwhm_nm", d["fwhm_nm"])),
            ring_shift_per_mA2_nm=arr("ring_shift_per_mA2_nm"),
            ring_crosstalk_fraction=arr("ring_crosstalk_fraction"),
            channel_wavelengths_nm=arr("channel_wavelengths_nm"),
            window_nm=tuple(d["window_nm"]),
            unassigned_nm=tuple(tuple(u) for u in d.get("unassigned_nm", ())),
            counters=Counters(
                int(c.get("readings", 0)),
                int(c.get("spectra", 0)),
                int(c.get("control_updates", 0)),
                float(c.get("lab_time_s", 0.0)),
            ),
        )


def identification_grid(channels_nm, *, margin_nm: float | None = None, step_nm: float = SCAN_STEP_NM) -> np.ndarray:
    """The scan window (nm): the channel band widened by ``margin_nm`` on each side (default
    max(3 nm, 12 % of the band)) so that every ring shows at least one resonance order in it."""
    ch = np.asarray(channels_nm, dtype=float)
    span = float(ch[-1] - ch[0])
    margin = max(3.0, 0.12 * span) if margin_nm is None else float(margin_nm)
    return np.arange(ch[0] - margin, ch[-1] + margin, step_nm)


def _first_trial(spectra) -> np.ndarray:
    s = np.asarray(spectra, dtype=float)
    return s if s.ndim == 2 else s.reshape(s.shape[0], -1, s.shape[-1])[:, 0]


def identify(
    chip: Chip,
    model: OneRingModel,
    *,
    grid=None,
    shift_nm: float | None = None,
    margin_nm: float | None = None,
    rows=None,
    code: str = "binary",
    cold=None,
) -> RingMap:
    """Identify every ring's cold resonance in a few multi-row sweeps (see the module docstring).

    ``code``: "binary" (default: 2 B + 1 sweeps, the balanced binary codes with complements,
    :mod:`.binary_codes`) or "levels" (1 + P sweeps, P = 2 up to 24 columns, :mod:`.levels`). ``shift_nm``: the
    red shift the probes give a heated ring per level (binary: the direct probes'; default chosen after the cold
    sweep between 2.2 and 3.5 line widths, :func:`choose_shifts` / :func:`.levels.choose_level_shift`); ``grid``:
    the scan grid (default :func:`identification_grid`); ``cold``: (grid, spectra) of every row's spectrum at zero
    current already taken on that grid (not read again); ``rows``: the rows to read and identify (default every
    row; a die of more than ``IDENTIFY_BLOCK_ROWS`` rows is identified a block of rows at a time,
    :mod:`chil.control.bringup.identify.ringmap_merge`). Leaves every heater at 0.
    """
    if code not in ("levels", "binary"):
        raise ValueError(f"unknown identification code {code!r}; allowed: binary, levels")
    if rows is None and chip.rows > IDENTIFY_BLOCK_ROWS:
        start = chip.counters.snapshot()
        step = IDENTIFY_BLOCK_ROWS
        blocks = [range(a, min(a + step, chip.rows)) for a in range(0, chip.rows, step)]
        kw = dict(grid=grid if cold is None else cold[0], shift_nm=shift_nm, margin_nm=margin_nm, code=code)
        maps = [
            identify(chip, model, rows=b, cold=None if cold is None else (cold[0], np.asarray(cold[1])[list(b)]), **kw)
            for b in blocks
        ]
        return merge_ring_maps(maps, counters=chip.counters.since(start))
    from chil.control.bringup.identify.decode import cold_linewidth_nm, log_absorption, single_dip_linewidth_nm

    start = chip.counters.snapshot()
    if cold is not None:
        grid = np.asarray(cold[0], dtype=float)
    elif grid is None:
        grid = identification_grid(chip.channel_wavelengths_nm, margin_nm=margin_nm)
    else:
        grid = np.asarray(grid)
    shape = LineShape.from_model(model)
    gamma = model.gamma_nm_per_mA2
    chip.set_controls(np.zeros(chip.control_shape))
    spectra = [_first_trial(chip.read_spectra(grid, rows=rows)) if cold is None else np.asarray(cold[1], dtype=float)]
    # the expected shift per mA^2 of a heated ring: the model's gamma, or -- not leaning on gamma -- the rings'
    # measured line width per model line width in P; the real shift is measured from the spectra, searched
    # around the geometric mean of the two; the unheated rings' crosstalk shift up to 0.6 x the larger one
    fwhm = cold_linewidth_nm(grid, spectra[0])
    by_width = fwhm / shape.fwhm_mA2 if np.isfinite(fwhm) else gamma
    per_mA2 = float(np.sqrt(gamma * by_width))
    width = fwhm if np.isfinite(fwhm) else shape.fwhm_nm
    p_cap = 0.8 * float(np.min(chip.limits.p_max_mA2))
    step_nm = float(grid[1] - grid[0])
    l0 = log_absorption(spectra)[0][0]
    if code == "levels":
        from chil.control.bringup.identify.levels import decode_levels, level_probes

        patterns, codes, probe = level_probes(
            chip.cols, l0, step_nm=step_nm, fwhm_nm=width, per_mA2=per_mA2, p_cap_mA2=p_cap, shift_nm=shift_nm
        )
    else:
        d1, ratio = choose_shifts(l0, step_nm, width, shift_nm=shift_nm)
        probe = min(d1 / per_mA2, p_cap / ratio)
        patterns, probes = probe_patterns(chip.cols, probe, ratio=ratio)
    p_total = []
    for pattern in patterns[1:]:
        p = chip.limits.clip(np.broadcast_to(pattern, chip.control_shape))
        chip.set_controls(p)
        spectra.append(_first_trial(chip.read_spectra(grid, rows=rows)))
        p_total.append(float(np.sum(p.reshape(-1, chip.rows, chip.cols)[0])))
    chip.set_controls(np.zeros(chip.control_shape))
    if code == "levels":
        mu_max = 0.6 * max(gamma, by_width) * probe * max(1.0, float(np.mean(codes)))
        decoded = decode_levels(
            grid, np.asarray(spectra), codes, shift_nm=per_mA2 * probe, fwhm_nm=fwhm, mu_max_nm=mu_max
        )
    else:
        decoded = decode_rows(
            grid,
            np.asarray(spectra),
            patterns[1:] > 0,
            shifts_nm=per_mA2 * probes,
            fwhm_nm=fwhm,
            mu_max_nm=0.6 * np.maximum(gamma, by_width) * probes,
        )
    return _ring_map(
        decoded,
        grid,
        chip,
        gamma=per_mA2,
        probe=probe,
        patterns=patterns[1:],
        p_total=np.asarray(p_total),
        counters=chip.counters.since(start),
        fwhm_mA2=shape.fwhm_mA2,
        single_fwhm_nm=single_dip_linewidth_nm(grid, spectra[0]),
    )


def _ring_map(
    decoded: dict,
    grid,
    chip: Chip,
    *,
    gamma,
    probe,
    patterns,
    p_total,
    counters,
    fwhm_mA2: float,
    single_fwhm_nm: float = float("nan"),
) -> RingMap:
    orders = decoded["orders_nm"]
    ch = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    with np.errstate(invalid="ignore"):
        k = np.argmin(np.where(np.isfinite(orders), np.abs(orders - ch[None, :, None]), np.inf), axis=-1)
    lam0 = np.take_along_axis(orders, k[..., None], -1)[..., 0]
    fsr = np.full(lam0.shape, np.nan)
    if orders.shape[-1] > 1:
        gaps = np.diff(orders, axis=-1)
        two = np.any(np.isfinite(gaps), axis=-1)
        fsr[two] = np.nanmin(gaps[two], axis=-1)
    fsr_est = float(np.nanmedian(fsr)) if np.any(np.isfinite(fsr)) else float("nan")
    stay = decoded["stay_shift_nm"]  # (2 B, rows)
    shift_per_mA2 = float(decoded["gain"] * gamma)
    # the line width: the cold dips' that hold one ring each (:func:`.decode.single_dip_linewidth_nm`;
    # merged dips are wider), measured on every ring of the chip; the model ring's (in mA^2, from its steepest
    # slope, at the measured shift per mA^2) only where the cold spectra gave none -- one ring, often one
    # the spread pushed off its laser
    cold = float(single_fwhm_nm) if np.isfinite(single_fwhm_nm) else float(decoded["fwhm_nm"])
    line_width = cold if np.isfinite(cold) else float(fwhm_mA2 * shift_per_mA2)
    has_stay = np.asarray([np.any(c == 0) for c in patterns])
    xt = (
        float(np.median(stay[has_stay] / (shift_per_mA2 * p_total[has_stay, None])))
        if np.any(has_stay)
        else float("nan")
    )
    own = np.asarray(decoded["stayed_nm"]) / (shift_per_mA2 * p_total[None, None, :])  # (rows, cols, 2 B)
    enough = np.sum(np.isfinite(own), -1) >= 2
    ring_xt = np.full(own.shape[:2], np.nan)
    ring_xt[enough] = np.nanmedian(own[enough], axis=-1)
    return RingMap(
        lambda0_nm=lam0,
        orders_nm=orders,
        fsr_nm=fsr,
        fsr_estimate_nm=fsr_est,
        confidence=decoded["confidence"],
        depth=decoded["depth"],
        shift_per_mA2_nm=shift_per_mA2,
        crosstalk_fraction=xt,
        probe_mA2=float(probe),
        fwhm_nm=line_width,
        cold_fwhm_nm=cold,
        channel_wavelengths_nm=ch.copy(),
        ring_shift_per_mA2_nm=np.asarray(decoded["ring_gain"]) * gamma,
        ring_crosstalk_fraction=ring_xt,
        window_nm=(float(grid[0]), float(grid[-1])),
        unassigned_nm=decoded["unassigned_nm"],
        counters=counters,
    )
