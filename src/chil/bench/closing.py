"""Closing a bench and what it leaves behind: the close actions and the run record."""

from __future__ import annotations

from chil.bench.signals import RECORD_SCHEMA, now_utc

__all__ = ["close_actions", "run_record"]


def close_actions(chip, status: str) -> str:
    """Apply the bench file's close actions in order (heaters to zero, shutters, outputs, lasers); a failing
    action is recorded and the others still run. Returns the run status ("close failed" if one failed)."""
    c = chip.config
    actions: list = []
    if c.on_close == "zero" and chip.heaters is not None:
        actions.append(("heaters to zero", chip.heaters.zero))
    if chip.inputs is not None:
        actions.append(("shutters closed", chip.inputs.shut_all))
    if c.outputs_off and chip.heaters is not None:
        actions.append(("heater outputs off", chip.heaters.outputs_off))
    if c.lasers_off and chip.inputs is not None:
        actions.append(("lasers off", chip.inputs.lasers_off))
    for what, action in actions:
        try:
            action()
            chip.events.append({"event": f"close: {what}", "time": now_utc()})
        except Exception as e:  # keep closing and recording
            chip.events.append({"event": f"close: {what} failed", "error": repr(e)})
            status = status if status != "ok" else "close failed"
    return status


def run_record(chip, status: str = "running", error: str | None = None, stats: dict | None = None) -> dict:
    """The run record of a :class:`chil.bench.bench_chip.BenchChip` (schema ``RECORD_SCHEMA``)."""
    i_mA = chip.heater_currents_mA()
    return {
        "schema": RECORD_SCHEMA,
        "bench": chip.config.name,
        "bench_file": chip.config.source,
        "status": status,
        "error": error,
        "started_utc": chip._started,
        "ended_utc": now_utc(),
        "counters": chip.counters.as_dict(),
        "messages": stats,
        "refused_setpoints": chip._refused,
        "heater_currents_mA": i_mA.tolist(),
        "p_mA2": (i_mA**2).tolist(),
        "channel_wavelengths_nm": chip.channel_wavelengths_nm.tolist(),
        "events": chip.events,
        **chip.record_extra,
    }
