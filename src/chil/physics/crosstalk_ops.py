"""Thermal crosstalk on a regular ring grid, applied in O(N log N) without an N x N matrix.

The rings of a bank sit on a regular grid (``chil.twin.layout.ring_positions_um``): ring
(i, j) at (j * pitch_x, i * pitch_y). The crosstalk kernel of
:mod:`chil.physics.thermal` depends only on the distance between two rings, so

    (X p)[i, j] = sum_{k, l} K[i - k, j - l] p[k, l],      K[0, 0] = 1,

is a 2-D linear convolution of the control grid with a kernel image of size
(2 rows - 1, 2 cols - 1). It is evaluated exactly (to floating-point rounding, no
truncation of the short-range part and no approximation of the long-range floor)
with zero-padded real FFTs: O(N log N) time and O(N) memory, against O(N^2) for the
dense matrix. ``GridCrosstalk.apply`` is a drop-in replacement for
``chil.twin.layout.DenseCrosstalk.apply`` and broadcasts over leading trial axes.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from chil.physics.thermal import crosstalk_kernel

__all__ = ["GridCrosstalk", "grid_kernel", "dense_from_kernel", "floor_heating_factor"]


def grid_kernel(
    *, rows, cols, pitch_x_um, pitch_y_um, short_fraction, short_length_um, floor_fraction, floor_length_um, scale=1.0
) -> np.ndarray:
    """Kernel image K (2 rows - 1, 2 cols - 1): K[rows - 1 + di, cols - 1 + dj] couples rings di rows, dj cols apart.

    The centre (self-heating) is exactly 1, as the diagonal of the dense matrix.
    """
    di = np.arange(-(rows - 1), rows)[:, None] * float(pitch_y_um)
    dj = np.arange(-(cols - 1), cols)[None, :] * float(pitch_x_um)
    dist = np.sqrt(di**2 + dj**2)
    with np.errstate(divide="ignore"):
        k = scale * crosstalk_kernel(
            distance_um=dist,
            short_fraction=short_fraction,
            short_length_um=short_length_um,
            floor_fraction=floor_fraction,
            floor_length_um=floor_length_um,
        )
    k[rows - 1, cols - 1] = 1.0
    return k


def dense_from_kernel(kernel) -> np.ndarray:
    """The dense (N, N) matrix of a kernel image (2 rows - 1, 2 cols - 1) from :func:`grid_kernel`, N = rows cols.

    X[(i, j), (k, l)] = K[i - k + rows - 1, j - l + cols - 1]: block (i, k) is the (cols, cols) Toeplitz block
    of row offset i - k, copied out of a sliding window over those blocks (no gather entry by entry).
    """
    k = np.asarray(kernel, dtype=float)
    m, n = (k.shape[0] + 1) // 2, (k.shape[1] + 1) // 2
    blocks = k[:, np.arange(n)[:, None] - np.arange(n)[None, :] + n - 1]  # (2 m - 1, n, n)
    window = np.lib.stride_tricks.sliding_window_view(blocks[::-1], m, axis=0)[::-1]  # [i, j, l, k]
    return np.ascontiguousarray(window.transpose(0, 1, 3, 2)).reshape(m * n, m * n)


class GridCrosstalk:
    """Crosstalk operator X on a rows x cols grid: ``apply(p)`` returns X @ p over the last axis (N = rows cols).

    Build it from a bank's parameters with :meth:`from_params`. Memory is a few
    arrays of (2 rows) x (2 cols) complex numbers; no N x N array is ever formed
    (``to_dense`` exists for tests on small banks).
    """

    def __init__(
        self,
        *,
        rows: int,
        cols: int,
        pitch_x_um: float,
        pitch_y_um: float,
        short_fraction: float,
        short_length_um: float,
        floor_fraction: float,
        floor_length_um: float,
        scale: float = 1.0,
    ):
        if rows < 1 or cols < 1:
            raise ValueError(f"GridCrosstalk needs rows >= 1 and cols >= 1, got {rows} x {cols}")
        self.rows, self.cols = int(rows), int(cols)
        self.kernel = grid_kernel(
            rows=rows,
            cols=cols,
            pitch_x_um=pitch_x_um,
            pitch_y_um=pitch_y_um,
            short_fraction=short_fraction,
            short_length_um=short_length_um,
            floor_fraction=floor_fraction,
            floor_length_um=floor_length_um,
            scale=scale,
        )
        self._shape = (
            scipy.fft.next_fast_len(2 * rows - 1, real=True),
            scipy.fft.next_fast_len(2 * cols - 1, real=True),
        )
        # kernel in wrap-around layout: offset (di, dj) stored at (di mod M, dj mod L)
        wrapped = np.zeros(self._shape)
        ii = np.arange(-(rows - 1), rows) % self._shape[0]
        jj = np.arange(-(cols - 1), cols) % self._shape[1]
        wrapped[np.ix_(ii, jj)] = self.kernel
        self._kernel_hat = scipy.fft.rfft2(wrapped)

    @classmethod
    def from_params(cls, params) -> GridCrosstalk:
        """The operator for a :class:`chil.twin.params.BankParams` layout and kernel."""
        p = params
        return cls(
            rows=p.rows,
            cols=p.cols,
            pitch_x_um=p.pitch_x_um,
            pitch_y_um=p.pitch_y_um,
            short_fraction=p.crosstalk_short_fraction,
            short_length_um=p.crosstalk_short_length_um,
            floor_fraction=p.crosstalk_floor_fraction,
            floor_length_um=p.crosstalk_floor_length_um,
            scale=p.crosstalk_scale,
        )

    @property
    def n_rings(self) -> int:
        return self.rows * self.cols

    def apply(self, p_flat) -> np.ndarray:
        """X @ p for p of shape (..., N) in mA^2 (row-major ring order); returns (..., N)."""
        p = np.asarray(p_flat, dtype=float)
        n = self.n_rings
        if p.shape[-1] != n:
            raise ValueError(f"GridCrosstalk.apply: last axis has {p.shape[-1]} entries, expected {n} rings")
        grid = p.reshape(p.shape[:-1] + (self.rows, self.cols))
        out = scipy.fft.irfft2(scipy.fft.rfft2(grid, s=self._shape) * self._kernel_hat, s=self._shape)
        return out[..., : self.rows, : self.cols].reshape(p.shape)

    def row_sums(self) -> np.ndarray:
        """Sum over k of X[i, k] for every ring i (N,): heating seen per unit of uniform P."""
        return self.apply(np.ones(self.n_rings))

    def to_dense(self, *, max_rings: int = 4096) -> np.ndarray:
        """The dense (N, N) matrix, for tests and small banks only."""
        if self.n_rings > max_rings:
            raise ValueError(
                f"refusing to build a dense {self.n_rings} x {self.n_rings} matrix (max {max_rings} rings)"
            )
        return dense_from_kernel(self.kernel)

    @property
    def matrix(self) -> np.ndarray:
        """Dense matrix (small banks only); lets code written for ``DenseCrosstalk`` slice it."""
        return self.to_dense()


def floor_heating_factor(operator: GridCrosstalk) -> dict:
    """How much the other heaters heat each ring under uniform P: min, mean, max of (row sum - 1).

    A value F means a uniform drive shifts every ring by (1 + F) times its self-heating;
    F of order 1 or more says the long-range floor dominates (large dies).
    """
    f = operator.row_sums() - 1.0
    return {"min": float(f.min()), "mean": float(f.mean()), "max": float(f.max())}
