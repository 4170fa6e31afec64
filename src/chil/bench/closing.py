"""Closing a bench and what it leaves behind: the close actions, the run record and where it goes.

Close actions, each on its own instrument so that one that fails (a dead link, a refused command)
is recorded and every other still runs: heaters to zero (``on_close = "zero"``, source by source),
every VOA shut, every heater output off (``outputs_off``), every laser off (``lasers_off``); an
instrument already found unreachable is skipped (and said so) instead of waited for again.
The run record never replaces an earlier one: :func:`free_record_path` picks ``bench-run.json``,
else ``bench-run-2.json``, ``bench-run-3.json``, ….
"""

from __future__ import annotations

from pathlib import Path

from chil.bench.errors import LinkError
from chil.bench.link.adapters import message_stats
from chil.bench.signals import RECORD_SCHEMA, now_utc
from chil.files import atomic_write_json

__all__ = ["close_actions", "run_record", "free_record_path", "bench_message_stats", "close_bench"]


def free_record_path(path) -> Path:
    """``path`` if nothing is there, else the first free ``<stem>-<n><suffix>`` (n = 2, 3, …) beside it."""
    p = Path(path)
    if not p.exists():
        return p
    n = 2
    while (q := p.with_name(f"{p.stem}-{n}{p.suffix}")).exists():
        n += 1
    return q


def _actions(chip) -> list:
    c = chip.config
    out: list = []
    if c.on_close == "zero" and chip.heaters is not None:
        out.append(("heaters to zero", None, lambda: chip.heaters.zero(skip=chip.unreachable)))
    if chip.inputs is not None:
        for voa in dict.fromkeys(i.voa for i in c.inputs):
            out.append((f"shutters of {voa} closed", voa, lambda v=voa: chip.inputs.shut_all(voa=v)))
    if c.outputs_off and chip.heaters is not None:
        for src in c.heater_sources:
            out.append((f"heater outputs of {src} off", src, lambda s=src: chip.heaters.outputs_off(s)))
    if c.lasers_off and chip.inputs is not None:
        for laser in dict.fromkeys(i.laser for i in c.inputs):
            out.append((f"{laser} off", laser, lambda v=laser: chip.inputs.lasers_off(laser=v)))
    return out


def close_actions(chip, status: str) -> str:
    """Apply the bench file's close actions in order; a failing action is recorded and the others still run.
    Returns the run status ("close failed" if one failed)."""
    for what, inst, action in _actions(chip):
        if inst is not None and inst in chip.unreachable:
            chip.events.append({"event": f"close: {what} skipped", "error": f"{inst} was not reachable"})
            status = status if status != "ok" else "close failed"
            continue
        try:
            action()
            chip.events.append({"event": f"close: {what}", "time": now_utc()})
        except Exception as e:  # keep closing and recording
            chip.events.append({"event": f"close: {what} failed", "error": repr(e)})
            if isinstance(e, LinkError):
                chip.unreachable.add(e.instrument)
            for name, err in getattr(e, "failed", {}).items():
                if isinstance(err, LinkError):
                    chip.unreachable.add(name)
            status = status if status != "ok" else "close failed"
    return status


def bench_message_stats(instruments: dict) -> dict:
    """Messages per instrument: writes and queries (round-trips), with totals (instruments chil opened)."""
    out = {}
    for name, d in instruments.items():
        s = message_stats(d)
        if s is not None:
            out[name] = {"writes": s.writes, "queries": s.queries}
    out["total"] = {
        "writes": sum(v["writes"] for v in out.values()),
        "queries": sum(v["queries"] for v in out.values()),
    }
    return out


def close_bench(chip, status: str, error: str | None) -> None:
    """Close actions, every adapter chil opened closed, the run record written (``chip.record_written``)."""
    try:
        status = close_actions(chip, status)
    finally:
        stats = chip.message_stats()
        for adapter in chip._owned:
            try:
                adapter.close()
            except Exception as e:
                chip.events.append({"event": "closing an adapter failed", "error": repr(e)})
        chip._owned = []
        if chip.record_path:
            atomic_write_json(chip.record_path, run_record(chip, status, error, stats))
            chip.record_written = str(chip.record_path)


def run_record(chip, status: str = "running", error: str | None = None, stats: dict | None = None) -> dict:
    """The run record of a :class:`chil.bench.bench_chip.BenchChip` (schema ``RECORD_SCHEMA``)."""
    i_mA = chip.heater_currents_mA()
    return {
        "schema": RECORD_SCHEMA,
        "bench": chip.config.name,
        "bench_file": chip.config.source,
        "record": None if not chip.record_path else str(chip.record_path),
        "status": status,
        "error": error,
        "started_utc": chip._started,
        "ended_utc": now_utc(),
        "counters": chip.counters.as_dict(),
        "messages": stats,
        "refused_setpoints": chip._refused,
        "unreachable": sorted(chip.unreachable),
        "heater_currents_mA": i_mA.tolist(),
        "p_mA2": (i_mA**2).tolist(),
        "channel_wavelengths_nm": chip.channel_wavelengths_nm.tolist(),
        "events": chip.events,
        **chip.record_extra,
    }
