"""One ring map from the ring maps of blocks of rows (identification of a large die in bounded memory).

:func:`.identify.identify` identifies a die of more than ``IDENTIFY_BLOCK_ROWS`` rows a block
of rows at a time: every block sees the same coded heater patterns (applied to every row, so each ring
feels the same crosstalk as in one pass) and only its own rows' spectra are read and decoded, so the
memory is that of one block while the sweeps per row stay 2 B + 1. The per-ring arrays of the blocks are
stacked in row order; the chip-wide numbers (shift per mA^2, crosstalk fraction, line width, FSR, probe)
are the medians of the blocks' estimates.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from chil.chip import Counters

__all__ = ["IDENTIFY_BLOCK_ROWS", "merge_ring_maps"]

#: Rows identified per pass above which a die is identified in blocks (memory ~ rows x scan points x 2 B).
IDENTIFY_BLOCK_ROWS = 512

_PER_RING = ("lambda0_nm", "fsr_nm", "confidence", "depth", "ring_shift_per_mA2_nm", "ring_crosstalk_fraction")
_CHIP_WIDE = ("fsr_estimate_nm", "shift_per_mA2_nm", "crosstalk_fraction", "probe_mA2", "fwhm_nm", "cold_fwhm_nm")


def merge_ring_maps(maps, *, counters: Counters):
    """The ring map of the whole die from ``maps``, the ring maps of consecutive blocks of rows (in order);
    ``counters``: what identifying every block cost together."""
    maps = list(maps)
    if not maps:
        raise ValueError("no ring maps to merge: identify at least one block of rows")
    k = max(m.orders_nm.shape[-1] for m in maps)
    orders = [
        np.pad(m.orders_nm, ((0, 0), (0, 0), (0, k - m.orders_nm.shape[-1])), constant_values=np.nan) for m in maps
    ]
    fields = {name: np.concatenate([getattr(m, name) for m in maps], axis=0) for name in _PER_RING}
    with np.errstate(all="ignore"):
        wide = {name: float(np.nanmedian([getattr(m, name) for m in maps])) for name in _CHIP_WIDE}
    return dataclasses.replace(
        maps[0],
        orders_nm=np.concatenate(orders, axis=0),
        unassigned_nm=tuple(u for m in maps for u in m.unassigned_nm),
        counters=counters,
        **fields,
        **wide,
    )
