"""Real-valued matrix-vector multiplication on a ring weight bank (paper Supplementary 8).

A ring transmits t in [t_min, t_max] (normalised, positive); a real weight w in [-1, 1]
is the linear map w = k t + b with

    k = 2 / (t_max - t_min),   b = -(t_max + t_min) / (t_max - t_min).

A real target matrix W (scaled into [-1, 1]) is programmed as transmissions
T = (W - b) / k.  For a non-negative input x the chip returns y = T x, and

    W x = k T x + b (sum_j x_j) 1,

i.e. the bias term is b times the *sum of the inputs*, the same for every output
(the paper's "k y + b x" is shorthand for this).  A real input is split into
x = x+ - x- with x+, x- >= 0 and the two passes are subtracted.  Inputs are scaled
into the chip's relative channel powers [0, 1] and the result is scaled back.
That is ``scaling="paper"`` (W = A / max|A|). The default, ``scaling="fit"``, sends each
tile's own [min A, max A] onto [t_min, t_max] (A = gain T + offset, the same exact bias
algebra with the tile's gain and offset): a matrix that does not span a symmetric range uses
the whole window, so the bank's error reaches A multiplied by a smaller gain (docs/computing.md
measures both on the eigen-solver).
Matrices larger than the bank are cut into bank-sized tiles; each tile is programmed once
(``chil.control.program``, default method ``chil.control.DEFAULT_METHOD``), its controls are
stored, and a product re-applies them tile by tile; each tile's slice of the input is scaled
to full power [0, 1] on its own.

Everything here talks to the chip through the :class:`chil.chip.Chip` interface only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.apps.mvm_passes import assemble, pass_inputs, read_passes
from chil.apps.mvm_scaling import (
    TransmissionRange,
    linear_scaling,
    measure_range,
    split_signed,
    stretch,
    tile_slices,
    to_transmission,
)
from chil.chip import Chip, Counters
from chil.control import DEFAULT_METHOD, program
from chil.control.model.one_ring import OneRingModel
from chil.control.result import ProgramResult
from chil.control.tracking.track import correct
from chil.control.weights import read_weights
from chil.metrics import bit_precision

__all__ = [
    "TransmissionRange",
    "linear_scaling",
    "to_transmission",
    "stretch",
    "split_signed",
    "measure_range",
    "PhotonicMatrix",
    "tile_slices",
]


# ---------------------------------------------------------------------------------------------- algebra
@dataclass
class _Tile:
    rows: slice
    cols: slice
    p_mA2: np.ndarray
    result: ProgramResult
    target: np.ndarray  # transmissions T of this tile (batch..., rows, cols)
    gain: np.ndarray  # (batch...): A_tile = gain * T + offset, entry by entry
    offset: np.ndarray


SCALINGS = ("paper", "fit")


def tile_mapping(a_tile, *, t_range: TransmissionRange, scaling: str, matrix_scale=None) -> tuple:
    """(gain, offset), each (batch...), of the map A = gain * T + offset for one tile's entries.

    "paper" (Supplementary 8): the whole matrix is divided by max|A| (``matrix_scale``, per
    trial; default: this tile's) into W in [-1, 1] and W = k T + b, so gain = max|A| k and
    offset = max|A| b.
    "fit": the tile's own [min A, max A] is mapped onto [t_min, t_max]: a matrix that does not
    span a symmetric range (e.g. non-negative) uses the whole transmission window, so the
    bank's error in T is multiplied by a smaller gain (half as large for A >= 0).
    """
    if scaling not in SCALINGS:
        raise ValueError(f"scaling must be one of {', '.join(map(repr, SCALINGS))}, got {scaling!r}")
    k, b = t_range.k, t_range.b
    if scaling == "paper":
        if matrix_scale is None:
            matrix_scale = np.max(np.abs(a_tile), axis=(-2, -1))
        s = np.where(matrix_scale > 0, matrix_scale, 1.0)
        return s * k, s * b
    lo, hi = np.min(a_tile, axis=(-2, -1)), np.max(a_tile, axis=(-2, -1))
    span = np.where(hi > lo, hi - lo, np.maximum(np.abs(hi), 1.0))  # a constant tile: any gain > 0 works
    gain = span / (t_range.t_max - t_range.t_min)
    return gain, lo - gain * t_range.t_min


class PhotonicMatrix:
    """A real matrix programmed on a chip; ``matvec``/``matmat`` compute with it on the chip.

    Build with :meth:`program`. ``matrix`` has shape ``chip.batch_shape + (m, n)``: on a
    batched twin every trial holds its own matrix (Monte-Carlo in lock-step).
    ``digital(x)`` gives the numpy result for comparison.
    """

    def __init__(
        self,
        chip: Chip,
        matrix: np.ndarray,
        *,
        scaling: str,
        t_range: TransmissionRange,
        tiles: list,
        n_average: int | None,
        programming: Counters,
        program_average: int | None = None,
        method: str = DEFAULT_METHOD,
    ):
        self.chip = chip
        self.matrix = matrix
        self.scaling = scaling
        self.t_range = t_range
        self.tiles = tiles
        self.n_average = n_average
        self.program_average = n_average if program_average is None else program_average
        self.programming = programming
        self.method = method
        self.passes = 0  # chip passes (one reading each) spent on products

    # .............................................................................. construction
    @classmethod
    def program(
        cls,
        chip: Chip,
        matrix,
        *,
        model: OneRingModel,
        p0_mA2,
        t_range: TransmissionRange,
        n_average: int | None = None,
        program_average: int | None = None,
        min_bits: float | None = None,
        retries: int = 0,
        scaling: str = "fit",
        method: str = DEFAULT_METHOD,
        **options,
    ) -> PhotonicMatrix:
        """Program ``matrix`` (real, any size) on ``chip`` tile by tile with ``method`` (default
        :data:`chil.control.DEFAULT_METHOD`; ``options`` such as ``target_bits`` or ``max_iterations``
        go to :func:`chil.control.program`).

        ``scaling="paper"``: the matrix is divided by max |A| (per trial) so its weights span
        [-1, 1], mapped to transmissions T = (W - b)/k; ``"fit"``: each tile's own entry range
        is mapped onto [t_min, t_max] (:func:`tile_mapping`). Programmed from ``p0_mA2`` (the
        initialisation controls). ``retries`` extra ChiL runs, from the controls reached, are made for tiles
        whose measured precision (read with identity inputs) is below ``min_bits``.
        ``n_average`` readings are averaged per product pass, ``program_average`` (default:
        ``n_average``) per ChiL reading.
        """
        program_average = n_average if program_average is None else program_average
        a = np.asarray(matrix, dtype=float)
        bshape = tuple(chip.batch_shape)
        if a.ndim < 2 or not np.all(np.isfinite(a)):
            raise ValueError(f"matrix must be a finite (m, n) or {bshape} + (m, n) array, got shape {a.shape}")
        a = np.broadcast_to(a, bshape + a.shape[-2:]) if a.shape[:-2] != bshape else a
        if a.shape[:-2] != bshape:
            raise ValueError(f"matrix has leading shape {a.shape[:-2]}; this chip runs batch {bshape}")
        scale = np.max(np.abs(a), axis=(-2, -1))
        start = chip.counters.snapshot()
        mid = 0.5 * (t_range.t_min + t_range.t_max)
        tiles = []
        for rs, cs in tile_slices(a.shape[-2:], rows=chip.rows, cols=chip.cols):
            gain, offset = tile_mapping(a[..., rs, cs], t_range=t_range, scaling=scaling, matrix_scale=scale)
            target = np.full(bshape + (chip.rows, chip.cols), mid)  # padding: mid-range transmission
            tt = (a[..., rs, cs] - offset[..., None, None]) / gain[..., None, None]
            target[..., : rs.stop - rs.start, : cs.stop - cs.start] = np.clip(tt, t_range.t_min, t_range.t_max)
            res = program(
                chip,
                target,
                model,
                method=method,
                p0_mA2=np.broadcast_to(p0_mA2, target.shape),
                n_average=program_average,
                **options,
            )
            for _ in range(retries):
                if min_bits is None:
                    break
                bits = bit_precision(read_weights(chip, n_average=program_average), target)
                if np.all(bits >= min_bits):
                    break
                res = program(
                    chip, target, model, method=method, p0_mA2=res.p_mA2, n_average=program_average, **options
                )
            tiles.append(_Tile(rs, cs, np.asarray(res.p_mA2).copy(), res, target, gain, offset))
        return cls(
            chip,
            a,
            scaling=scaling,
            t_range=t_range,
            tiles=tiles,
            n_average=n_average,
            program_average=program_average,
            programming=chip.counters.since(start),
            method=method,
        )

    # .............................................................................. monitoring
    def monitor(self, *, model: OneRingModel, min_bits: float, n_average: int | None = None, **options) -> dict:
        """Read every tile with identity inputs; re-program tiles measured below ``min_bits``.

        This is the paper's procedure between batches of inputs: the identity readings show
        the weights now on the chip; when they have drifted from the programmed transmissions
        the controls are corrected from where they are (``self.method``, readings averaged
        ``n_average`` times like the monitoring, so a correction is quick against the drift).
        Returns per tile the measured bits and weights before correction (``bits``, ``weights``) and the
        weights measured after it (``weights_after``: the correction's last reading, else the same
        reading), the tiles corrected and the cost.
        """
        start = self.chip.counters.snapshot()
        bits, weights, after, corrected = [], [], [], []
        for i, tile in enumerate(self.tiles):
            self._use_tile(i)
            w = read_weights(self.chip, n_average=n_average)
            b = bit_precision(w, tile.target)
            bits.append(b)
            weights.append(w)
            after.append(w)
            if np.any(b < min_bits):
                res = program(
                    self.chip,
                    tile.target,
                    model,
                    method=self.method,
                    p0_mA2=self.chip.controls(),
                    n_average=n_average,
                    **options,
                )
                tile.p_mA2 = np.asarray(res.p_mA2).copy()
                tile.result = res
                self.chip.set_controls(tile.p_mA2)
                after[-1] = np.asarray(res.weights)
                corrected.append(i)
        return {
            "bits": bits,
            "weights": weights,
            "weights_after": after,
            "corrected": corrected,
            "cost": self.chip.counters.since(start),
        }

    def correct(self, *, model: OneRingModel, max_steps: int = 3, n_average: int | None = None) -> Counters:
        """A few steps of ``self.method`` on every tile from where it is (no identity reading first, no threshold).

        For a bank in use between its programming and a product that must be exact (e.g. the
        eigen-solver's Rayleigh quotient): the steps start with the one-ring model's slope at the
        measured weights (:func:`chil.control.tracking.track.correct`), so three are enough to take out
        the drift of a few seconds. Readings are averaged ``n_average`` times (default: the
        programming's). Returns the cost.
        """
        start = self.chip.counters.snapshot()
        n_avg = self.program_average if n_average is None else n_average
        for i, tile in enumerate(self.tiles):
            self._use_tile(i)
            c = correct(
                self.chip,
                tile.target,
                model,
                method=self.method,
                max_steps=max_steps,
                n_average=n_avg,
                patience=max_steps,
            )
            tile.p_mA2 = np.asarray(self.chip.controls()).copy()
            tile.result = c.result
        return self.chip.counters.since(start)

    # .............................................................................. products
    @property
    def shape(self) -> tuple:
        return self.matrix.shape[-2:]

    def digital(self, x) -> np.ndarray:
        """The numpy product A x for comparison (same shapes as :meth:`matvec`)."""
        return np.einsum("...mn,...n->...m", self.matrix, np.asarray(x, dtype=float))

    def _use_tile(self, i: int) -> None:
        """Apply tile i's stored controls unless they are already applied (another matrix may
        have been programmed on the same chip since)."""
        p = self.tiles[i].p_mA2
        if not np.array_equal(self.chip.controls(), p):
            self.chip.set_controls(p)

    def matvec(self, x, *, n_average: int | None = None) -> np.ndarray:
        """A x computed on the chip. x: (n,) or batch + (n,) real; returns batch + (m,).

        ``n_average`` readings averaged per pass (default: ``self.n_average``)."""
        return self.matmat(np.asarray(x, dtype=float)[..., None], n_average=n_average)[..., 0]

    def matmat(self, x, *, n_average=None) -> np.ndarray:
        """A X on the chip, column by column. X: (n, N) or batch + (n, N); returns batch + (m, N).

        ``n_average``: readings averaged per pass, one number or one per column (default ``self.n_average``)."""
        x = np.asarray(x, dtype=float)
        m, n = self.shape
        if x.ndim < 2 or x.shape[-2] != n or not np.all(np.isfinite(x)):
            raise ValueError(f"input must be finite with shape (..., {n}, N) for a {m} x {n} matrix, got {x.shape}")
        bshape = tuple(self.chip.batch_shape)
        x = np.broadcast_to(x, bshape + x.shape[-2:]) if x.shape[:-2] != bshape else x
        out = np.zeros(bshape + (m, x.shape[-1]))
        n_col = np.broadcast_to(
            np.asarray(self.n_average if n_average is None else n_average, dtype=object), (x.shape[-1],)
        )
        x_in, scales = pass_inputs(x, self.tiles, bank_cols=self.chip.cols)
        n_pass = [None if n is None else int(n) for n in np.repeat(n_col, 2)]  # column c's two passes
        y, passes = read_passes(self.chip, np.stack([t.p_mA2 for t in self.tiles]), x_in, n_average=n_pass)
        self.passes += passes
        return assemble(out, y, x_in, scales, self.tiles)
