"""The channel plan: laser wavelengths under which every ring of the chip can reach its targets (issue 13).

``make_plan(chip, model)`` identifies every ring (:func:`chil.control.identify.identify`, unless a
``ring_map`` is given), then chooses one laser wavelength per column within the lasers' tuning range
such that

* every ring of the column reaches its initialisation point (resonance on its laser) with P >= 0 and
  the whole target range within its heater's reach, using the next resonance order (one FSR red or
  blue of the identified one) where the heater range allows;
* the channels stay ``min_spacing_linewidths`` line widths apart and increase from column to
  column;
* no resonance order of any ring of a row sits within ``guard_linewidths`` line widths of another
  channel at its operating point.

The search scores every candidate wavelength of every column (usable rings first, then the
smallest left-branch margin, then little heating and a small move from the nominal channel), then
picks one per column by dynamic programming over the spacing constraint, re-evaluates the crosstalk
heat at the chosen operating points and repeats. Where no plan makes every ring reachable the plan
says so before anything is programmed: ``plan.feasibility()`` names the rings, why, and the interval
of weights each can still reach. With fixed lasers the plan is the present channels, evaluated.

``apply_plan(chip, plan)`` tunes the lasers (``chip.set_channel_wavelengths``);
``initialise(chip, model, plan=plan)`` then aligns every ring from its identified resonance.
Plans are frozen, saved as JSON (``PLAN_SCHEMA``, atomic writes) and loaded with validation.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from chil.chip import Chip, LimitError, check_wavelengths
from chil.files import atomic_write_text, to_jsonable

from .identify import RingMap, identify
from .model import OneRingModel
from .plan_search import RingPhysics, banded_path, best_path, column_candidates, distant_penalty, evaluate, pair_penalty

__all__ = ["PLAN_SCHEMA", "ChannelPlan", "RingReach", "PlanFeasibility", "make_plan", "apply_plan", "TARGET_RANGE"]

PLAN_SCHEMA = "chil.channel-plan/1"

#: Stand-in FSR (nm) for rings whose FSR the identification did not see: other orders out of every window.
UNKNOWN_FSR_NM = 1e6

#: Weights the plan makes reachable by default: the range of chil's random targets.
TARGET_RANGE = (0.05, 0.90)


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

    @property
    def shape(self) -> tuple:
        return self.reachable.shape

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
        measured to feel (:func:`chil.control.initialise.with_crosstalk`)."""
        from .initialise import with_crosstalk

        s = self.ring_map.ring_shift_nm_per_mA2()
        b = np.nan_to_num((self.wavelengths_nm[None, :] - self.cold_nm) / s, nan=0.0)
        return np.clip(with_crosstalk(b, self.ring_map.ring_crosstalk()), 0.0, p_max_mA2)

    # ------------------------------------------------------------------ report
    def report(self) -> str:
        """A readable summary: channels, every ring's order, heating, margin and reach, and the verdict."""
        m = self.ring_map
        lo, hi = self.target_range
        lines = [
            f"channel plan for a {self.shape[0]} x {self.shape[1]} bank: "
            + ("every ring reaches" if self.feasible else f"{len(self.unreachable_rings())} ring(s) cannot reach")
            + f" weights {lo:g}..{hi:g}",
            f"identification: {m.counters.spectra} spectra, {m.counters.bench_time_s:.1f} s bench time; "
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
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"{source}: not valid JSON ({e})") from None
        if not isinstance(d, dict) or d.get("schema") != PLAN_SCHEMA:
            raise ValueError(
                f'{source}: not a chil channel plan (expected "schema": "{PLAN_SCHEMA}"); '
                "make one with `chil plan --out FILE`"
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
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"{source}: malformed channel plan ({e})") from None
        rows, cols = plan.reachable.shape if plan.reachable.ndim == 2 else (0, 0)
        if plan.wavelengths_nm.shape != (cols,) or plan.cold_nm.shape != (rows, cols) or rows == 0:
            raise ValueError(
                f"{source}: channel plan arrays disagree in shape (wavelengths "
                f"{plan.wavelengths_nm.shape}, rings {plan.cold_nm.shape})"
            )
        return plan

    @classmethod
    def load(cls, path) -> ChannelPlan:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"plan file {p} does not exist; create one with `chil plan --out {p}`")
        return cls.from_json(p.read_text(), source=str(p))


