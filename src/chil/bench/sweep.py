"""Row spectra from one laser sweep: every row's meter channel logs at once, or steps for meters that cannot.

**Laser sweep** (``[spectrum] method = "laser-sweep"``): the ``[spectrum] input`` laser sweeps the
uniform grid alone (the other VOAs shut) and emits one trigger per step (``STF``) into the
meters' trigger input; every row's channel logs one sample per trigger. The order follows the
guides' notes: (1) every meter is armed - all its ports stopped, configured alike, set to
``SMEasure`` and started - and confirmed waiting *before* the laser is configured; (2) the
sweep speed is one the laser accepts (N7776C: 0.5, 1, 50, 80, 200 nm/s) - the fastest at or
below ``max_speed_nm_s`` whose trigger spacing step/speed is at least 1.25 x the averaging
time, so that no trigger arrives while a sample is still being averaged; (3) the trigger count
is checked against the laser's limit (100 001) before anything is written; (4) the laser's
parameter check (``sour0:wav:swe:chec?``) must answer 0; (5) after the sweep the logged count
must equal the expected one (a mismatch means a missing trigger cable or missed triggers),
logging is stopped and the laser returns to its channel wavelength and settles (``*OPC?``).
Powers are interpolated from the laser's lambda log onto the grid.

**Stepped** (meters without triggered logging, e.g. PM100): the laser runs a manual sweep
(``sour0:wav:swe:mode MAN``) over the grid - settled (``*OPC?``) at each step - and every row is
read there: one reading per point per meter.
"""

from __future__ import annotations

import time

import numpy as np

from chil.bench.errors import InstrumentError
from chil.bench.link.adapters import ensure_timeout

__all__ = ["sweep_speed", "laser_sweep", "stepped_sweep"]

#: Trigger spacing over averaging time needed for every trigger to start a fresh sample.
TRIGGER_MARGIN = 1.25


def sweep_speed(laser, *, step_nm: float, averaging_time_s: float, max_speed_nm_s: float) -> float:
    """The fastest speed the laser accepts (nm/s) with step/speed >= 1.25 x averaging time; ValueError if none."""
    ok = [
        s for s in laser.sweep_speeds_nm_s if s <= max_speed_nm_s and step_nm / s >= TRIGGER_MARGIN * averaging_time_s
    ]
    if not ok:
        slowest = min(laser.sweep_speeds_nm_s)
        raise ValueError(
            f"sweep step {step_nm * 1e3:.3g} pm is too fine for [spectrum] averaging_time_s = "
            f"{averaging_time_s} s even at the laser's slowest speed {slowest:g} nm/s (needs step >= "
            f"{TRIGGER_MARGIN * averaging_time_s * slowest * 1e3:.3g} pm); lower averaging_time_s or "
            "coarsen the grid"
        )
    return max(ok)


def _grid(wavelengths_nm) -> tuple[float, float, float, int]:
    wl = np.asarray(wavelengths_nm, dtype=float)
    if wl.ndim != 1 or len(wl) < 2 or np.any(np.diff(wl) <= 0):
        raise ValueError("a laser-sweep spectrum needs an ascending 1-D wavelength grid of at least 2 points (nm)")
    step = (wl[-1] - wl[0]) / (len(wl) - 1)
    if np.max(np.abs(np.diff(wl) - step)) > 1e-3 * step + 1e-9:
        raise ValueError("a laser-sweep spectrum needs a uniform wavelength grid (constant step)")
    return float(wl[0]), float(wl[-1]), float(step), len(wl)


def check_grid(chip, wavelengths_nm) -> None:
    """Validate a spectrum grid for ``chip``'s laser before anything is written (ValueError)."""
    start, stop, step, n = _grid(wavelengths_nm)
    laser_cls = chip.config.instruments[chip.config.inputs[chip.config.sweep_input].laser].info.cls
    if n > laser_cls.max_sweep_triggers:
        raise ValueError(
            f"a spectrum of {n} points exceeds the sweep laser's {laser_cls.max_sweep_triggers} "
            "triggers per sweep; coarsen the grid or shorten it"
        )
    lo, hi = laser_cls.wavelength_range_nm
    if start < lo or stop > hi:
        raise ValueError(
            f"spectrum grid [{start:.3f}, {stop:.3f}] nm is outside the sweep laser's range [{lo}, {hi}] nm"
        )


