"""Where a bank's rings sit and how their heaters couple: ring positions on the die, the die's resonance
gradient, and the crosstalk operator built from the layout (a dense matrix for small banks, the grid operator
of :mod:`chil.physics.crosstalk_ops` above)."""

from __future__ import annotations

import numpy as np

from chil.physics.thermal import crosstalk_matrix
from chil.twin.params import BankParams

__all__ = ["DENSE_CROSSTALK_MAX_RINGS", "DenseCrosstalk", "ring_positions_um", "die_gradient_nm", "build_crosstalk"]

#: Largest bank for which a dense N x N crosstalk matrix is built (the paper's chips and the 64 x 16 preset keep
#: the matrix product; above it the FFT operator is faster, and its memory O(N)). Was 4096 before the twin's
#: scaling work: banks of 1 025-4 096 rings now get the grid operator, equal to the matrix to rounding.
DENSE_CROSSTALK_MAX_RINGS = 1024


class DenseCrosstalk:
    """Crosstalk applied as a dense (N, N) matrix: X @ p over the last axis."""

    def __init__(self, matrix: np.ndarray):
        self.matrix = np.asarray(matrix, dtype=float)

    def apply(self, p_flat: np.ndarray) -> np.ndarray:
        return np.asarray(p_flat, dtype=float) @ self.matrix.T


def ring_positions_um(*, rows: int, cols: int, pitch_x_um: float, pitch_y_um: float) -> np.ndarray:
    """Ring centres (rows * cols, 2) in um, row-major: ring (i, j) at (j * pitch_x, i * pitch_y)."""
    ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return np.stack([jj.ravel() * pitch_x_um, ii.ravel() * pitch_y_um], axis=-1).astype(float)


def die_gradient_nm(*, positions_um, tilt_nm_per_mm: float, bow_nm_per_mm2: float, direction_rad: float = 0.0):
    """Systematic resonance offset (nm) of every ring from a die gradient: linear tilt plus quadratic bow.

    ``positions_um`` (N, 2) ring centres; offsets are taken about the centre of the ring array, so the
    gradient does not move the mean resonance: tilt * (u . r) + bow * (|r|^2 - mean |r|^2), r in mm,
    u the unit vector at ``direction_rad``.
    """
    r_mm = (np.asarray(positions_um, dtype=float) - np.mean(positions_um, axis=0)) * 1e-3
    u = np.array([np.cos(direction_rad), np.sin(direction_rad)])
    r2 = np.sum(r_mm**2, axis=-1)
    return tilt_nm_per_mm * (r_mm @ u) + bow_nm_per_mm2 * (r2 - np.mean(r2))


def grid_differences_exact(positions_um: np.ndarray, params: BankParams) -> bool:
    """True when every pairwise coordinate difference of the ring centres is exactly (index difference) x pitch,
    so that a distance computed from the grid offsets equals the one computed from the two positions, bit for bit."""
    m, n = params.rows, params.cols
    x, y = positions_um[:n, 0], positions_um[::n, 1]
    j, i = np.arange(n), np.arange(m)
    return bool(
        np.array_equal(x[:, None] - x[None, :], (j[:, None] - j[None, :]) * params.pitch_x_um)
        and np.array_equal(y[:, None] - y[None, :], (i[:, None] - i[None, :]) * params.pitch_y_um)
    )


def build_crosstalk(params: BankParams, positions_um: np.ndarray):
    """Dense matrix up to DENSE_CROSSTALK_MAX_RINGS rings; above, the O(N log N) grid operator (same kernel).

    The dense matrix is gathered from the grid's kernel image ((2 rows - 1) x (2 cols - 1) kernel
    evaluations instead of N^2), which gives the same numbers as ``crosstalk_matrix`` whenever the ring
    centres' differences are exact multiples of the pitch (always for integer pitches); otherwise it is
    built pair by pair.
    """
    from chil.physics.crosstalk_ops import GridCrosstalk, dense_from_kernel, grid_kernel

    if params.n_rings > DENSE_CROSSTALK_MAX_RINGS:
        return GridCrosstalk.from_params(params)
    kernel = {  # the crosstalk kernel's parameters, as every builder takes them
        "short_fraction": params.crosstalk_short_fraction,
        "short_length_um": params.crosstalk_short_length_um,
        "floor_fraction": params.crosstalk_floor_fraction,
        "floor_length_um": params.crosstalk_floor_length_um,
        "scale": params.crosstalk_scale,
    }
    if params.n_rings > 64 and grid_differences_exact(positions_um, params):  # (small banks: pair by pair is quicker)
        layout = {
            "rows": params.rows,
            "cols": params.cols,
            "pitch_x_um": params.pitch_x_um,
            "pitch_y_um": params.pitch_y_um,
        }
        return DenseCrosstalk(dense_from_kernel(grid_kernel(**layout, **kernel)))
    return DenseCrosstalk(crosstalk_matrix(positions_um=positions_um, **kernel))
