"""What a person sees while a command runs: progress bars, log lines, ``--quiet``, ``-v`` and ``--log-file``.

The root command calls :func:`setup` once per invocation. Library code never prints: it reports long work
through :mod:`chil.progress` and logs through :mod:`logging` (``chil.*`` loggers; every SCPI message of the
bench at DEBUG level on ``chil.bench.io``). Here:

* on a terminal, progress is drawn by :class:`RichProgress` (a bar per running task with steps done, the
  elapsed time and an estimate of the time left, and the last step's note), unless ``--quiet``;
* elsewhere (a pipe, a batch job) progress goes to the ``chil.progress`` logger, one line per step
  (:class:`chil.progress.LogReporter`); those lines reach stderr with ``-v`` and the log file always;
* stderr gets WARNING and above by default (INFO with ``-v``, DEBUG with ``-vv``; nothing but errors with
  ``--quiet``); ``--log-file FILE`` gets INFO and above (DEBUG with ``-vv``), appended, with timestamps.

Handlers and levels are removed again when the command ends, so one process may run many commands.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Any

import click

from chil import progress

__all__ = ["setup", "RichProgress", "console_options"]


class RichProgress(progress.Reporter):
    """A :class:`chil.progress.Reporter` drawing rich progress bars with an ETA on a terminal (stderr).

    One bar per running task (nested tasks below their parents); a task that took more than
    ``keep_after_s`` leaves one line with its wall time when it finishes.
    """

    def __init__(self, *, console=None, keep_after_s: float = 2.0):
        from rich.console import Console

        self.console = console if console is not None else Console(stderr=True)
        self.keep_after_s = keep_after_s
        self._progress: Any = None
        self._ids: dict[int, Any] = {}

    def _bar(self):
        if self._progress is None:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                TextColumn("{task.fields[note]}"),
                console=self.console,
                transient=True,
            )
            self._progress.start()
        return self._progress

    def start(self, t: progress.Task) -> None:
        """Add a bar for the task (an indeterminate one when its size is unknown)."""
        self._ids[id(t)] = self._bar().add_task(t.name, total=t.total, note="")

    def update(self, t: progress.Task, note: str) -> None:
        """Move the task's bar to its steps done and show the note."""
        if id(t) in self._ids and self._progress is not None:
            self._progress.update(self._ids[id(t)], completed=t.done, note=note[:60])

    def finish(self, t: progress.Task) -> None:
        """Remove the task's bar; keep a line for a long task; stop drawing when no task is left."""
        tid = self._ids.pop(id(t), None)
        if self._progress is None or tid is None:
            return
        self._progress.remove_task(tid)
        if t.elapsed_s >= self.keep_after_s:
            of = "" if t.total is None else f" ({t.done}/{t.total})"
            self._progress.console.print(f"{t.name}: done in {t.elapsed_s:.1f} s{of}", highlight=False)
        if not self._ids:
            self._progress.stop()
            self._progress = None


class _Formatter(logging.Formatter):
    """Log lines with UTC timestamps."""

    def __init__(self):
        super().__init__("%(asctime)sZ %(levelname)-7s %(name)s: %(message)s", "%Y-%m-%dT%H:%M:%S")
        self.converter = time.gmtime


def setup(ctx: click.Context, *, verbose: int = 0, quiet: bool = False, log_file=None) -> None:
    """Install the progress display and the logging of one command invocation (undone when ``ctx`` closes)."""
    logger = logging.getLogger("chil")
    old_level, old_propagate = logger.level, logger.propagate
    handlers: list[logging.Handler] = []
    stderr_level = logging.ERROR if quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
    if log_file is not None:
        try:
            fh = logging.FileHandler(log_file, mode="a", encoding="utf-8", delay=False)
        except OSError as e:
            raise click.BadParameter(
                f"{log_file}: cannot be written ({e.strerror or e})", param_hint="--log-file"
            ) from None
        fh.setLevel(logging.DEBUG if verbose >= 2 else logging.INFO)
        fh.setFormatter(_Formatter())
        handlers.append(fh)
    tty = sys.stderr.isatty()
    if tty and not quiet:
        from rich.logging import RichHandler

        reporter = RichProgress()
        sh: logging.Handler = RichHandler(console=reporter.console, show_path=False, show_time=False)
        ctx.with_resource(progress.use(reporter))
    else:
        sh = logging.StreamHandler(sys.stderr)
        sh.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        if quiet:
            ctx.with_resource(progress.use(progress.Reporter()))  # nothing shown, nothing logged
    sh.setLevel(stderr_level)
    handlers.append(sh)
    levels = [h.level for h in handlers]
    logger.setLevel(min(levels))
    logger.propagate = False
    for h in handlers:
        logger.addHandler(h)

    def undo() -> None:
        for h in handlers:
            logger.removeHandler(h)
            h.close()
        logger.setLevel(old_level)
        logger.propagate = old_propagate

    ctx.call_on_close(undo)


def console_options(f):
    """``-v/--verbose``, ``-q/--quiet`` and ``--log-file FILE`` of the root command."""
    f = click.option(
        "--log-file",
        type=click.Path(dir_okay=False),
        default=None,
        help="append log lines (progress, one line per step; bench I/O with -vv) to this file",
    )(f)
    f = click.option("-q", "--quiet", is_flag=True, help="no progress display, no log lines; results and errors only")(
        f
    )
    f = click.option(
        "-v", "--verbose", count=True, help="log lines on stderr: -v progress (one line per step), -vv bench I/O too"
    )(f)
    return f
