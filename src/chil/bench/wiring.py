"""The wiring map of a bench: which ring each heater channel heats, which row each meter channel sees.

``map_wiring(chip)`` heats one ring at a time a little (``heat_fraction`` of its P_max) and
reads every row's spectrum (one laser sweep per ring, plus one cold sweep): the row whose
spectrum changes is the row the heater sits on - as seen through the meter channel of that
row - and the dip that moves, counted in wavelength order, is its column. Before ChiL runs,
:class:`WiringReport` says for every ring of the bench file where its heater really acts:

* ``ok`` - on the ring the bench file says;
* a swapped heater (moves another ring of the same row, or of another row) - fix the heater
  cabling or ``[heaters] channels``;
* a meter channel that sees another row - when every heater of file row r moves row r' - fix the
  fibres or ``[detector] channels``;
* ``no response`` - no row changed: an open heater, an unconnected channel or a dead fibre.

It uses the Chip interface only (``set_controls``, ``read_spectra``); the heaters are left at zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from chil.control.model.lineshape import scan_grid
from chil.control.model.spectra import find_dips

__all__ = ["map_wiring", "WiringReport", "RingResponse"]


@dataclass(frozen=True)
class RingResponse:
    """Where heating ring ``ring`` (bench-file position) acted: ``row`` (None: nothing moved), ``column``,
    dip shift (nm) and the largest change of the spectrum (transmission units)."""

    ring: tuple
    row: int | None
    column: int | None
    shift_nm: float
    change: float

    @property
    def ok(self) -> bool:
        return self.row == self.ring[0] and self.column == self.ring[1]


@dataclass
class WiringReport:
    """What the wiring map found: every heater's response and the row each meter channel really sees."""

    responses: list
    row_channels: dict = field(default_factory=dict)  # file row -> row actually seen through its meter channel

    @property
    def ok(self) -> bool:
        return all(r.ok for r in self.responses)

    def problems(self, config) -> list[str]:
        """One line per miswired or silent channel, naming the bench-file channel."""
        out = []
        for i, seen in self.row_channels.items():
            if seen is not None and seen != i:
                out.append(
                    f"meter channel {config.row_refs[i]} (row {i}) sees the light of row {seen}: swap the "
                    "fibres or fix [detector] channels"
                )
        moved_rows = {i for i, seen in self.row_channels.items() if seen is not None and seen != i}
        for r in self.responses:
            ref = config.heater_refs[r.ring[0]][r.ring[1]]
            if r.row is None:
                out.append(
                    f"heater channel {ref} (ring {r.ring}): no row responded - open heater, unconnected "
                    "channel or no light"
                )
            elif not r.ok and not (r.ring[0] in moved_rows and r.column == r.ring[1]):
                out.append(
                    f"heater channel {ref} (ring {r.ring}) heats ring ({r.row}, {r.column}): fix the heater "
                    "wiring or [heaters] channels"
                )
        return out

    def table(self) -> list[str]:
        lines = ["ring     acts on    dip shift   change"]
        for r in self.responses:
            where = "-" if r.row is None else f"({r.row}, {r.column})"
            lines.append(
                f"{str(r.ring):8s} {where:10s} {r.shift_nm:+8.3f} nm  {r.change:.3f}"
                + ("" if r.ok else "   <- differs from the bench file")
            )
        return lines


def _dips(grid, spectrum) -> np.ndarray:
    return np.sort(find_dips(grid, spectrum))


def map_wiring(chip, *, heat_fraction: float = 0.1, min_change: float = 0.05) -> WiringReport:
    """Heat every ring in turn at ``heat_fraction`` x P_max; a row counts as responding when its spectrum
    changes by more than ``min_change`` (transmission units). Leaves every heater at zero."""
    grid = scan_grid(chip.channel_wavelengths_nm)
    zero = np.zeros((chip.rows, chip.cols))
    chip.set_controls(zero)
    cold = np.asarray(chip.read_spectra(grid))
    cold_dips = [_dips(grid, s) for s in cold]
    responses = []
    for ring in [(i, j) for i in range(chip.rows) for j in range(chip.cols)]:
        p = zero.copy()
        p[ring] = heat_fraction * float(chip.limits.p_max_mA2[ring])
        chip.set_controls(p)  # a heater fault raises here; the BenchChip's safe state takes over
        hot = np.asarray(chip.read_spectra(grid))
        change = np.max(np.abs(hot - cold), axis=1)
        row = int(np.argmax(change))
        if change[row] < min_change:
            responses.append(RingResponse(ring, None, None, 0.0, float(change[row])))
            continue
        column, shift = _moved_dip(grid, cold[row], hot[row], cold_dips[row])
        responses.append(RingResponse(ring, row, column, shift, float(change[row])))
    chip.set_controls(zero)
    seen: dict = {}
    for i in range(chip.rows):
        rows = {r.row for r in responses if r.ring[0] == i and r.row is not None}
        seen[i] = rows.pop() if len(rows) == 1 else None
    return WiringReport(responses, seen)


def _moved_dip(grid, cold, hot, cold_dips) -> tuple[int | None, float]:
    """Column (index of the cold dip, in wavelength order) whose neighbourhood changed most, and its shift (nm)."""
    if len(cold_dips) == 0:
        return None, 0.0
    diff = np.abs(hot - cold)
    k = int(np.argmin(np.abs(cold_dips - grid[int(np.argmax(diff))])))
    hot_dips = _dips(grid, hot)
    shift = (
        float(np.min(hot_dips - cold_dips[k], initial=np.inf, where=hot_dips >= cold_dips[k] - 0.01))
        if len(hot_dips)
        else 0.0
    )
    return k, shift if np.isfinite(shift) else 0.0