def _ring_physics(chip: Chip, model: OneRingModel, rmap: RingMap) -> RingPhysics:
    s = (
        rmap.shift_per_mA2_nm
        if np.isfinite(rmap.shift_per_mA2_nm) and rmap.shift_per_mA2_nm > 0
        else model.gamma_nm_per_mA2
    )
    fsr = rmap.ring_fsr_nm()
    depth = np.array(rmap.depth, dtype=float)
    typical = float(np.nanmedian(depth)) if np.any(np.isfinite(depth)) else 0.95
    depth = np.clip(np.where(np.isfinite(depth) & (rmap.confidence >= 0.5), depth, typical), 0.5, 0.999)
    fwhm = rmap.fwhm_nm if np.isfinite(rmap.fwhm_nm) else 2 * 0.6495 * model.gamma_nm_per_mA2 / model.g_max_per_mA2
    # each heater's reach, less what its uncertain tuning efficiency may cost: 2 % where the ring's own
    # shift was measured, 1.5 x the chip's measured spread of tuning efficiencies (2-6 %) where it was not
    ok = rmap.ring_shift_measured()
    measured = np.asarray(rmap.ring_shift_per_mA2_nm, dtype=float)[ok]
    spread = 1.4826 * float(np.median(np.abs(measured / np.median(measured) - 1))) if measured.size >= 4 else 0.05
    reach = rmap.ring_shift_nm_per_mA2() * np.asarray(chip.limits.p_max_mA2, float)
    reach = reach * (1.0 - np.where(ok, 0.02, float(np.clip(1.5 * spread, 0.02, 0.06))))
    # an FSR never seen (no ring showed two orders in the scan): only the identified orders are used, and
    # other orders cannot be checked against the channels (the plan says so in its notes)
    return RingPhysics(
        lambda0_nm=rmap.lambda0_nm,
        fsr_nm=np.where(np.isfinite(fsr), fsr, UNKNOWN_FSR_NM),
        depth=depth,
        fwhm_nm=fwhm,
        reach_nm=reach,
        shift_per_mA2_nm=s,
        crosstalk_fraction=rmap.ring_crosstalk(),
        found=rmap.found,
        heater_ohm=chip.limits.heater_resistance_ohm,
        budget_mW=chip.limits.total_power_mW,
    )


def _candidates(chip: Chip, phys: RingPhysics, nominal, tune: bool, step_nm: float | None) -> list:
    tuning = chip.laser_tuning if tune else None
    if tuning is None:
        return [np.array([v]) for v in nominal]
    step = max(float(tuning.step_nm), step_nm if step_nm is not None else phys.fwhm_nm / 8)
    out = []
    for j, v in enumerate(nominal):  # the feasible set repeats every FSR: +-0.6 FSR covers every option
        fsr = float(np.median(phys.fsr_nm[:, j]))
        fsr = fsr if fsr < UNKNOWN_FSR_NM / 2 else 5.0  # FSR not measured: search +-3 nm
        lo, hi = (
            max(float(np.broadcast_to(tuning.min_nm, nominal.shape)[j]), v - 0.6 * fsr),
            min(float(np.broadcast_to(tuning.max_nm, nominal.shape)[j]), v + 0.6 * fsr),
        )
        out.append(np.arange(lo, hi + step / 2, step) if hi >= lo else np.array([v]))
    return out


