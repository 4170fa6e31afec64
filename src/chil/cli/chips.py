"""One code path for the twin and the bench: get a chip, then run the same code on it.

``open_chip`` yields the built-in twin (preset, seed, ``--param``) or the connected lab bench
of a bench file (``--bench FILE``, ``--dry-run``); ``program_report`` turns a programming
result into the same JSON keys on both (``true_bits`` is null on the bench, where there is no
ground truth; ``scpi_round_trips`` is null on the twin).
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from chil.cli.common import build_params

__all__ = ["open_chip", "is_twin", "program_report", "REPORT_KEYS"]

#: The keys of ``chil program --json``, on the twin and on the bench.
REPORT_KEYS = (
    "method",
    "outcome",
    "stop_reason",
    "reached",
    "requested_bits",
    "bits",
    "true_bits",
    "iterations",
    "iterations_to_9bit",
    "programming",
    "calibration",
    "lab_time_s",
    "cpu_time_s",
    "rows",
    "cols",
    "message",
    "flagged_rings",
    "infeasible_rings",
    "plan",
    "preparation",
    "findings",
    "common_mode",
    "scpi_round_trips",
    "p_mA2",
)


@contextlib.contextmanager
def open_chip(
    *,
    bench_path=None,
    dry_run: bool = False,
    record=None,
    preset: str = "paper-4x4",
    rows=None,
    cols=None,
    seed: int = 0,
    params=(),
):
    """The chip a command runs on: the lab bench of ``bench_path`` (connected inside the block, left in its
    safe state on any error) or a twin fabricated from the preset / generated bank with ``seed``."""
    import click

    if dry_run and bench_path is None:
        raise click.UsageError("--dry-run needs --bench FILE")
    if bench_path is not None:
        from chil.cli.bench_cmds import open_bench

        with contextlib.ExitStack() as stack:
            stream = None
            if dry_run:  # the SCPI stream: stderr, or the --scpi-log file; stdout keeps the command's output
                log = click.get_current_context(silent=True)
                log_path = None if log is None else log.meta.get("chil.scpi_log")
                stream = stack.enter_context(open(log_path, "w")) if log_path else click.get_text_stream("stderr")
            try:
                with open_bench(bench_path, dry_run=dry_run, record=record, stream=stream) as chip:
                    yield chip
            except BaseException as e:
                e.add_note("heaters set to their safe state")
                raise
        return
    from chil.twin import make_twin

    yield make_twin(build_params(preset, rows, cols, params), seed=seed)


def is_twin(chip) -> bool:
    """Whether ``chip`` is the digital twin (it knows its true weights; a bench does not)."""
    return hasattr(chip, "true_weights")


def _round_trips(chip):
    stats = getattr(chip, "message_stats", None)
    return None if stats is None else stats()["total"]["queries"]


def program_report(chip, res, *, cpu_time_s: float, round_trips_before=None, session=None) -> dict:
    """The JSON report of one programming run (``REPORT_KEYS``), the same on twin and bench; ``session``: the
    :class:`chil.Session` it was prepared in (how, and what the preparation found)."""
    out = res.summary()
    trips = _round_trips(chip)
    out.update(
        true_bits=(float(_true_bits(chip, res)) if is_twin(chip) else None),
        iterations=int(np.max(res.iterations)),
        calibration=res.calibration.as_dict(),
        cpu_time_s=cpu_time_s,
        rows=chip.rows,
        cols=chip.cols,
        p_mA2=res.p_mA2,
        scpi_round_trips=None if trips is None else trips - (round_trips_before or 0),
        preparation=None if session is None else session.preparation,
        findings=[] if session is None else [f.as_dict() for f in session.findings],
    )
    return {k: out.get(k) for k in REPORT_KEYS}


def report_lines(out: dict) -> list[str]:
    """The report of one programming run for people, rounded and with units: outcome and stop reason,
    precision, cost of the programming and of the calibration apart, the heater drive (P and current), the
    message."""

    def cost(c: dict) -> str:
        raw = f" ({c['raw_readings']} raw readings)" if c.get("raw_readings", 0) > c["readings"] else ""
        spectra = f", {c['spectra']} spectra" if c["spectra"] else ""
        return f"{c['readings']} readings{raw}{spectra}, {c['lab_time_s']:.2f} s of lab time"

    true = "" if out["true_bits"] is None else f", {out['true_bits']:.2f} true"
    lines = [
        f"{'method':12s} {out['method']}",
        f"{'outcome':12s} {out['outcome']} ({out['stop_reason']})",
        f"{'precision':12s} {out['bits']:.2f} bit measured{true}; {out['requested_bits']:g} bit requested",
        f"{'iterations':12s} {out['iterations']}",
        f"{'programming':12s} {cost(out['programming'])}",
        f"{'calibration':12s} {cost(out['calibration'])}",
        f"{'lab time':12s} {out['lab_time_s']:.2f} s in all",
    ]
    lines += heater_lines(out["p_mA2"])
    lines.append(f"{'message':12s} {out['message']}")
    return lines


def heater_lines(p_mA2) -> list[str]:
    """The heater drive of a bank for people: P = I^2 (mA^2) and the current I (mA) of every ring, one line per
    row (a summary line for banks of more than 8 columns or rows)."""
    p = np.asarray(p_mA2, dtype=float)
    if p.ndim > 2:  # trials: the first one
        p = p.reshape((-1,) + p.shape[-2:])[0]
    i_mA = np.sqrt(np.clip(p, 0.0, None))
    if p.shape[0] > 8 or p.shape[1] > 8:
        return [
            f"{'heaters':12s} P {p.min():.2f}-{p.max():.2f} mA^2, I {i_mA.min():.3f}-{i_mA.max():.3f} mA "
            f"({p.size} rings; total {p.sum():.1f} mA^2)"
        ]
    out = []
    for r in range(p.shape[0]):
        cells = "  ".join(f"{pp:6.2f} mA^2 = {ii:5.3f} mA" for pp, ii in zip(p[r], i_mA[r], strict=True))
        out.append(f"{'heaters' if r == 0 else '':12s} row {r}: {cells}")
    return out


def _true_bits(chip, res) -> float:
    from chil.metrics import bit_precision

    return float(bit_precision(chip.true_weights(res.p_mA2), res.target, axis=None))


class cpu_timer:
    """Process time spent inside the block (s), in ``.seconds``."""

    def __enter__(self):
        self._t0 = time.process_time()
        self.seconds = 0.0
        return self

    def __exit__(self, *exc):
        self.seconds = time.process_time() - self._t0
        return False
