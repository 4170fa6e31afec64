"""Monte-Carlo yield sweeps over fabricated chips, serially or on Dask (``chil sweep``).

One task = one fabricated chip (seed) at one value of one physical parameter, brought up one of
three ways (``plan``):

* ``"none"``  -- the pipeline without bring-up: one-ring model, the initialisation that assigns cold
  dips to rings by their order, lasers where they are;
* ``"fixed"`` -- rings identified, a channel plan at the present lasers (``make_plan(tune=False)``), initialisation
  from the identified resonances;
* ``"auto"``  -- the same with the lasers tuned to the plan (:func:`chil.control.bringup.bring_up.bring_up`).

Then the default method (``chil.control.DEFAULT_METHOD``) programs ``trials`` random targets on a batched copy of
the chip. The task returns its pooled measured and true precision, the method, and for planned chips whether the
plan found every ring reachable and, if not, which rings physics rules out, whether a plan would exist with perfect
knowledge of the rings (``oracle_feasible``, from the twin's fabrication sample: what physics allows, as opposed to
what identification and planning found) and how many rings the identification placed more than 50 pm off
(``identified_wrong``). A chip "yields" when its true precision reaches ``yield_bits`` (9). Tasks are pure
functions of their arguments (every random draw comes from the seed), so the same seeds give the same table
serially and on any Dask cluster: an embedded ``LocalCluster`` by default, or ``scheduler=ADDRESS``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

__all__ = [
    "SWEEPABLE",
    "PLANS",
    "sweep_tasks",
    "run_task",
    "run_sweep",
    "read_sweep_csv",
    "yield_table",
    "plot_yield",
    "comparison_table",
    "plot_comparison",
]

#: Parameters a sweep may vary, with a one-line meaning (values are BankParams units).
SWEEPABLE = {
    "fab_resonance_sigma_nm": "fabrication spread of the zero-current resonances (nm)",
    "fab_tilt_nm_per_mm": "systematic resonance tilt across the die (nm/mm)",
    "crosstalk_scale": "multiplier on the thermal-crosstalk kernel",
    "ambient_offset_K": "chip temperature offset from the calibration temperature (K)",
    "total_power_budget_mW": "total heater power budget (mW)",
}

#: How a chip is brought up before programming (see the module docstring; "check": the default of
#: :func:`chil.prepare`, which decides per chip, :mod:`chil.control.bringup.cold_check`).
PLANS = ("none", "fixed", "auto", "check")


def sweep_tasks(
    *,
    name: str,
    values,
    chips: int,
    seed: int = 0,
    rows: int = 4,
    cols: int = 4,
    trials: int = 8,
    plan: str = "none",
    fixed: dict | None = None,
) -> list[dict]:
    """The task list: every (value, chip) pair with its own seed (seed * 100003 + chip index).

    ``fixed``: further parameter overrides held constant over the sweep (NAME -> value).
    """
    if name not in SWEEPABLE:
        raise ValueError(f"cannot sweep {name!r}; allowed: {', '.join(SWEEPABLE)}")
    if chips < 1 or trials < 1:
        raise ValueError(f"chips and trials must be >= 1, got chips={chips}, trials={trials}")
    if plan not in PLANS:
        raise ValueError(f"unknown plan mode {plan!r}; allowed: {', '.join(PLANS)}")
    fixed = dict(fixed or {})
    if name in fixed:
        raise ValueError(f"{name} is the swept parameter; it cannot also be held fixed")
    from chil.twin.params import BankParams

    BankParams().with_overrides(**{k: v for k, v in fixed.items() if k not in ("rows", "cols")})  # names checked
    return [
        {
            "name": name,
            "value": float(v),
            "chip": c,
            "seed": int(seed) * 100003 + c,
            "rows": rows,
            "cols": cols,
            "trials": trials,
            "plan": plan,
            "fixed": fixed,
        }
        for v, c in itertools.product(values, range(chips))
    ]


def chip_params(task: dict):
    """The bank of one sweep task: the comparison bank with the task's fixed and swept parameters."""
    from chil.experiments.compare import compare_params

    params = compare_params(task["rows"], task["cols"]).with_overrides(**task.get("fixed", {}))
    if task["name"] != "ambient_offset_K":  # calibrated at 0 K, programmed at the offset
        params = params.with_overrides(**{task["name"]: task["value"]})
    return params


