"""CPU cost of the health monitor per iterate (no twin), against bank size.

The paper's rule is driven with synthetic readings that approach the target (after one
warm-up run), once with the monitor's checks on and once off; median CPU time per iterate.
"""

from __future__ import annotations

import time

import numpy as np

from chil.chip import ChipLimits
from chil.control import HealthConfig, OneRingModel
from chil.control.method import Problem
from chil.control.methods.chil import Chil
from chil.control.monitor import HealthMonitor
from chil.experiments.studies import Study


def _time_ms(rows: int, cols: int, checks: bool, steps: int) -> float:
    rng = np.random.default_rng(0)
    target = rng.uniform(0.05, 0.9, (rows, cols))
    model = OneRingModel.paper()
    limits = ChipLimits(np.full((rows, cols), 100.0), np.full((rows, cols), 380.0), 1e9)
    method, problem = Chil(), Problem(target=target, model=model, limits=limits)
    monitor = HealthMonitor(
        HealthConfig(checks=checks), g_min_per_mA2=model.g_min_per_mA2, limits=limits, target=target
    )
    s, ms = method.init(problem, np.full((rows, cols), 10.0)), monitor.init(np.full((rows, cols), 10.0))
    w, times = np.zeros((rows, cols)), []
    for _ in range(steps):
        w = target + (w - target) * 0.5 + 1e-3 * rng.standard_normal(w.shape)
        t0 = time.process_time()
        ask = method.ask(problem, s)
        p = monitor.controls(ms, ask.p_mA2)
        obs = monitor.observe(ms, p, w, active=np.ones((), bool), expected=ask.expected)
        ms = obs.state
        s = method.tell(problem, s, p, np.where(obs.usable, obs.weights, np.nan))
        times.append(time.process_time() - t0)
    return float(np.median(times)) * 1e3


def run(*, banks: tuple, steps: int) -> list:
    """The study's rows (one dict each) for these options; the harness writes them to its record."""
    out = []
    for rows, cols in zip(banks[0::2], banks[1::2], strict=True):
        _time_ms(rows, cols, True, 2)  # warm-up
        out.append(
            {
                "rings": rows * cols,
                "iterate_ms_checks_on": _time_ms(rows, cols, True, steps),
                "iterate_ms_checks_off": _time_ms(rows, cols, False, steps),
            }
        )
    return out


STUDY = Study(
    "monitor-cost",
    "CPU time per iterate of the paper's rule with the health monitor's checks on and off",
    run,
    options={"banks": (4, 4, 64, 16, 128, 64, 256, 256), "steps": 12},
    columns=(
        ("rings", "rings", "d"),
        ("iterate_ms_checks_on", "ms per iterate, checks on", ".3f"),
        ("iterate_ms_checks_off", "checks off", ".3f"),
    ),
)
