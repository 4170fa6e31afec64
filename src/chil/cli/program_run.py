"""The body of ``chil program``: one preparation (made, or loaded from ``--prep`` and checked), one or many
targets (``--target``, ``--targets FILE``), one run record per target under ``--record DIR``, resumable.

Record layout: ``DIR/run.json`` (the options, for ``chil resume DIR``), ``DIR/prep.json`` (the preparation,
:meth:`chil.Session.save`, with the chip's identity and the readings a reuse is checked against) and
``DIR/bringup.npz`` (its spectra, for ``chil plot``); one target: ``DIR/result.npz`` and the result in
``DIR/run.json`` (``chil.records.load_program(DIR)``); several: ``DIR/target-000/`` ... one record each. While a
target is programmed its history so far is in ``progress.npz``; an interrupted run resumes from the controls it
had reached, on the saved preparation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from chil.files import atomic_write_npz

__all__ = [
    "identity",
    "load_targets",
    "session_for",
    "save_preparation",
    "program_targets",
    "unconnected",
    "check_plan_file",
    "worst_outcome",
    "Unrecorded",
]


def identity(chip, *, bench_path, preset, rows, cols, seed, params) -> dict:
    """Which chip this is, as far as chil can tell: the twin's recipe, or the bench file and the instruments'
    identities."""
    if bench_path is not None:
        events = getattr(chip, "events", [])
        idn = next((e.get("idn") for e in events if e.get("event") == "connected"), None)
        return {"bench": str(bench_path), "idn": idn}
    return {"twin": {"preset": preset, "rows": rows, "cols": cols, "seed": seed, "params": sorted(params)}}


def _same_chip(saved: dict | None, now: dict, source: str) -> list[str]:
    """What differs between the chip a preparation was saved on and this one: a ValueError for another chip
    (another design or fabrication), notes for the rest (other overrides, other instrument serials)."""
    if not saved:
        return ["the preparation does not say which chip it was saved on"]
    if "twin" in saved and "twin" in now:
        a, b = saved["twin"], now["twin"]
        other = [k for k in ("preset", "rows", "cols", "seed") if a.get(k) != b.get(k)]
        if other:
            raise ValueError(
                f"{source}: saved on another twin ({', '.join(f'{k} {a.get(k)}' for k in other)}); this one has "
                f"{', '.join(f'{k} {b.get(k)}' for k in other)}"
            )
        return [] if a.get("params") == b.get("params") else [f"--param differs: saved {a.get('params')}"]
    if ("twin" in saved) != ("twin" in now):
        raise ValueError(f"{source}: saved on {'the twin' if 'twin' in saved else 'a bench'}; this is another kind")
    return [] if saved.get("idn") == now.get("idn") else ["the instruments answer with other identities"]


def load_targets(target: str, targets_path, shape, rng) -> np.ndarray:
    """The targets (n, rows, cols): ``--targets FILE`` (every matrix of it) or ``--target`` (one)."""
    from chil.cli.common import load_target
    from chil.experiments.targets import load_targets_file

    if targets_path is not None:
        return load_targets_file(targets_path, shape)
    return load_target(target, shape, rng)[None]


def session_for(chip, *, prep_path, model, preparation: dict, ident: dict):
    """``(session, check)``: the preparation loaded from ``prep_path`` and checked on ``chip`` (re-aligned where
    rings moved; ``check`` says what was found), or a new one (``chil.prepare``; ``check`` None)."""
    import json

    from chil.session import Session, prepare

    if prep_path is None:
        return prepare(chip, model=model, **preparation), None
    from chil.recheck import check

    session = Session.load(prep_path, chip)
    d = json.loads(Path(prep_path).read_text())
    notes = _same_chip(d.get("identity"), ident, str(prep_path))
    if d.get("check") is None:
        raise ValueError(f"{prep_path}: field 'check' missing (a preparation saved by chil calibrate has it)")
    session, report = check(session, d["check"], source=str(prep_path))
    report["notes"] = notes
    return session, report


def save_preparation(session, path, *, ident: dict, spectra_folder=None) -> dict:
    """Save the whole preparation with the chip's identity and the reference readings of a later reuse
    (:func:`chil.recheck.reference`); its bring-up spectra go to ``spectra_folder/bringup.npz``."""
    from chil.recheck import reference

    ref = reference(session)
    session.save(path, identity=ident, check=ref)
    init = session.init
    if spectra_folder is not None and np.size(init.spectra_cold):
        atomic_write_npz(
            Path(spectra_folder) / "bringup.npz",
            {
                "wavelength_nm": init.wavelength_nm,
                "spectra_cold": init.spectra_cold,
                "spectra_aligned": init.spectra_aligned,
                "lasers_nm": np.asarray(session.chip.channel_wavelengths_nm, dtype=float),
            },
        )
    return ref


def _resume_from(sub: Path):
    """The controls an interrupted programming run had reached (its progress.npz), or None."""
    from chil.records import read_npz

    f = sub / "progress.npz"
    if not f.is_file():
        return None
    p = read_npz(f, hint="delete it to program this target again from the preparation").get("p_mA2")
    return None if p is None or len(p) == 0 else np.asarray(p[-1], dtype=float)


def program_targets(session, targets, *, folder, resume: bool, method: str, options: dict, config: dict, seed):
    """Program every target from the preparation; with ``folder`` write one record per target (the folder
    itself for one target) and skip, when resuming, the targets whose record is complete. Returns
    ``[(result, record folder or None), ...]``."""
    from chil.metrics import bits_from_rmse
    from chil.progress import task
    from chil.records import RunRecord, load_program, program_callback, record_program

    out: list = []
    many = len(targets) > 1
    with task("programming", total=len(targets)) if many else _nothing() as t:
        for k, target in enumerate(targets):
            sub = None if folder is None else (Path(folder) / f"target-{k:03d}" if many else Path(folder))
            if sub is not None and resume and (sub / "result.npz").is_file() and RunRecord(sub).meta.get("complete"):
                out.append((load_program(sub), sub))
                t.advance(note=f"target {k}: kept from the record")
                continue
            kw = dict(options)
            if sub is not None:
                p0 = _resume_from(sub) if resume else None
                if p0 is not None:
                    kw["p0_mA2"] = p0
                if many or not (sub / "run.json").is_file():
                    RunRecord.create(sub, command="program" if not many else "program target", config=config)
                keep = program_callback(RunRecord(sub))
            with task(f"target {k}: iterations" if many else "programming: iterations") as it:

                def callback(state, it=it, keep=keep if sub is not None else None) -> bool:
                    if keep is not None:
                        keep(state)
                    rmse = state.trace.history().rmse
                    it.advance(note=f"{float(np.max(bits_from_rmse(rmse[-1]))):.2f} bit" if len(rmse) else "")
                    return False

                res = session.program(target, method=method, callback=callback, **kw)
            if sub is not None:
                record_program(
                    sub,
                    res,
                    command="program" if not many else "program target",
                    seed=seed,
                    model=session.model,
                    config={**config, "target_index": k, "resumed_from_progress": "p0_mA2" in kw},
                )
                (sub / "progress.npz").unlink(missing_ok=True)  # the whole history is in result.npz now
            out.append((res, sub))
            t.advance(note=f"target {k}: {res.bits:.2f} bit, {res.outcome.name}")
    return out


class _nothing:
    """A stand-in task for one target (the driver reports its own iterations)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def advance(self, steps: int = 1, *, note: str = "") -> None:
        """Nothing to show."""


