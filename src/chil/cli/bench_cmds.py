"""Bench commands: ``chil virtual-bench``, ``chil bench-check``, and the shared ``open_bench`` /
``hardware_errors`` used by every ``--bench`` code path."""

from __future__ import annotations

import contextlib
import re
import sys
import time
from pathlib import Path

import click
import numpy as np

from chil.cli.common import EXIT_BAD_INPUT, EXIT_HARDWARE, _notes, handle_errors
from chil.cli.values import SEED, FiniteRange


# ---------------------------------------------------------------------------------- shared
def open_bench(path, *, dry_run: bool = False, record: str | None = None, stream=None):
    """An unconnected BenchChip for a bench file (dry run: the SCPI written to ``stream``, default stderr, and
    answered by the virtual bench)."""
    from chil.bench import BenchChip, load_bench

    config = load_bench(path)
    if dry_run:
        return BenchChip.dry_run(config, record_path=record, stream=stream or click.get_text_stream("stderr"))
    return BenchChip(config, record_path=record)


@contextlib.contextmanager
def hardware_errors():
    """Instrument errors, heater faults, VISA errors and timeouts -> a message and exit code 4 (after the safe
    state)."""
    from chil.bench import InstrumentError

    try:
        yield
    except (InstrumentError, TimeoutError, ConnectionError) as e:
        click.echo(f"error: hardware: {e} (heaters set to their safe state; see the run record){_notes(e)}", err=True)
        sys.exit(EXIT_HARDWARE)
    except Exception as e:
        if type(e).__module__.startswith(("pyvisa", "pymeasure")):
            click.echo(f"error: VISA: {e} (heaters set to their safe state; see the run record){_notes(e)}", err=True)
            sys.exit(EXIT_HARDWARE)
        raise


# ---------------------------------------------------------------------------------- virtual bench
def rewrite_addresses(text: str, addresses: dict) -> str:
    """The bench file text with ``address = ...`` replaced in each named ``[instruments.<name>]`` table."""
    out, current = [], None
    for line in text.splitlines(keepends=True):
        m = re.match(r"^\s*\[\s*instruments\.([A-Za-z0-9_-]+)\s*\]", line)
        if m:
            current = m.group(1)
        elif re.match(r"^\s*\[", line):
            current = None
        if current in addresses and re.match(r"^\s*address\s*=", line):
            line = f'address = "{addresses[current]}"\n'
        out.append(line)
    return "".join(out)


def _ports(config) -> dict:
    ports = {}
    for name, spec in config.instruments.items():
        m = re.match(r"^TCPIP0?::(127\.0\.0\.1|localhost)::(\d+)::SOCKET$", spec.address, re.IGNORECASE)
        ports[name] = int(m.group(2)) if m else 0
    return ports


