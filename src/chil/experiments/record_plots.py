"""``chil plot RECORD``: figures for people drawn from any run record, never from a rerun.

* a programming record (``chil program --record DIR``: run.json + result.npz, one folder per target with
  ``--targets``): the precision of every ring at every iteration with the bank's and the requested
  precision, every heater's current (mA) at every iteration, and the final weights against the target;
* its preparation (``prep.json``, ``bringup.npz``) or a preparation file (``chil calibrate --out``): the
  bring-up's spectra (cold, and with every ring on its laser) and the heater currents of the
  initialisation; with a channel plan, the plan;
* a channel plan (``chil plan --out plan.json``): every ring's cold resonance, the channel it is heated to
  and whether it reaches its targets;
* the records of ``chil track`` (tracking.json), ``chil sweep`` (sweep.csv) and ``chil compare``
  (compare.json): their figures again.

Every figure names the record it was drawn from.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["plot_record", "plot_program", "plot_plan", "plot_preparation", "DRAWABLE"]

#: What ``chil plot`` draws, for the message when it is given something else.
DRAWABLE = (
    "a run folder of chil program, track, sweep or compare, a preparation file (chil calibrate) "
    "or a plan file (chil plan)"
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _read_json(path: Path) -> dict:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable JSON record ({e}); chil plot draws {DRAWABLE}") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: not a chil record; chil plot draws {DRAWABLE}")
    return d


def plot_record(path, out=None) -> list[Path]:
    """Draw the record at ``path`` into PNGs in ``out`` (default: ``RECORD/plots``, or ``FILE-plots`` beside a
    file); returns the files written. A ValueError names what is not a drawable record."""
    p = Path(path)
    if p.is_file() and p.name == "run.json":
        p = p.parent
    if not p.exists():
        raise ValueError(f"{p}: no such record; chil plot draws {DRAWABLE}")
    folder = Path(out) if out is not None else (p / "plots" if p.is_dir() else p.with_name(p.stem + "-plots"))
    if p.is_file():
        d = _read_json(p)
        schema = str(d.get("schema", ""))
        if schema.startswith("chil.session"):
            return plot_preparation(d, folder, source=str(p))
        if schema.startswith("chil.channel-plan") or {"wavelengths_nm", "cold_nm", "reachable"} <= set(d):
            return [plot_plan(d, folder / "plan.png", source=str(p))]
        raise ValueError(f"{p}: schema {schema or 'missing'} is not one chil plot draws; it draws {DRAWABLE}")
    run = p / "run.json"
    command = _read_json(run).get("command") if run.is_file() else None
    if command == "program":
        return _program_folder(p, folder)
    if command == "track" or (p / "tracking.json").is_file():
        from chil.experiments.tracking_run import plot_tracking

        d = _read_json(p / "tracking.json")
        runs = [{"summary": m, "series": s} for m, s in zip(d["runs"], d["series"], strict=True)]
        folder.mkdir(parents=True, exist_ok=True)
        plot_tracking(runs, folder / "tracking.png", title=f"from {p}: {d.get('command', '')}")
        return [folder / "tracking.png"]
    if command == "sweep" or (p / "sweep.csv").is_file():
        from chil.experiments.sweeps import plot_yield, read_sweep_csv

        folder.mkdir(parents=True, exist_ok=True)
        plot_yield(read_sweep_csv(p / "sweep.csv"), folder / "yield.png", command=f"from {p}")
        return [folder / "yield.png"]
    if command == "compare" or (p / "compare.json").is_file():
        from chil.experiments.compare import plot_compare

        d = _read_json(p / "compare.json")
        folder.mkdir(parents=True, exist_ok=True)
        plot_compare(d["records"], folder / "compare.png", command=d.get("command") or f"from {p}")
        return [folder / "compare.png"]
    raise ValueError(f"{p}: {'command ' + repr(command) if command else 'no run.json'}: chil plot draws {DRAWABLE}")


def _program_folder(p: Path, folder: Path) -> list[Path]:
    written = []
    if (p / "result.npz").is_file():
        written.append(plot_program(p, folder / "program.png"))
    for sub in sorted(q for q in p.iterdir() if q.is_dir() and q.name.startswith("target-")):
        if (sub / "result.npz").is_file():
            written.append(plot_program(sub, folder / f"{sub.name}.png"))
    if (p / "prep.json").is_file():
        written += plot_preparation(_read_json(p / "prep.json"), folder, source=str(p / "prep.json"), spectra=p)
    if not written:
        raise ValueError(f"{p}: a programming record with nothing recorded yet (no result.npz, no prep.json)")
    return written


def plot_program(record, path) -> Path:
    """Precision per iteration of every ring, heater currents per iteration, final weights vs target (PNG)."""
    from chil.records import load_program

    res = load_program(record)
    h = res.history
    w = np.asarray(h.weights).reshape((len(h), -1) + res.target.shape[-2:])[:, 0]
    p_mA2 = np.asarray(h.p_mA2).reshape(w.shape if w.ndim == 3 else (len(h),) + w.shape[1:])
    t = np.asarray(res.target).reshape((-1,) + res.target.shape[-2:])[0]
    k = np.arange(len(h))
    with np.errstate(divide="ignore"):
        ring_bits = np.minimum(np.log2(1.0 / np.maximum(np.abs(w - t), 1e-12)), 16.0)
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    rows, cols = t.shape
    for i in range(rows):
        for j in range(cols):
            ax[0].plot(k, ring_bits[:, i, j], lw=0.7, alpha=0.6, color=f"C{(i * cols + j) % 10}")
            ax[1].plot(k, np.sqrt(np.clip(p_mA2[:, i, j], 0, None)), lw=0.8, color=f"C{(i * cols + j) % 10}")
    bank = np.asarray(h.bits).reshape(len(h), -1)[:, 0]
    ax[0].plot(k, bank, "k-o", ms=3, lw=1.6, label="bank (RMSE)")
    ax[0].axhline(res.requested_bits, color="k", ls=":", lw=0.8, label=f"requested {res.requested_bits:g} bit")
    ax[0].set(xlabel="iteration", ylabel="precision (bit)", title="every ring (colours) and the bank")
    ax[0].legend(fontsize=7)
    ax[1].set(xlabel="iteration", ylabel="heater current (mA)", title="heater currents I = sqrt(P)")
    ax[2].plot([0, 1], [0, 1], color="0.7", lw=1)
    final = np.asarray(res.weights).reshape((-1,) + t.shape)[0]
    ax[2].scatter(t.ravel(), final.ravel(), s=14)
    ax[2].set(xlabel="target weight", ylabel="measured weight", title=f"result: {float(np.max(res.bits)):.2f} bit")
    fig.suptitle(f"{record}: {res.method}, {res.outcome.name} ({res.stop_reason.name})", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_preparation(d: dict, folder, *, source: str, spectra=None) -> list[Path]:
    """The initialisation's heater currents, the bring-up's spectra (from ``spectra/bringup.npz`` when it is
    there) and the channel plan of a saved preparation (PNGs in ``folder``)."""
    from chil.records import read_npz

    plt = _plt()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    try:
        p = np.asarray(d["init"]["p_mA2"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{source}: field init.p_mA2 missing or malformed: not a chil preparation") from None
    npz = None if spectra is None else Path(spectra) / "bringup.npz"
    s = read_npz(npz) if npz is not None and npz.is_file() else {}
    n = 2 if s.get("spectra_cold") is not None and np.size(s.get("spectra_cold", [])) else 1
    fig, ax = plt.subplots(1, n, figsize=(5.5 * n, 3.8), squeeze=False)
    im = ax[0, 0].imshow(np.sqrt(np.clip(p.reshape(p.shape[-2:]), 0, None)), cmap="viridis")
    fig.colorbar(im, ax=ax[0, 0], label="heater current (mA)")
    ax[0, 0].set(xlabel="column", ylabel="row", title="initialisation: every ring on its laser")
    ax[0, 0].set_xticks(range(p.shape[-1]))
    ax[0, 0].set_yticks(range(p.shape[-2]))
    if n == 2:
        wl = np.asarray(s["wavelength_nm"], dtype=float)
        for label, key, style in (("cold", "spectra_cold", ":"), ("aligned", "spectra_aligned", "-")):
            sp = np.asarray(s.get(key, []), dtype=float)
            if sp.size == 0:
                continue
            sp = sp.reshape((-1, wl.size))
            for i, row in enumerate(sp):
                ax[0, 1].plot(wl, row, style, lw=0.8, color=f"C{i % 10}", label=f"row {i} {label}" if i < 4 else None)
        for lam in np.atleast_1d(s.get("lasers_nm", d.get("chip", {}).get("channel_wavelengths_nm", []))):
            ax[0, 1].axvline(float(lam), color="k", lw=0.6, alpha=0.5)
        ax[0, 1].set(xlabel="wavelength (nm)", ylabel="transmission", title="bring-up spectra (lines: lasers)")
        ax[0, 1].legend(fontsize=6)
    fig.suptitle(f"{source}: preparation {d.get('preparation', '')}, {d.get('created_utc', '')}", fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "preparation.png", dpi=120)
    plt.close(fig)
    out.append(folder / "preparation.png")
    if d.get("plan"):
        out.append(plot_plan(d["plan"], folder / "plan.png", source=source))
    return out


def plot_plan(d: dict, path, *, source: str) -> Path:
    """A channel plan: every ring's cold resonance, the channel it is heated to, and whether it can reach its
    targets (red crosses: rings the plan rules out)."""
    try:
        wl = np.asarray(d["wavelengths_nm"], dtype=float)
        cold = np.asarray(d["cold_nm"], dtype=float)
        ok = np.asarray(d["reachable"], dtype=bool)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{source}: fields wavelengths_nm, cold_nm, reachable missing or malformed") from None
    plt = _plt()
    rows, cols = cold.shape
    fig, ax = plt.subplots(figsize=(7, 0.6 * rows + 2.2))
    nominal = np.asarray(d.get("nominal_nm", wl), dtype=float)
    for j in range(cols):
        ax.axvline(wl[j], color=f"C{j % 10}", lw=1.2)
        ax.axvline(nominal[j], color=f"C{j % 10}", lw=0.8, ls=":")
        for i in range(rows):
            ax.annotate("", xy=(wl[j], i), xytext=(cold[i, j], i), arrowprops={"arrowstyle": "->", "lw": 0.6})
            ax.plot(cold[i, j], i, "o" if ok[i, j] else "x", color=f"C{j % 10}" if ok[i, j] else "red", ms=5)
    ax.set(xlabel="wavelength (nm)", ylabel="row", yticks=range(rows))
    ax.invert_yaxis()
    feasible = "every ring reachable" if bool(np.all(ok)) else f"{int(np.sum(~ok))} ring(s) ruled out (red)"
    import textwrap

    title = f"{source}: channel plan ({feasible}); dots: cold resonances, arrows: heated to the channel, "
    ax.set_title(textwrap.fill(title + "dotted: nominal channels", 110), fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