def _wait(predicate, *, timeout_s: float, sleep, what: str) -> None:
    deadline, wait = time.perf_counter() + timeout_s, 1e-3
    while not predicate():
        if time.perf_counter() > deadline:
            raise TimeoutError(f"{what} did not finish within {timeout_s:.1f} s")
        sleep(wait)
        wait = min(2 * wait, 0.05)


def laser_sweep(chip, wavelengths_nm) -> np.ndarray:
    """Every row's through-port power (rows, L) in W along one triggered laser sweep of the grid."""
    c, inputs, det = chip.config, chip.inputs, chip.detectors
    start, stop, step, n = _grid(wavelengths_nm)
    j = c.sweep_input
    laser = inputs.laser(j)
    atime = c.sweep_averaging_time_s
    speed = sweep_speed(laser, step_nm=step, averaging_time_s=atime, max_speed_nm_s=c.sweep_max_speed_nm_s)
    x = np.zeros(c.cols)
    x[j] = 1.0
    inputs.set_x(x)
    det.arm_logging(n, atime)
    try:
        n_trig = laser.configure_sweep(start_nm=start, stop_nm=stop, step_nm=step, speed_nm_s=speed)
        laser.check_sweep()
        duration = (stop - start) / speed
        ensure_timeout(laser, duration + 5.0)
        laser.sweep_state = 1
        _wait(
            lambda: int(laser.sweep_state) == 0,
            timeout_s=2 * duration + 10.0,
            sleep=chip.sleep,
            what=f"{laser.name}'s sweep",
        )
        _wait(det.logging_done, timeout_s=10.0, sleep=chip.sleep, what="meter logging")
        wl_log = laser.lambda_log_nm()
        powers = det.logged_W()
    except BaseException:
        _cleanup(chip, j, quiet=True)
        raise
    _cleanup(chip, j, quiet=False)
    if powers.shape[1] != n_trig or len(wl_log) != n_trig:
        raise InstrumentError(
            f"sweep logged {powers.shape[1]} samples and {len(wl_log)} wavelengths, expected "
            f"{n_trig}: check the trigger cable from {laser.name} to the meters and the averaging "
            "time"
        )
    grid = start + step * np.arange(n)
    return np.stack([np.interp(grid, wl_log, row) for row in powers])


def _cleanup(chip, j: int, *, quiet: bool) -> None:
    steps = (chip.detectors.stop_logging, lambda: chip.inputs.return_to_channel(j))
    for step in steps:
        try:
            step()
        except Exception as e:
            if not quiet:
                raise
            chip.events.append({"event": "sweep cleanup failed", "error": repr(e)})


def stepped_sweep(chip, wavelengths_nm) -> np.ndarray:
    """Every row's power (rows, L) in W, stepping the sweep laser through the grid in its manual sweep mode
    (step, settle, read every row)."""
    c, inputs, det = chip.config, chip.inputs, chip.detectors
    start, stop, step, n = _grid(wavelengths_nm)
    j = c.sweep_input
    laser = inputs.laser(j)
    x = np.zeros(c.cols)
    x[j] = 1.0
    inputs.set_x(x)
    det.set_averaging(c.sweep_averaging_time_s)
    out = np.empty((c.rows, n))
    try:
        laser.start_stepping(start_nm=start, stop_nm=stop, step_nm=step)
        for k in range(n):
            if k:
                laser.step_settled()
            out[:, k] = det.read_W()
        laser.stop_sweep()
    except BaseException:
        _cleanup_stepping(chip, j)
        raise
    inputs.return_to_channel(j)
    return out


def _cleanup_stepping(chip, j: int) -> None:
    laser = chip.inputs.laser(j)
    for step in (laser.stop_sweep, lambda: chip.inputs.return_to_channel(j)):
        try:
            step()
        except Exception as e:
            chip.events.append({"event": "stepped sweep cleanup failed", "error": repr(e)})