@click.command("virtual-bench")
@click.option(
    "--config",
    "config_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="bench file (its [virtual] table names the twin and any fault modes)",
)
@click.option("--seed", type=SEED, default=None, help="override [virtual] seed")
@click.option(
    "--fault",
    "faults",
    multiple=True,
    metavar="KIND:ARGS",
    help="add a fault mode (repeatable), e.g. open-heater:heaters:3 or swap:heaters:0,heaters:1; see docs/bench.md",
)
@click.option(
    "--write-bench",
    type=click.Path(dir_okay=False),
    default="virtual-bench.toml",
    show_default=True,
    help="write a copy of the bench file that points at the virtual instruments",
)
@click.option(
    "--duration",
    type=FiniteRange(0.0, 1e7, unit="s"),
    default=None,
    help="stop after this many seconds (default: until Ctrl-C)",
)
@handle_errors
def virtual_bench_cmd(config_path, seed, faults, write_bench, duration):
    """Serve the bench file's instruments on 127.0.0.1, emulated on the digital twin, to rehearse a run.

    Every instrument gets a raw-socket port (VISA TCPIP::127.0.0.1::PORT::SOCKET; ports given
    that way in the bench file are kept, others are chosen free) and a HiSLIP port
    (TCPIP::127.0.0.1::hislip0,PORT::INSTR); the written bench file names each instrument the way
    the original does (::INSTR stays INSTR). Point any chil command at it:
    `chil program --bench virtual-bench.toml`.
    """
    import signal

    from chil.bench import load_bench
    from chil.bench.faults import check_fault
    from chil.bench.server import VirtualBenchServer
    from chil.bench.virtual import VirtualBench, virtual_twin
    from chil.files import atomic_write_text

    # Ctrl-C, SIGTERM and SIGHUP stop the server even if the parent process ignored SIGINT
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.default_int_handler)
    config = load_bench(config_path)
    for f in faults:
        try:
            check_fault(f, config.instruments)
        except ValueError as e:
            raise ValueError(f"--fault: {e}") from None
    vb = VirtualBench(
        config, virtual_twin(config, seed=seed), faults=list(config.virtual.get("faults", [])) + list(faults)
    )
    server = VirtualBenchServer(vb, ports=_ports(config))
    try:
        server.start()
    except OSError as e:
        click.echo(f"error: cannot listen on 127.0.0.1: {e}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    try:
        atomic_write_text(write_bench, rewrite_addresses(Path(config_path).read_text(), server.addresses))
        for name, addr in server.addresses.items():
            other = server.instr_addresses[name] if addr.endswith("::SOCKET") else server.socket_addresses[name]
            click.echo(f"{name:12s} {config.instruments[name].driver:22s} {addr}   (also {other})")
        click.echo(f"bench file for the virtual instruments: {write_bench}  (Ctrl-C stops the server)")
        t0 = time.monotonic()
        while duration is None or time.monotonic() - t0 < duration:
            time.sleep(0.2 if duration is None else min(0.2, max(0.0, duration - (time.monotonic() - t0))))
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    click.echo(
        f"served {vb.messages} SCPI messages; largest heater current {vb.max_current_mA:.3f} mA, "
        f"largest step {vb.max_step_mA:.3f} mA, largest total heater power {vb.max_total_power_mW:.1f} mW; "
        f"limit violations: {len(vb.violations)}"
    )
    for v in vb.violations:
        click.echo(f"  violation: {v}")


@click.command("bench-check")
@click.option("--bench", "bench_path", required=True, type=click.Path(dir_okay=False), help="bench file")
@click.option("--dry-run", is_flag=True, help="print the SCPI instead of sending it (virtual instruments reply)")
@click.option(
    "--map/--no-map",
    "do_map",
    default=True,
    show_default=True,
    help="heat every ring a little and check which ring and meter channel respond",
)
@click.option(
    "--heat",
    "heat_fraction",
    type=FiniteRange(0.01, 0.5),
    default=0.1,
    show_default=True,
    help="with --map: heat each ring to this fraction of its P_max",
)
@handle_errors
def bench_check_cmd(bench_path, dry_run, do_map, heat_fraction):
    """Connect to every instrument of a bench file, configure it, map the wiring, close.

    Reports each instrument's identity and the heater currents found; with --map (default)
    heats every ring in turn and reports, before any ChiL run, a heater channel that heats
    another ring, a meter channel that sees another row, or a channel that nothing answers.
    Exit code 4 if anything is miswired.
    """
    from chil.bench.wiring import map_wiring

    report = None
    with hardware_errors(), open_bench(bench_path, dry_run=dry_run) as chip:
        idn = next(e for e in chip.run_record()["events"] if e["event"] == "connected")["idn"]
        found = next(e for e in chip.run_record()["events"] if e["event"] == "heaters found")["currents_mA"]
        for name, text in idn.items():
            click.echo(f"{name:12s} {text}")
        click.echo(f"heater currents found: max {np.max(np.abs(found)):.3f} mA; no instrument errors")
        if do_map:
            report = map_wiring(chip, heat_fraction=heat_fraction)
            chip.record_extra["wiring"] = {
                "ok": report.ok,
                "problems": report.problems(chip.config),
                "table": report.table(),
            }
        stats = chip.message_stats()["total"]
    click.echo(f"{stats['writes']} writes, {stats['queries']} queries")
    if report is None:
        return
    for line in report.table():
        click.echo(line)
    problems = report.problems(chip.config)
    if problems:
        for p in problems:
            click.echo(f"miswired: {p}", err=True)
        sys.exit(EXIT_HARDWARE)
    click.echo(
        f"wiring: every heater heats its ring and every meter channel sees its row ({len(report.responses)} rings)"
    )


#: The commands this module adds to ``chil``.
COMMANDS = (virtual_bench_cmd, bench_check_cmd)
