"""The passes of a tiled product on the chip: their inputs, their readings, and the result assembled from them.

A product A X on a bank smaller than A is, tile by tile (in :func:`chil.apps.mvm_scaling.tile_slices` order),
column by column of X, a pass of the positive and one of the negative part of the tile's slice of the
column, each scaled to full power ([0, 1]) by the slice's largest |x|. :func:`pass_inputs` builds every
pass's input at once, :func:`read_passes` reads them on the chip (its ``measure_sequence`` where it has one:
the twin evaluates them together with the same readings), :func:`assemble` adds the tiles' stretched
outputs into the result in tile order, the same floating-point operations as a tile-by-tile loop.
"""

from __future__ import annotations

import numpy as np

from chil.apps.mvm_scaling import split_signed
from chil.chip import Chip

__all__ = ["pass_inputs", "read_passes", "assemble"]


def pass_inputs(x, tiles, *, bank_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Inputs of every pass (tiles, 2 N, *batch, bank_cols) (column c's positive part at 2 c, negative at
    2 c + 1) and every tile's input scales (tiles, *batch, N), for X of shape (*batch, n, N)."""
    n_x = x.shape[-1]
    x_in = np.zeros((len(tiles), 2 * n_x) + x.shape[:-2] + (bank_cols,))
    scales = np.zeros((len(tiles),) + x.shape[:-2] + (n_x,))
    done: dict = {}  # tiles of the same columns see the same slice of X
    for i, tile in enumerate(tiles):
        key = (tile.cols.start, tile.cols.stop)
        if key not in done:
            nc = tile.cols.stop - tile.cols.start
            xt = x[..., tile.cols, :]
            xs = np.max(np.abs(xt), axis=-2)  # (batch..., N): this tile's input scale into [0, 1]
            pos, neg = split_signed(xt / np.where(xs > 0, xs, 1.0)[..., None, :])
            x_in[i, 0::2, ..., :nc] = np.moveaxis(pos, -1, 0)
            x_in[i, 1::2, ..., :nc] = np.moveaxis(neg, -1, 0)
            scales[i] = xs
            done[key] = i
        else:
            x_in[i], scales[i] = x_in[done[key]], scales[done[key]]
    return x_in, scales


def read_passes(chip: Chip, p_mA2, x_in, *, n_average) -> tuple[np.ndarray, int]:
    """Readings (tiles, passes, *batch, rows) of every pass, tile i at its controls ``p_mA2[i]`` (applied unless
    they are on the chip already), an all-zero pass skipped (y = 0); and the number of passes read.

    ``n_average``: one count (or None: the chip's default) per pass. The chip's ``measure_sequence`` where it
    has one, else ``set_controls`` and ``measure`` one call after the other.
    """
    p = np.asarray(p_mA2, dtype=float)
    take = np.any(x_in.reshape(x_in.shape[:2] + (-1,)), axis=-1)
    apply = np.ones(len(p), bool)
    apply[0] = not np.array_equal(chip.controls(), p[0])
    apply[1:] = [not np.array_equal(p[i - 1], p[i]) for i in range(1, len(p))]
    sequence = getattr(chip, "measure_sequence", None)
    if sequence is not None:
        return sequence(p, x_in, n_average=list(n_average), take=take, apply=apply), int(take.sum())
    y = np.zeros(x_in.shape[:2] + tuple(chip.batch_shape) + (chip.rows,))
    for i in range(len(p)):
        if apply[i]:
            chip.set_controls(p[i])
        for j in np.flatnonzero(take[i]):
            y[i, j] = chip.measure(x_in[i, j], n_average=n_average[j])
    return y, int(take.sum())


def assemble(out, y, x_in, scales, tiles) -> np.ndarray:
    """Add every tile's share of A X into ``out`` (*batch, m, N), in tile order.

    A tile's share of column c is (k y+ + b sum(x+)) - (k y- + b sum(x-)) times the column's input scale,
    with the tile's map A = k T + b (``gain``, ``offset``); the tiles of one row block are added one after
    the other (a cumulative sum from 0), as ``out[rows, c] += share`` does tile by tile.
    """
    x_sum = np.sum(x_in, axis=-1)  # (tiles, 2 N, *batch)
    k = np.stack([t.gain for t in tiles])[:, None, ..., None]  # (tiles, 1, *batch, 1)
    b = np.stack([t.offset for t in tiles])[:, None, ..., None]
    pos = k * y[:, 0::2] + b * x_sum[:, 0::2][..., None]
    neg = k * y[:, 1::2] + b * x_sum[:, 1::2][..., None]
    yt = np.zeros(pos.shape) + 1.0 * pos
    yt = yt + -1.0 * neg  # (tiles, N, *batch, bank rows)
    col_scale = np.moveaxis(scales, -1, 1)[..., None]  # (tiles, N, *batch, 1)
    blocks: dict = {}
    for i, tile in enumerate(tiles):
        blocks.setdefault((tile.rows.start, tile.rows.stop), []).append(i)
    for (r0, r1), idx in blocks.items():
        share = yt[idx, ..., : r1 - r0] * col_scale[idx]  # (tiles of the block, N, *batch, nr)
        total = np.cumsum(np.concatenate([np.zeros((1,) + share.shape[1:]), share]), axis=0)[-1]
        out[..., r0:r1, :] += np.moveaxis(total, 0, -1)
    return out