def oracle_ring_map(chip):
    """The identification a perfect measurement would give (from the twin's fabrication sample, as true
    bits are): every ring's cold resonance, FSR, dip depth and line width, tuning efficiency and the
    crosstalk it feels. With it, ``make_plan`` says whether a plan exists when identification is not in
    the way -- the reference for what identification and planning achieve."""
    from chil.chip import Counters
    from chil.control.bringup.identify.identify import RingMap
    from chil.physics import ring as ringphys

    b = chip.bank
    n = b.lambda0_nm.size
    x = np.asarray(b.crosstalk.matrix, dtype=float)
    t0 = ringphys.through_power(r1=b.r1, r2=b.r2, a=b.a, phi=0.0)
    fwhm = float(np.median(ringphys.fwhm_nm(r1=b.r1, r2=b.r2, a=b.a, fsr_nm=b.fsr_nm)))
    gamma = np.asarray(b.gamma_nm_per_mA2, dtype=float)
    return RingMap(
        lambda0_nm=b.lambda0_nm.copy(),
        orders_nm=b.lambda0_nm[..., None].copy(),
        fsr_nm=b.fsr_nm.copy(),
        fsr_estimate_nm=float(np.median(b.fsr_nm)),
        confidence=np.ones(b.lambda0_nm.shape),
        depth=1.0 - t0,
        shift_per_mA2_nm=float(np.median(gamma)),
        crosstalk_fraction=float((x.sum() - n) / max(n * (n - 1), 1)),
        probe_mA2=0.0,
        fwhm_nm=fwhm,
        cold_fwhm_nm=fwhm,
        ring_shift_per_mA2_nm=gamma.copy(),
        ring_crosstalk_fraction=((x.sum(axis=1) - 1.0) / max(n - 1, 1)).reshape(b.lambda0_nm.shape),
        channel_wavelengths_nm=np.asarray(chip.channel_wavelengths_nm, float).copy(),
        window_nm=(0.0, 0.0),
        unassigned_nm=tuple(() for _ in range(b.lambda0_nm.shape[0])),
        counters=Counters(),
    )


def task_trials(task: dict, chip, init):
    """The trial chip of one sweep task (its trials in lock-step on ``chip``'s bank, at the initialisation
    controls), its targets (trials, rows, cols) and the start controls: what :func:`run_task` programs."""
    from chil.experiments.targets import random_targets
    from chil.twin import TwinChip
    from chil.twin.ambient import ConstantTemperature

    shape = (task["trials"], task["rows"], task["cols"])
    targets = random_targets(np.random.default_rng([task["seed"], 2]), shape)
    ambient = ConstantTemperature(task["value"]) if task["name"] == "ambient_offset_K" else None
    trial = TwinChip(
        chip.bank,
        np.random.default_rng(np.random.SeedSequence([task["seed"] + 1, 7919])),
        batch=task["trials"],
        ambient=ambient if ambient is not None else chip.ambient,
    )
    trial.start_clock_at(chip.counters.lab_time_s)
    p0 = np.broadcast_to(init.p_mA2, shape)
    trial.set_controls(p0)
    return trial, targets, p0


