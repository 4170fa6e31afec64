"""Why the channel plan rules a ring out: one sentence per ring, from the plan's evaluation of it."""

from __future__ import annotations

import numpy as np

from chil.control.bringup.plan.search import RingPhysics

__all__ = ["ring_reasons"]


def ring_reasons(phys: RingPhysics, lam, ev, reachable, target_range, m0, *, parked=None, budget_text="") -> tuple:
    """Per ring (rows of cols strings): why the plan at channels ``lam`` rules it out ("" where reachable) -- parked
    for the heater budget, not identified, red of its laser with the next order out of reach, more heat than its
    heater gives, another resonance on its channel, or the weights its dip and its row's tails leave it."""
    lo, hi = target_range
    out = []
    for i in range(reachable.shape[0]):
        row = []
        for j in range(reachable.shape[1]):
            if reachable[i, j]:
                row.append("")
                continue
            heat, reach = float(ev["heat_lo"][i, j]), float(phys.reach_nm[i, j])
            if parked is not None and np.isfinite(parked[i, j]):
                own = float(phys.heater_ohm[i, j] * max(heat, 0.0) / phys.shift_per_mA2_nm * 1e-3)
                text = (
                    f"ruled out for the heater budget and parked at P = {parked[i, j]:.1f} mA^2 between the channels "
                    f"({budget_text}; on its laser it alone needs {own:.0f} mW)"
                )
            elif not phys.found[i, j]:
                text = (
                    "not identified: no dip of its row moved with its heater (open heater, or no resonance in the scan)"
                )
            elif heat < m0:
                text = (
                    f"its nearest usable resonance sits {-heat:.3f} nm red of channel {lam[j]:.4f} nm and "
                    f"heating only red-shifts it; the next order needs {heat + phys.fsr_nm[i, j]:.2f} nm, the "
                    f"heater gives {reach:.2f} nm"
                )
            elif heat > reach - m0:
                text = f"needs {heat:.2f} nm of red shift to reach its laser; the heater gives {reach:.2f} nm"
            elif ev["collision"][i, j]:
                text = "another resonance of its row sits on its channel at the operating point"
            elif ev["weight_max"][i, j] < hi:
                text = (
                    f"highest weight it reaches is {ev['weight_max'][i, j]:.3f} < {hi:g} (tails of its row's other "
                    f"dips at this channel: transmission {ev['tails'][i, j]:.3f})"
                )
            else:
                text = f"lowest weight it reaches is {ev['weight_min'][i, j]:.3f} > {lo:g} (its dip is not deep enough)"
            row.append(text)
        out.append(tuple(row))
    return tuple(out)
