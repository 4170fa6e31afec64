"""``chil track``: keep a programmed bank on target while its temperature drifts, on the twin or a bench.

The bank is characterised and initialised (at 22 degC on the twin), programmed with the
default method, then :func:`chil.control.tracking.track.track` keeps it programmed for
``duration_s`` of lab time. The computation between monitors is lab time during
which the chip is busy (:meth:`chil.chip.Chip.wait`). On the twin a temperature profile
drives the drift and the noise-free ("true") precision is probed before and after each
cycle's correction; on a bench the drift is the room's and there is no ground truth.
"""

from __future__ import annotations

import numpy as np

from chil.control.tracking.track import TrackingConfig
from chil.experiments.targets import random_targets
from chil.metrics import bit_precision
from chil.progress import task
from chil.session import prepare

__all__ = ["run_tracking", "plot_tracking"]


def _busy(chip, seconds):
    chip.wait(seconds)


def run_tracking(
    chip, *, duration_s: float, config: TrackingConfig, seed: int = 0, profile=None, preparation: dict | None = None
) -> dict:
    """Prepare ``chip``, program a random target, then track it for ``duration_s`` of lab time.

    ``profile`` (twin only): the temperature profile of lab time after programming (held at its
    t = 0 value before). ``preparation``: :func:`chil.prepare`'s arguments (default: its defaults).
    """
    twin = hasattr(chip, "true_weights")
    if profile is not None and not twin:
        raise ValueError("a temperature profile can only be imposed on the twin; on a bench the drift is real")
    prep = prepare(chip, **(preparation or {}))
    target = random_targets(np.random.default_rng([seed, 11]), (chip.rows, chip.cols))
    prog = prep.program(target, method=config.method)
    temps = []
    probe = None
    if twin:
        if profile is not None:
            chip.ambient = _Shifted(profile, chip.time_s)

        def probe(c):
            temps.append(float(np.asarray(c.delta_T_K())))
            return float(bit_precision(c.true_weights(), target, axis=None))

    with task(f"tracking (seed {seed}): % of the lab time", total=100) as t:
        t0 = chip.counters.lab_time_s

        def busy(c, seconds):
            _busy(c, seconds)
            done = min(100, int(100 * (c.counters.lab_time_s - t0) / duration_s))
            if done > t.done:
                t.advance(done - t.done, note=f"{c.counters.lab_time_s - t0:.0f} s of {duration_s:g} s")

        res = prep.track(target, duration_s=duration_s, compute=busy, config=config, probe=probe)
    out = res.summary()
    out.update(
        {
            "seed": seed,
            "preparation": prep.preparation,
            "rows": chip.rows,
            "cols": chip.cols,
            "method": config.method,
            "programmed_bits": prog.bits,
            "duty_cycle": config.duty_cycle,
            "threshold_bits": config.threshold_bits,
            "stop_bits": config.stop_bits,
            "max_steps": config.max_steps,
            "duration_s": duration_s,
            "correction_statuses": {s: res.statuses.count(s) for s in sorted(set(res.statuses))},
        }
    )
    series = {"time_s": res.time_s, "monitored_bits": res.monitored_bits, "corrected_steps": res.corrected_steps}
    if twin:
        before = np.asarray(res.probes_before)
        out.update(
            {
                "median_true_bits_before_correction": float(np.median(before)),
                "min_true_bits_before_correction": float(np.min(before)),
                "median_true_bits_after_correction": float(np.median(res.probes_after)),
                "temperature_span_K": [float(np.min(temps)), float(np.max(temps))],
            }
        )
        series.update(
            true_bits_before=before, true_bits_after=np.asarray(res.probes_after), temperature_K=np.asarray(temps[0::2])
        )
    return {"summary": out, "series": series}


class _Shifted:
    """A profile whose time origin is moved to ``t0_s`` (tracking starts after programming)."""

    def __init__(self, profile, t0_s):
        self.profile, self.t0_s = profile, float(t0_s)

    def offset_K(self, t_s):
        return self.profile.offset_K(np.asarray(t_s, dtype=float) - self.t0_s)


def plot_tracking(runs: list, path, *, title: str) -> None:
    """Precision (monitored and true) and temperature against lab time, one line per seed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for k, run in enumerate(runs):
        s = run["series"]
        t_min = np.asarray(s["time_s"]) / 60.0
        step = max(1, len(t_min) // 2000)
        ax[0].plot(t_min[::step], np.asarray(s["monitored_bits"])[::step], ".", ms=1.5, color=f"C{k}", alpha=0.4)
        if "true_bits_before" in s:  # twin only: the noise-free precision and the imposed temperature
            ax[0].plot(
                t_min[::step],
                np.asarray(s["true_bits_before"])[::step],
                "-",
                lw=0.8,
                color=f"C{k}",
                label=f"seed {run['summary']['seed']}: true (before correction)",
            )
            ax[1].plot(t_min[::step], np.asarray(s["temperature_K"])[::step], color=f"C{k}")
    ax[0].axhline(9, color="k", ls=":", lw=0.8)
    ax[0].set(ylabel="precision (bit)", title="dots: monitored (measured); lines: true weights", ylim=(6, 13))
    ax[0].legend(fontsize=7)
    ax[1].set(xlabel="lab time (min)", ylabel="temperature offset (K)")
    import textwrap

    fig.suptitle(textwrap.fill(title, 120), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