def run_task(task: dict) -> dict:
    """Fabricate, bring up and program one chip (pure function of ``task``); returns one table row."""
    from chil.control import DEFAULT_METHOD
    from chil.metrics import bit_precision
    from chil.session import prepare
    from chil.twin import make_twin

    row = {k: v for k, v in task.items() if k != "fixed"}
    row.update(fixed=";".join(f"{k}={v}" for k, v in sorted(task.get("fixed", {}).items())), method=DEFAULT_METHOD)
    model, plan = None, None
    try:
        chip = make_twin(chip_params(task), seed=task["seed"])
        session = prepare(chip, bringup=task.get("plan", "none"))  # as `chil program --plan` prepares it
        model, plan, cal = session.model, session.plan, session.calibration
        trial, targets, p0 = task_trials(task, chip, session.init)
        res = session.on(trial).program(targets, p0_mA2=p0, target_bits=9.0)
        true = float(bit_precision(trial.true_weights(res.p_mA2), targets, axis=None))
        row.update(
            bits=res.bits,
            true_bits=true,
            iterations=float(np.median(res.iterations)),
            calibration_spectra=int(cal.spectra),
            calibration_measurements=int(cal.measurements),
            error="",
        )
    except (RuntimeError, ValueError) as e:  # a chip that cannot even be characterised is a failed chip
        row.update(
            bits=float("nan"),
            true_bits=float("nan"),
            iterations=float("nan"),
            calibration_spectra=-1,
            calibration_measurements=-1,
            error=str(e)[:200],
        )
    oracle, wrong = None, None
    if plan is not None and model is not None:  # would a plan exist with perfect knowledge of the rings (twin only)?
        from chil.control.bringup.plan.make_plan import make_plan

        probe = make_twin(chip_params(task), seed=task["seed"])
        truth = oracle_ring_map(probe)
        oracle = make_plan(probe, model, ring_map=truth, tune=task.get("plan") == "auto").feasible
        err = plan.ring_map.lambda0_nm - truth.lambda0_nm
        err = (err + truth.fsr_nm / 2) % truth.fsr_nm - truth.fsr_nm / 2
        wrong = int(np.sum(~(np.abs(err) < 0.05)))  # identified more than 50 pm off (modulo the FSR), or missed
    row.update(
        oracle_feasible=oracle,
        identified_wrong=wrong,
        plan_feasible=None if plan is None else bool(plan.feasible),
        unreachable="" if plan is None else " ".join(f"({i},{j})" for i, j in plan.unreachable_rings()),
        right_branch="" if plan is None else " ".join(f"({i},{j})" for i, j in plan.right_branch_rings()),
        channels_nm="" if plan is None else " ".join(f"{v:.4f}" for v in plan.wavelengths_nm),
    )
    return row


def run_sweep(
    tasks: list[dict],
    *,
    scheduler: str | None = "local",
    n_workers: int = 2,
    processes: bool = True,
    progress: Callable[[int, int], None] | None = None,
    on_row: Callable[[int, dict], None] | None = None,
    timeout_s: float = 30.0,
):
    """Run the tasks and return a tidy pandas DataFrame (one row per chip), in task order.

    scheduler: None runs serially in this process; "local" starts an embedded Dask
    LocalCluster (``n_workers`` single-threaded workers; threads when ``processes`` is False) and
    closes it; any other string is the address of an existing Dask scheduler (e.g.
    ``tcp://host:8786``), reached within ``timeout_s``. ``progress(done, total)`` is called as tasks
    complete, ``on_row(index, row)`` with each task's row as it completes (a record kept as the sweep goes).
    """
    import pandas as pd

    total = len(tasks)
    rows: list
    if scheduler is None:
        rows = []
        for i, t in enumerate(tasks):
            rows.append(run_task(t))
            if on_row:
                on_row(i, rows[-1])
            if progress:
                progress(i + 1, total)
        return pd.DataFrame(rows)
    import dask
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler == "local":
        with dask.config.set({"distributed.nanny.pre-spawn-environ": _worker_environ()}):
            cluster = LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=processes, dashboard_address=None
            )
        client = Client(cluster)
    else:
        client = Client(scheduler, timeout=timeout_s)
    try:
        futures = client.map(run_task, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        rows = [None] * total
        for done, fut in enumerate(as_completed(futures), start=1):
            rows[index[fut.key]] = fut.result()
            if on_row:
                on_row(index[fut.key], rows[index[fut.key]])
            if progress:
                progress(done, total)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return pd.DataFrame(rows)


def _worker_environ() -> dict:
    """Dask's worker environment (its BLAS/OpenMP thread limits) less ``MALLOC_TRIM_THRESHOLD_``: with it glibc returns
    every freed array to the system and a bring-up's workers spend as long in page faults (docs/bring-up.md §6)."""
    import dask
    import distributed  # noqa: F401 (its defaults in dask.config)

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}))
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return env


#: Columns every sweep table has (what ``yield_table`` and ``comparison_table`` read).
SWEEP_COLUMNS = ("name", "value", "chip", "rows", "cols", "true_bits")


