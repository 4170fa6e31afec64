"""A bench session's safety net: termination signals and the run record.

:class:`TerminationSignals` makes SIGTERM and SIGHUP behave like Ctrl-C inside a
``with BenchChip(...)`` block: the handler raises :class:`~chil.bench.errors.BenchInterrupted`
(a KeyboardInterrupt), so the block unwinds through the safe state and the record is written.
While the safe state and close run, signals are *deferred* (remembered, raised once the
heaters are safe), so a second signal cannot cut a ramp short. Handlers are installed only
from the main thread (Python delivers signals there) and the previous ones are restored on
close.
"""

from __future__ import annotations

import signal
import threading
from datetime import UTC, datetime

from chil.bench.errors import BenchInterrupted

__all__ = ["TerminationSignals", "now_utc", "RECORD_SCHEMA"]

RECORD_SCHEMA = "chil.bench-run/2"

#: Signals handled like Ctrl-C.
SIGNAL_NAMES = ("SIGTERM", "SIGHUP")


def now_utc() -> str:
    """The present time in UTC, ISO 8601 to the second (for run records)."""
    return datetime.now(UTC).isoformat(timespec="seconds")


class TerminationSignals:
    """Install/restore handlers that raise BenchInterrupted (or defer the signal while ``deferred``)."""

    def __init__(self):
        self.previous: dict = {}
        self.deferred = False
        self.pending: str | None = None

    def install(self) -> None:
        if threading.current_thread() is not threading.main_thread() or self.previous:
            return
        for name in SIGNAL_NAMES:
            sig = getattr(signal, name, None)
            if sig is not None:
                self.previous[sig] = signal.signal(sig, self._handler)

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        self.previous = {}

    def _handler(self, signum, frame) -> None:
        name = signal.Signals(signum).name
        if self.deferred:
            self.pending = self.pending or name
            return
        raise BenchInterrupted(name)

    def raise_pending(self) -> None:
        """Raise a signal that arrived while deferred (after the bench is safe)."""
        if self.pending is not None:
            name, self.pending = self.pending, None
            raise BenchInterrupted(name)