def unconnected(bench_path, preset, rows, cols, seed, params):
    """The chip's shape, channels and laser tuning without connecting anything: the bench file's, or the twin's."""
    import types

    if bench_path is None:
        from chil.cli.common import build_params
        from chil.twin import make_twin

        return make_twin(build_params(preset, rows, cols, params), seed=seed)
    from chil.bench import load_bench

    config = load_bench(bench_path)
    return types.SimpleNamespace(
        rows=config.rows,
        cols=config.cols,
        laser_tuning=config.laser_tuning(),
        channel_wavelengths_nm=np.asarray(config.wavelengths_nm, dtype=float),
    )


def check_plan_file(path, chip) -> None:
    """A plan file's channels within the chip's laser tuning ranges (exit 2 naming the file and the field), before
    anything is tuned."""
    from chil.control.bringup.plan.channel_plan import ChannelPlan

    p = Path(path)
    plan = ChannelPlan.from_json(p.read_text(), source=str(p))
    if tuple(plan.shape) != (chip.rows, chip.cols):
        raise ValueError(
            f"{p}: the plan is for a {plan.shape[0]} x {plan.shape[1]} bank; this chip is {chip.rows} x {chip.cols}"
        )
    wl = np.asarray(plan.wavelengths_nm, dtype=float)
    tuning = chip.laser_tuning
    if tuning is None:
        moved = np.flatnonzero(~np.isclose(wl, chip.channel_wavelengths_nm, atol=1e-6))
        for j in moved[:1]:
            raise ValueError(
                f"{p}: wavelengths_nm[{j}] = {wl[j]:.4f} nm moves channel {j}, but this chip's lasers are fixed "
                f"(at {chip.channel_wavelengths_nm[j]:.4f} nm)"
            )
        return
    lo, hi = np.broadcast_to(tuning.min_nm, wl.shape), np.broadcast_to(tuning.max_nm, wl.shape)
    for j in np.flatnonzero((wl < lo - 1e-9) | (wl > hi + 1e-9))[:1]:
        raise ValueError(
            f"{p}: wavelengths_nm[{j}] = {wl[j]:.4f} nm is outside laser {j}'s tuning range "
            f"[{lo[j]:.4f}, {hi[j]:.4f}] nm"
        )


def worst_outcome(runs) -> str:
    """The outcome that decides the exit code of several targets (FAULT, then NOT_REACHED / INFEASIBLE)."""
    names = [res.outcome.name for res, _ in runs]
    return next((n for n in ("FAULT", "NOT_REACHED", "INFEASIBLE") if n in names), "REACHED")


class Unrecorded:
    """No record asked for: an interrupt says that nothing was kept and how to keep it."""

    def __enter__(self):
        return None

    def __exit__(self, exc_type, exc, tb) -> None:
        if isinstance(exc, KeyboardInterrupt):
            exc.add_note("nothing was recorded (give --record DIR to keep an interrupted run and resume it)")
