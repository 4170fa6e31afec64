"""The front door: ``chil.prepare(chip) -> Session``, then ``session.program(target)``.

    import chil
    from chil.twin import make_twin, paper_4x4

    session = chil.prepare(make_twin(paper_4x4(), seed=0))     # model, (bring-up,) initialisation
    result = session.program(target)                            # the default method
    session.save("prep.json")                                   # the whole preparation, to reuse it

:func:`prepare` is the one way to get a cold chip ready to program, on the twin and on the bench alike
(its steps live in :mod:`chil.control.bringup`); a :class:`Session` holds what it produced and programs,
tracks, reports and saves against it.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from chil.chip import Chip, Counters
from chil.control.bringup.findings import Finding, summary
from chil.control.bringup.initialise import InitResult
from chil.control.bringup.plan.channel_plan import ChannelPlan
from chil.control.bringup.preparation import BRINGUPS, DEFAULT_BRINGUP, PREPARATIONS, prepare_steps
from chil.control.model.one_ring import OneRingModel
from chil.control.program import program
from chil.control.registry import DEFAULT_METHOD
from chil.control.result import ProgramResult
from chil.files import atomic_write_text, parse_record, read_text_file, to_jsonable

__all__ = ["prepare", "Session", "SESSION_SCHEMA", "BRINGUPS", "PREPARATIONS"]

SESSION_SCHEMA = "chil.session/1"


@dataclass(frozen=True)
class Session:
    """A prepared chip: everything :func:`prepare` measured, and what to do with it.

    chip : the chip (a twin or a lab bench) it was prepared on; model : the one-ring model;
    init : the initialisation (every ring on its laser); plan : the channel plan applied, or None;
    calibration : what the preparation cost (counters: readings, spectra, lab time); preparation : how it
    was prepared ("check: fast" / "check: bring-up auto" / "check: bring-up fixed" where the default decided,
    "fast", "paper", "bring-up auto", "bring-up fixed", "plan file", "loaded", "failed"); cost : per part of a
    preparation without a plan, the CPU seconds of this process ("model", "init") and the chip's counters
    ("model_counters", "init_counters"); findings : what the preparation checked, decided and found
    (:class:`chil.control.bringup.findings.Finding`; the problems among them are named in every result's message).
    """

    chip: Chip
    model: OneRingModel
    init: InitResult
    plan: ChannelPlan | None
    calibration: Counters
    preparation: str = "fast"
    cost: dict = field(default_factory=dict)
    findings: tuple = ()

    def program(self, target, *, method: str = DEFAULT_METHOD, **options) -> ProgramResult:
        """Program ``target`` (…, rows, cols) from the initialisation with ``method``.

        ``options``: anything :func:`chil.control.program.program` takes (the stop rule's fields, the
        method's hyperparameters, ``callback``, ``n_average``, ``p0_mA2`` to start elsewhere, ...).
        """
        kwargs = {"p0_mA2": self.init.p_mA2, "calibration": self.calibration, "plan": self.plan, **options}
        res = program(self.chip, target, self.model, method=method, **kwargs)
        told = summary(self.findings)
        return dataclasses.replace(res, message=f"{res.message}; {told}") if told else res

    def track(self, target, *, duration_s: float, compute, **kwargs):
        """Keep ``target`` programmed for ``duration_s`` of lab time while ``compute(chip, seconds)`` uses the chip
        (:func:`chil.control.tracking.track.track`; ``kwargs``: ``config``, ``probe``)."""
        from chil.control.tracking.track import track

        return track(self.chip, target, self.model, duration_s=duration_s, compute=compute, **kwargs)

    def on(self, chip: Chip) -> Session:
        """This preparation used on another chip of the same design (e.g. a batched twin of the same fabricated
        bank, or the bench reconnected)."""
        _check_shape(chip, self.init.p_mA2.shape[-2:], "the session")
        return dataclasses.replace(self, chip=chip)

    def report(self) -> str:
        """What the preparation did and found, for people."""
        m, c = self.model, self.calibration
        lines = [
            f"preparation    {self.preparation} on a {self.chip.rows} x {self.chip.cols} bank",
            f"one-ring model ring {m.ring}: gamma = {m.gamma_nm_per_mA2:.5f} nm/mA^2, "
            f"|dW/dP| in [{m.g_min_per_mA2:.4f}, {m.g_max_per_mA2:.4f}] /mA^2",
            f"initialisation every ring on its laser at P = {np.min(self.init.p_mA2):.2f}-"
            f"{np.max(self.init.p_mA2):.2f} mA^2 (heater currents {np.sqrt(np.min(self.init.p_mA2)):.2f}-"
            f"{np.sqrt(np.max(self.init.p_mA2)):.2f} mA)",
            f"cost           {c.readings} readings, {c.spectra} spectra, {c.lab_time_s:.1f} s of lab time",
        ]
        if self.findings:
            lines.append("findings       " + "\n               ".join(f.text() for f in self.findings))
        if self.plan is not None:
            lines.append("channel plan   " + self.plan.report().replace("\n", "\n               "))
        return "\n".join(lines)

    def as_dict(self) -> dict:
        """The whole preparation as plain data (what :meth:`save` writes)."""
        chip = self.chip
        return {
            "schema": SESSION_SCHEMA,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "preparation": self.preparation,
            "chip": {
                "kind": type(chip).__name__,
                "rows": chip.rows,
                "cols": chip.cols,
                "channel_wavelengths_nm": np.asarray(chip.channel_wavelengths_nm, dtype=float),
            },
            "model": json.loads(self.model.to_json()),
            "init": {
                "p_mA2": np.asarray(self.init.p_mA2, dtype=float),
                "lambda0_nm": np.asarray(self.init.lambda0_nm, dtype=float),
                "alignment_bits": None if self.init.chil is None else float(self.init.chil.bits),
            },
            "plan": None if self.plan is None else self.plan.as_dict(),
            "calibration": self.calibration.as_dict(),
            "findings": [f.as_dict() for f in self.findings],
        }

    def save(self, path, **extra) -> None:
        """Write the whole preparation to ``path`` (JSON, atomically) so that :meth:`load` can reuse it; ``extra``:
        more top-level fields (e.g. the chip's identity and the readings a reuse is checked against,
        :func:`chil.recheck.reference`), which :meth:`load` ignores."""
        atomic_write_text(path, json.dumps(to_jsonable(self.as_dict() | extra), indent=1))

    @classmethod
    def load(cls, path, chip: Chip) -> Session:
        """The preparation saved at ``path``, on ``chip`` (same bank shape); a saved channel plan is applied to
        the chip's lasers. A ValueError names the file and the field that is wrong."""
        text = read_text_file(path, what="preparation", how_to_make="write one with Session.save or `chil calibrate`")
        d = parse_record(text, schema=SESSION_SCHEMA, what="preparation", source=str(path))
        return _from_dict(d, chip, source=str(path))


def _check_shape(chip: Chip, shape, source: str) -> None:
    if tuple(shape) != (chip.rows, chip.cols):
        raise ValueError(
            f"{source} is for a {shape[0]} x {shape[1]} bank; this chip is {chip.rows} x {chip.cols} (rows x cols)"
        )


def _from_dict(d: dict, chip: Chip, *, source: str) -> Session:
    try:
        model = OneRingModel.from_json(json.dumps(d["model"]), source=f"{source} (model)")
        init_d, cal = d["init"], d["calibration"]
        p = np.asarray(init_d["p_mA2"], dtype=float)
        lam0 = np.asarray(init_d["lambda0_nm"], dtype=float)
        counters = Counters(
            readings=int(cal["readings"]),
            spectra=int(cal["spectra"]),
            control_updates=int(cal["control_updates"]),
            lab_time_s=float(cal["lab_time_s"]),
        )
    except (KeyError, TypeError) as e:
        raise ValueError(f"{source}: missing or malformed field {e}") from None
    _check_shape(chip, p.shape, source)
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError(f"{source}: init.p_mA2 must hold finite controls >= 0 mA^2")
    plan = None
    if d.get("plan") is not None:
        from chil.control.bringup.plan.make_plan import apply_plan

        plan = ChannelPlan.from_json(json.dumps(d["plan"]), source=f"{source} (plan)")
        apply_plan(chip, plan)
    empty = np.empty((0, 0))
    init = InitResult(
        p_mA2=p,
        lambda0_nm=lam0,
        chil=None,
        wavelength_nm=np.empty(0),
        spectra_cold=empty,
        spectra_aligned=empty,
        counters=Counters(),
    )
    findings = tuple(Finding.from_dict(f) for f in d.get("findings", ()))
    return Session(
        chip=chip, model=model, init=init, plan=plan, calibration=counters, preparation="loaded", findings=findings
    )


def prepare(
    chip: Chip,
    *,
    bringup: str = DEFAULT_BRINGUP,
    plan: ChannelPlan | str | Path | None = None,
    model: OneRingModel | None = None,
    preparation: str = "fast",
    spectral_rounds: int = 4,
    code: str = "binary",
    economy: bool = False,
) -> Session:
    """Get a cold ``chip`` ready to program, through its interface only: what ``chil program`` runs first.

    bringup : "check" (the default: decide from the cold spectra, the one-ring model and the initialisation
        whether the chip needs ring identification and a channel plan, and bring it up where it does, with the
        lasers tuned where they are tunable; :mod:`chil.control.bringup.cold_check`); "none" (initialise at the
        present channels, rings assigned to dips by the paper's procedure: the paper's reproductions); "auto"
        (always identify every ring, choose a channel plan and tune the lasers to it); "fixed" (identify and plan
        at the present lasers). No measurement of the chip raises: what went wrong is in ``session.findings``
        and in the message of every result.
    plan : a :class:`ChannelPlan` or the path of a plan file written by ``chil plan``, applied to the lasers;
        every ring is then initialised from its identified resonance.
    model : a one-ring model to use instead of characterising one ring.
    preparation : without a plan, "fast" (the default: one cold spectrum per row for the model and the
        initialisation, readings where they suffice) or "paper" (Supplementary 4-5 as the paper's figures
        use them); see :mod:`chil.control.bringup.preparation`.
    code, economy : options of a bring-up where one is made (:func:`chil.control.bringup.bring_up.bring_up`):
        the identification's heater code ("binary", the default, or "levels": 1 + P sweeps) and the economy
        bring-up (one cold sweep shared, one spectral correction); fewer spectra, lower yield on 8 x 8
        (docs/bring-up.md section 11), so not the default.
    """
    start = chip.counters.snapshot()
    steps = prepare_steps(
        chip,
        bringup=bringup,
        plan=plan,
        model=model,
        preparation=preparation,
        spectral_rounds=spectral_rounds,
        code=code,
        economy=economy,
    )
    return Session(
        chip=chip,
        model=steps.model,
        init=steps.init,
        plan=steps.plan,
        calibration=chip.counters.since(start),
        preparation=steps.how,
        cost=steps.cost,
        findings=steps.findings,
    )
