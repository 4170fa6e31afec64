"""The channel plan as data: a frozen :class:`ChannelPlan`, its per-ring reach, its report and its JSON.

:func:`chil.control.bringup.plan.make_plan.make_plan` makes one; this module holds what a plan is (every array
(rows, cols) per ring), how it reports the rings it rules out (:class:`PlanFeasibility`,
:class:`RingReach`) and how it is saved and loaded (``PLAN_SCHEMA``, atomic writes, validation).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from chil.control.bringup.dip_corrector import with_crosstalk
from chil.control.bringup.identify.identify import RingMap
from chil.files import atomic_write_text, parse_record, read_text_file, to_jsonable

__all__ = ["PLAN_SCHEMA", "TARGET_RANGE", "ChannelPlan", "PlanFeasibility", "RingReach"]

PLAN_SCHEMA = "chil.channel-plan/1"

#: Weights the plan makes reachable by default: the range of chil's random targets.
TARGET_RANGE = (0.05, 0.90)


def _parked(value) -> np.ndarray | None:
    """A plan file's ``parked_mA2`` (controls >= 0, -1 where not parked) as the plan holds it (NaN where not)."""
    if value is None:
        return None
    a = np.asarray(value, dtype=float)
    return np.where(a >= 0, a, np.nan)


@dataclass(frozen=True)
class RingReach:
    """Feasibility of one ring under a plan: its resonance order, heating, margin and reachable weights."""

    ring: tuple
    reachable: bool
    order: int
    cold_nm: float
    heat_nm: tuple  # red shift needed for the resonance on the laser, and for the top of the target range
    margin_nm: float
    weight_range: tuple  # (lowest, highest) weight it can reach at its channel
    reason: str = ""

    def as_dict(self) -> dict:
        return {
            "ring": list(self.ring),
            "reachable": self.reachable,
            "order": self.order,
            "cold_nm": self.cold_nm,
            "heat_nm": list(self.heat_nm),
            "margin_nm": self.margin_nm,
            "weight_range": list(self.weight_range),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class PlanFeasibility:
    """The per-ring report of a plan: ``feasible`` when every ring reaches the whole target range."""

    feasible: bool
    target_range: tuple
    rings: tuple

    @property
    def unreachable(self) -> tuple:
        return tuple(r for r in self.rings if not r.reachable)

    def as_dict(self) -> dict:
        return {
            "feasible": self.feasible,
            "target_range": list(self.target_range),
            "unreachable": [r.as_dict() for r in self.unreachable],
            "rings": [r.as_dict() for r in self.rings],
        }


@dataclass(frozen=True, eq=False)
class ChannelPlan:
    """Channel wavelengths and, per ring (arrays (rows, cols)), the resonance order it uses and its reach."""

    wavelengths_nm: np.ndarray
    nominal_nm: np.ndarray
    order: np.ndarray
    cold_nm: np.ndarray  # cold resonance of the order each ring uses
    heat_nm: np.ndarray  # red shift that puts the resonance on the laser (crosstalk of the others included)
    margin_nm: np.ndarray
    weight_min: np.ndarray
    weight_max: np.ndarray
    reachable: np.ndarray
    reasons: tuple
    crosstalk_heat_nm: np.ndarray
    target_range: tuple
    ring_map: RingMap
    tunable: bool
    options: dict = field(default_factory=dict)
    notes: tuple = ()
    parked_mA2: np.ndarray | None = None  # rings ruled out for the heater budget: their held controls (NaN: not parked)

    @property
    def shape(self) -> tuple:
        return self.reachable.shape

    def parked(self) -> np.ndarray:
        """(rows, cols) bool: the rings the plan ruled out for the heater budget and holds at ``parked_mA2``."""
        return np.zeros(self.shape, bool) if self.parked_mA2 is None else np.isfinite(self.parked_mA2)

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.reachable))

    def right_branch_rings(self) -> list:
        """(row, col) of reachable rings whose top of the target range needs the right branch (resonance
        pushed past the laser: ChiL's branch switch, Supplementary 7) -- negative left-branch margin."""
        return [tuple(int(v) for v in ij) for ij in np.argwhere(self.reachable & (self.margin_nm < 0))]

    def unreachable_rings(self) -> list:
        """(row, col) of every ring that cannot reach the whole target range under this plan."""
        return [tuple(int(v) for v in ij) for ij in np.argwhere(~self.reachable)]

    def feasibility(self) -> PlanFeasibility:
        rows = []
        for i, j in np.ndindex(self.shape):
            rows.append(
                RingReach(
                    ring=(i, j),
                    reachable=bool(self.reachable[i, j]),
                    order=int(self.order[i, j]),
                    cold_nm=float(self.cold_nm[i, j]),
                    heat_nm=(float(self.heat_nm[i, j]), float(self.heat_nm[i, j] - self._d_hi(i, j))),
                    margin_nm=float(self.margin_nm[i, j]),
                    weight_range=(float(self.weight_min[i, j]), float(self.weight_max[i, j])),
                    reason=self.reasons[i][j],
                )
            )
        return PlanFeasibility(feasible=self.feasible, target_range=tuple(self.target_range), rings=tuple(rows))

    def _d_hi(self, i, j) -> float:
        return float(self.options.get("delta_hi_nm", np.zeros(self.shape))[i][j])

    def initial_controls_mA2(self, *, p_max_mA2) -> np.ndarray:
        """Controls (mA^2) that put every ring's resonance on its laser with the crosstalk each ring was
        measured to feel (:func:`chil.control.bringup.dip_corrector.with_crosstalk`)."""

        s = self.ring_map.ring_shift_nm_per_mA2()
        b = np.nan_to_num((self.wavelengths_nm[None, :] - self.cold_nm) / s, nan=0.0)
        held = self.parked()
        p = np.clip(with_crosstalk(np.where(held, 0.0, b), self.ring_map.ring_crosstalk()), 0.0, p_max_mA2)
        return p if self.parked_mA2 is None else np.where(held, np.nan_to_num(self.parked_mA2), p)

    # ------------------------------------------------------------------ report
    def report(self) -> str:
        """A readable summary: channels, every ring's order, heating, margin and reach, and the verdict."""
        m = self.ring_map
        lo, hi = self.target_range
        lines = [
            f"channel plan for a {self.shape[0]} x {self.shape[1]} bank: "
            + ("every ring reaches" if self.feasible else f"{len(self.unreachable_rings())} ring(s) cannot reach")
            + f" weights {lo:g}..{hi:g}",
            f"identification: {m.counters.spectra} spectra, {m.counters.lab_time_s:.1f} s lab time; "
            f"line width {m.fwhm_nm * 1e3:.0f} pm, shift {m.shift_per_mA2_nm * 1e3:.2f} pm/mA^2, crosstalk "
            f"{m.crosstalk_fraction * 100:.2f} % per heater, FSR {m.fsr_estimate_nm:.3f} nm",
            "lasers "
            + ("tuned" if self.tunable else "fixed")
            + ": "
            + ", ".join(
                f"{a:.4f}" + (f" (was {b:.4f})" if abs(a - b) > 5e-5 else "")
                for a, b in zip(self.wavelengths_nm, self.nominal_nm, strict=True)
            )
            + " nm",
            "ring     order  cold nm     heat nm  margin nm  weights        status",
        ]
        for r in self.feasibility().rings:
            lines.append(
                f"{str(r.ring):8s} {r.order:+d}    {r.cold_nm:10.4f}  {r.heat_nm[0]:6.3f}  {r.margin_nm:8.3f}"
                f"   {r.weight_range[0]:.3f}..{r.weight_range[1]:.3f}   "
                + (
                    ("ok" if r.margin_nm >= 0 else "ok (top of the range on the right branch)")
                    if r.reachable
                    else f"UNREACHABLE: {r.reason}"
                )
            )
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    # ------------------------------------------------------------------ JSON
    def as_dict(self) -> dict:
        return {
            "schema": PLAN_SCHEMA,
            "wavelengths_nm": self.wavelengths_nm,
            "nominal_nm": self.nominal_nm,
            "order": self.order,
            "cold_nm": self.cold_nm,
            "heat_nm": self.heat_nm,
            "margin_nm": self.margin_nm,
            "weight_min": self.weight_min,
            "weight_max": self.weight_max,
            "reachable": self.reachable,
            "reasons": [list(r) for r in self.reasons],
            "crosstalk_heat_nm": self.crosstalk_heat_nm,
            "target_range": list(self.target_range),
            "tunable": self.tunable,
            "notes": list(self.notes),
            "parked_mA2": None if self.parked_mA2 is None else np.where(self.parked(), self.parked_mA2, -1.0),
            "options": self.options,
            "ring_map": self.ring_map.as_dict(),
            "feasible": self.feasible,
        }

    def to_json(self) -> str:
        return json.dumps(to_jsonable(self.as_dict()), indent=1)

    def save(self, path) -> None:
        atomic_write_text(path, self.to_json())

    @classmethod
    def from_json(cls, text: str, *, source: str = "<string>") -> ChannelPlan:
        d = parse_record(
            text, schema=PLAN_SCHEMA, what="channel plan", source=source, hint="make one with `chil plan --out FILE`"
        )
        need = ["wavelengths_nm", "order", "cold_nm", "heat_nm", "reachable", "ring_map", "target_range"]
        missing = [k for k in need if k not in d]
        if missing:
            raise ValueError(f"{source}: channel plan is missing field(s) {', '.join(missing)}")
        arr = lambda k: np.asarray(d[k], dtype=float)  # noqa: E731
        try:
            plan = cls(
                wavelengths_nm=arr("wavelengths_nm"),
                nominal_nm=arr("nominal_nm"),
                order=np.asarray(d["order"], dtype=int),
                cold_nm=arr("cold_nm"),
                heat_nm=arr("heat_nm"),
                margin_nm=arr("margin_nm"),
                weight_min=arr("weight_min"),
                weight_max=arr("weight_max"),
                reachable=np.asarray(d["reachable"], dtype=bool),
                reasons=tuple(tuple(r) for r in d["reasons"]),
                crosstalk_heat_nm=arr("crosstalk_heat_nm"),
                target_range=tuple(d["target_range"]),
                ring_map=RingMap.from_dict(d["ring_map"]),
                tunable=bool(d.get("tunable", False)),
                options=d.get("options", {}),
                notes=tuple(d.get("notes", ())),
                parked_mA2=_parked(d.get("parked_mA2")),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{source}: malformed channel plan ({e})") from None
        rows, cols = plan.reachable.shape if plan.reachable.ndim == 2 else (0, 0)
        bad_unheated = plan.parked_mA2 is not None and plan.parked_mA2.shape != (rows, cols)
        if plan.wavelengths_nm.shape != (cols,) or plan.cold_nm.shape != (rows, cols) or rows == 0 or bad_unheated:
            raise ValueError(
                f"{source}: channel plan arrays disagree in shape (wavelengths "
                f"{plan.wavelengths_nm.shape}, rings {plan.cold_nm.shape})"
            )
        return plan

    @classmethod
    def load(cls, path) -> ChannelPlan:
        text = read_text_file(path, what="plan", how_to_make=f"create one with `chil plan --out {path}`")
        return cls.from_json(text, source=str(path))