def make_plan(
    chip: Chip,
    model: OneRingModel,
    *,
    ring_map: RingMap | None = None,
    target_range=TARGET_RANGE,
    tune: bool = True,
    guard_linewidths: float = 2.5,
    min_spacing_linewidths: float = 3.0,
    margin_nm: float = 0.04,
    cap_nm: float = 0.3,
    step_nm: float | None = None,
    rounds: int = 5,
) -> ChannelPlan:
    """The channel plan of ``chip`` (see the module docstring); identifies the rings unless ``ring_map``.

    target_range : (low, high) weights every ring must reach. tune : choose new wavelengths (False: keep
    the present channels and only evaluate them). guard_linewidths / min_spacing_linewidths : see the
    module docstring. margin_nm : safety margin on the heater range and P >= 0. cap_nm : left-branch
    margin beyond which a candidate is not preferred further. step_nm : search step (default line width / 8).
    """
    lo, hi = (float(v) for v in target_range)
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"target_range must satisfy 0 <= low < high <= 1, got {target_range}")
    rmap = identify(chip, model) if ring_map is None else ring_map
    if rmap.shape != (chip.rows, chip.cols):
        raise ValueError(f"ring map is {rmap.shape}; this chip is {chip.rows} x {chip.cols}")
    phys = _ring_physics(chip, model, rmap)
    nominal = np.asarray(chip.channel_wavelengths_nm, dtype=float)
    d_lo, d_hi = phys.detuning_nm(lo), phys.detuning_nm(hi)
    lams = _candidates(chip, phys, nominal, tune, step_nm)
    w = phys.fwhm_nm
    xt = phys.crosstalk_fraction * 0.5 * float(np.mean(phys.reach_nm)) * (phys.lambda0_nm.size - 1)
    penalty = [np.zeros(len(v)) for v in lams]
    spacing = min_spacing_linewidths * w if len(lams[0]) > 1 else 0.0  # fixed lasers: as they are
    pairs = [
        pair_penalty(
            phys,
            j - 1,
            j,
            lams[j - 1],
            lams[j],
            d_hi,
            min_spacing_nm=spacing,
            guard_nm=guard_linewidths * w,
            nominal_spacing_nm=float(nominal[j] - nominal[j - 1]),
        )
        for j in range(1, chip.cols)
    ]
    fsr_min = float(np.nanmin(phys.fsr_nm)) if np.any(np.isfinite(phys.fsr_nm)) else np.inf
    band = fsr_min - 2 * guard_linewidths * w - float(np.max(d_hi))
    lam = None
    for _ in range(max(1, int(rounds))):
        cols = [
            column_candidates(phys, j, lams[j], xt, d_lo, d_hi, m0=margin_nm, cap_nm=cap_nm, nominal_nm=nominal[j])
            for j in range(chip.cols)
        ]
        scores = [c[0] + p for c, p in zip(cols, penalty, strict=True)]
        banded = band >= (chip.cols - 1) * spacing and len(lams[0]) > 1
        idx, _ = banded_path(scores, pairs, lams, band, 0.1) if banded else best_path(scores, pairs)
        new = np.array([lams[j][k] for j, k in enumerate(idx)])
        order = np.stack([cols[j][1][:, k] for j, k in enumerate(idx)], axis=1)
        ev = evaluate(phys, new, order, xt, (lo, hi), guard_nm=guard_linewidths * w, m0=margin_nm)
        p = ev["p_mid_mA2"]
        xt_new = phys.crosstalk_fraction * phys.shift_per_mA2_nm * (p.sum() - p)
        collide = np.any(ev["collision"], axis=0)
        # the next round scores every candidate against the other columns' present channels too (the
        # dynamic programme sees only neighbouring columns)
        penalty = [
            np.minimum(penalty[j], distant_penalty(phys, j, lams[j], new, d_hi, guard_nm=guard_linewidths * w))
            for j in range(chip.cols)
        ]
        settled = lam is not None and np.allclose(new, lam) and np.allclose(xt_new, xt, atol=0.01) and not collide.any()
        lam, xt = new, xt_new
        if settled:
            break
    assert lam is not None
    ev = evaluate(phys, lam, order, xt, (lo, hi), guard_nm=guard_linewidths * w, m0=margin_nm)
    tol = 2e-3
    reachable = (
        phys.found
        & (ev["usable"] >= 0)
        & (ev["weight_min"] <= lo + tol)
        & (ev["weight_max"] >= hi - tol)
        & ~ev["collision"]
    )
    reasons = _reasons(phys, lam, ev, reachable, (lo, hi), margin_nm)
    if chip.laser_tuning is not None and tune:
        lam = check_wavelengths(lam, cols=chip.cols, tuning=chip.laser_tuning)
    notes = []
    if not np.all(np.isfinite(rmap.ring_fsr_nm())):
        notes.append(
            "the FSR was not measured (no ring showed two resonance orders in the scan): only the "
            "identified orders are used and other orders are not checked against the channels"
        )
    power = float(np.sum(phys.heater_ohm * np.clip(ev["heat_lo"], 0, None) / phys.shift_per_mA2_nm) * 1e-3)
    if power > phys.budget_mW:
        notes.append(
            f"all rings on their lasers need about {power:.0f} mW of heater power, above the budget of "
            f"{phys.budget_mW:.0f} mW"
        )
    return ChannelPlan(
        wavelengths_nm=lam,
        nominal_nm=nominal,
        order=order.astype(int),
        cold_nm=ev["cold"],
        heat_nm=ev["heat_lo"],
        margin_nm=ev["margin"],
        weight_min=ev["weight_min"],
        weight_max=ev["weight_max"],
        reachable=reachable,
        reasons=reasons,
        crosstalk_heat_nm=xt,
        target_range=(lo, hi),
        ring_map=rmap,
        tunable=bool(chip.laser_tuning is not None and tune),
        options={
            "guard_linewidths": guard_linewidths,
            "min_spacing_linewidths": min_spacing_linewidths,
            "margin_nm": margin_nm,
            "delta_hi_nm": d_hi,
            "delta_lo_nm": d_lo,
        },
        notes=tuple(notes),
    )


def _reasons(phys: RingPhysics, lam, ev, reachable, target_range, m0) -> tuple:
    lo, hi = target_range
    out = []
    for i in range(reachable.shape[0]):
        row = []
        for j in range(reachable.shape[1]):
            if reachable[i, j]:
                row.append("")
                continue
            heat, reach = float(ev["heat_lo"][i, j]), float(phys.reach_nm[i, j])
            if not phys.found[i, j]:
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


def apply_plan(chip: Chip, plan: ChannelPlan) -> None:
    """Tune the chip's lasers to the plan's channels (nothing to do if they are there already).

    Raises LimitError (nothing tuned) when the plan moves channels and the lasers are fixed or out of
    range, ValueError when the plan is for another bank shape.
    """
    if plan.shape != (chip.rows, chip.cols):
        raise ValueError(
            f"the plan is for a {plan.shape[0]} x {plan.shape[1]} bank; this chip is {chip.rows} x {chip.cols}"
        )
    if np.allclose(plan.wavelengths_nm, chip.channel_wavelengths_nm, atol=1e-6):
        return
    if chip.laser_tuning is None:
        raise LimitError("the plan moves the channels but this chip's lasers are fixed; nothing was tuned")
    chip.set_channel_wavelengths(plan.wavelengths_nm)
