"""Progress of long work, for people: one contract between the code that works and whatever shows it.

Code that takes time reports what it is doing through :func:`task`, and never prints:

    with progress.task("identification: coded sweeps", total=2 * n_codes) as t:
        for ...:
            ...
            t.advance()

By default a reporter writes one log line per step (logger ``chil.progress``, level INFO) and nothing
else; the command line installs a reporter that draws a progress bar with an ETA on a terminal
(:func:`use`). The reporter is a context variable, not module state: threads and tests that install
their own do not disturb each other.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

__all__ = ["Task", "Reporter", "LogReporter", "task", "use", "current"]

_log = logging.getLogger("chil.progress")


@dataclass
class Task:
    """One piece of long work: its name, how many steps it has (None: unknown) and how many are done."""

    name: str
    total: int | None = None
    done: int = 0
    started_s: float = field(default_factory=time.monotonic)
    reporter: Reporter | None = None

    def advance(self, steps: int = 1, *, note: str = "") -> None:
        """``steps`` more steps are done (``note``: what the last one found, for the log)."""
        self.done += steps
        if self.reporter is not None:
            self.reporter.update(self, note)

    @property
    def elapsed_s(self) -> float:
        """Wall time since the task started (s)."""
        return time.monotonic() - self.started_s


class Reporter:
    """Shows tasks: the default shows nothing; subclasses log lines or draw bars."""

    def start(self, t: Task) -> None:  # noqa: B027 -- a no-op default, not abstract
        """A task began."""

    def update(self, t: Task, note: str) -> None:  # noqa: B027
        """A task advanced."""

    def finish(self, t: Task) -> None:  # noqa: B027
        """A task ended (done or not)."""


class LogReporter(Reporter):
    """One INFO line per step on the ``chil.progress`` logger (what logs and non-terminals get)."""

    def start(self, t: Task) -> None:
        """Log the task's start and its size."""
        _log.info("%s: started%s", t.name, "" if t.total is None else f" ({t.total} steps)")

    def update(self, t: Task, note: str) -> None:
        """Log the step done, with an estimate of the time left where the size is known."""
        left = ""
        if t.total and 0 < t.done < t.total:
            left = f", about {t.elapsed_s / t.done * (t.total - t.done):.0f} s left"
        of = "" if t.total is None else f"/{t.total}"
        _log.info("%s: %d%s%s%s", t.name, t.done, of, left, f" ({note})" if note else "")

    def finish(self, t: Task) -> None:
        """Log the task's end and its wall time."""
        _log.info("%s: finished in %.1f s", t.name, t.elapsed_s)


_reporter: contextvars.ContextVar[Reporter | None] = contextvars.ContextVar("chil_progress_reporter", default=None)


def current() -> Reporter:
    """The reporter progress goes to in this context (a :class:`LogReporter` unless :func:`use` set one)."""
    return _reporter.get() or LogReporter()


@contextlib.contextmanager
def use(reporter: Reporter) -> Iterator[Reporter]:
    """Send progress to ``reporter`` inside the block."""
    token = _reporter.set(reporter)
    try:
        yield reporter
    finally:
        _reporter.reset(token)


@contextlib.contextmanager
def task(name: str, *, total: int | None = None) -> Iterator[Task]:
    """A task reported to the current reporter from start to finish (also when the block raises)."""
    reporter = current()
    t = Task(name=name, total=total, reporter=reporter)
    reporter.start(t)
    try:
        yield t
    finally:
        reporter.finish(t)