def read_sweep_csv(path):
    """A sweep table written by ``chil sweep`` (``sweep.csv``) as a DataFrame; a ValueError names the file and
    what is wrong with it (unreadable, a missing column, a column that is not numeric)."""
    import pandas as pd

    try:
        df = pd.read_csv(path, keep_default_na=True)
    except (OSError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as e:
        raise ValueError(f"{path}: not a readable sweep table ({type(e).__name__}: {e}); rerun `chil sweep`") from None
    missing = [c for c in SWEEP_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: not a sweep table written by chil sweep: column(s) {', '.join(missing)} missing")
    for c in ("value", "chip", "rows", "cols", "true_bits"):
        if not pd.api.types.is_numeric_dtype(df[c]):
            raise ValueError(f"{path}: column {c!r} must hold numbers (a damaged sweep table?)")
    if df.empty:
        raise ValueError(f"{path}: the sweep table has no rows")
    return df


def yield_table(df, *, yield_bits: float = 9.0):
    """Per parameter value (and plan mode): chips, yield (fraction with true precision >= yield_bits), median
    bits, and for planned chips the fraction whose plan found every ring reachable."""
    keys = ["name", "value"] + (["plan"] if "plan" in df.columns else [])
    d = df.assign(ok=df["true_bits"] >= yield_bits)
    g = d.groupby(keys, as_index=False)
    out = g.agg(chips=("chip", "count"), yield_fraction=("ok", "mean"), median_true_bits=("true_bits", "median"))
    for col in ("plan_feasible", "oracle_feasible"):
        if col in df.columns:
            feas = d.assign(f=d[col].map(lambda v: float(v) if v is not None and v == v else np.nan))
            out = out.merge(feas.groupby(keys, as_index=False).agg(**{col: ("f", "mean")}), on=keys)
    return out


def comparison_table(frames: dict, *, yield_bits: float = 9.0):
    """One row per swept value, one yield column per labelled record set (``label -> DataFrame``)."""
    import pandas as pd

    cols = []
    for label, df in frames.items():
        t = yield_table(df, yield_bits=yield_bits).set_index("value")
        cols.append(t["chips"].rename(f"chips {label}"))
        cols.append(t["yield_fraction"].rename(f"yield {label}"))
        for col, what in (("plan_feasible", "plan finds every ring"), ("oracle_feasible", "a plan exists")):
            if col in t and t[col].notna().any():
                cols.append(t[col].rename(f"{what} {label}"))
        if "plan_feasible" in df and df["plan_feasible"].notna().any():
            cols.append(_failures_named(df, yield_bits).rename(f"failures named {label}"))
        if "identified_wrong" in df and df["identified_wrong"].notna().any():
            rings = (df["rows"] * df["cols"]).groupby(df["value"]).sum()
            cols.append((df["identified_wrong"].groupby(df["value"]).sum() / rings).rename(f"rings misplaced {label}"))
    return pd.concat(cols, axis=1).reset_index()


def _failures_named(df, yield_bits: float):
    """Per value: failing chips (true precision < yield_bits) whose plan named rings out of reach before
    programming, as "named / failing" (the rest failed with a plan that found every ring reachable)."""
    fail = df[df["true_bits"] < yield_bits]
    named = fail["plan_feasible"].map(lambda v: v is not None and v == v and not bool(v))
    total = fail.groupby(fail["value"]).size().reindex(sorted(df["value"].unique()), fill_value=0)
    hits = named.groupby(fail["value"]).sum().reindex(total.index, fill_value=0)
    return hits.astype(int).astype(str) + " / " + total.astype(str)


def plot_yield(df, path, *, yield_bits: float = 9.0, command: str = "") -> None:
    """Yield against the swept value, saved to ``path`` (PNG)."""
    plot_comparison({"": df}, path, yield_bits=yield_bits, command=command)


def plot_comparison(frames: dict, path, *, yield_bits: float = 9.0, command: str = "") -> None:
    """Yield against the swept value for every labelled record set, in one figure (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    name = ""
    for label, df in frames.items():
        t = yield_table(df, yield_bits=yield_bits)
        name = str(t["name"].iloc[0])
        line = ax.plot(t["value"], t["yield_fraction"], "o-", label=label or None)[0]
        if "oracle_feasible" in t and t["oracle_feasible"].notna().any():  # what a perfect identification allows
            ax.plot(
                t["value"],
                t["oracle_feasible"],
                "--",
                color=line.get_color(),
                alpha=0.6,
                label=f"{label}: a plan exists (true rings)" if label else "a plan exists (true rings)",
            )
    ax.set_xlabel(f"{name} ({SWEEPABLE.get(name, '')})", fontsize=8)
    ax.set_ylabel(f"yield (true precision >= {yield_bits:g} bit)", fontsize=8)
    ax.set_ylim(-0.05, 1.05)
    if any(frames):
        ax.legend(fontsize=7)
    if command:
        import textwrap

        ax.set_title("\n".join(textwrap.wrap(command, 100)), fontsize=5)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
