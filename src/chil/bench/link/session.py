"""The link of one driver: named failures, and resynchronisation after an interrupted exchange.

:class:`LinkMixin` sits in front of pymeasure's ``Instrument`` in every chil driver (channels talk
through their instrument, so it sees every message):

* a failure inside ``write``/``read`` (a timeout, a closed link, a PyVISA error, Ctrl-C or SIGTERM in
  the middle of a query) marks the link *out of step*: a reply may still be on its way;
* the next message on a link out of step is preceded by a resynchronisation: the driver's
  ``sync_message()`` (a query whose reply cannot be confused with any other, e.g. ``*IDN?;*IDN?``)
  is sent and raw reply lines are read and dropped until its reply arrives, within
  ``min(timeout_s, SYNC_TIMEOUT_S)`` - so a late reply of the interrupted query is never parsed as
  the answer to anything that follows (``BenchChip`` also marks every link out of step when an
  exception unwinds through it); a link whose resynchronisation gets no answer is *unreachable*:
  every later message fails at once with the same error (no second wait) until ``reset_link()``;
* every failure becomes a :class:`~chil.bench.errors.LinkError` naming the instrument, its address
  and the bench-file table (``link_where`` is set by ``BenchChip``), or stays what it was
  (``KeyboardInterrupt``, ``InstrumentError``, ``LimitError``);
* ``guard(command)`` runs before anything is sent (heater sources refuse commands there).
"""

from __future__ import annotations

import logging
import time
from typing import NoReturn

from chil.bench.errors import InstrumentError, LinkError

__all__ = ["LinkMixin", "SYNC_TIMEOUT_S"]

#: Every message and reply of every instrument, at DEBUG level (``chil -vv`` or ``--log-file`` with ``-vv``).
_io = logging.getLogger("chil.bench.io")

#: Longest wait for the reply to a resynchronisation query, s (heater sources answer in milliseconds).
SYNC_TIMEOUT_S = 1.0


class LinkMixin:
    """Mixin in front of ``pymeasure.instruments.Instrument``: resynchronisation and named link errors."""

    name: str
    adapter: object
    link_address: str | None = None
    link_field: str | None = None
    _link_dirty = False
    _link_syncing = False
    _link_dead: BaseException | None = None
    _sync_count = 0

    # ------------------------------------------------------------------ what the driver says
    def sync_message(self) -> tuple[str, object]:
        """(query, predicate on a reply line) of the resynchronisation: SCPI ``*IDN?;*IDN?`` by default."""
        return "*IDN?;*IDN?", lambda line: line.count(";") == 1 and line.split(";")[0] == line.split(";")[1] != ""

    def guard(self, command: str) -> None:
        """Refuse ``command`` before it is sent (LimitError); every command passes here by default."""

    # ------------------------------------------------------------------ failures
    @property
    def link_timeout_s(self) -> float:
        """The I/O timeout of this link, s."""
        return float(getattr(self.adapter, "timeout_s", 5.0))

    def link_where(self) -> str:
        """The instrument, its address and its bench-file table, for messages."""
        parts = [p for p in (self.link_address, self.link_field) if p]
        return f"{self.name} ({'; '.join(parts)})" if parts else self.name

    def link_failed(self, error: BaseException, doing: str) -> BaseException:
        """Mark the link out of step; the exception to raise for ``error`` raised while ``doing``."""
        from chil.chip import LimitError

        self._link_dirty = True
        if not isinstance(error, Exception) or isinstance(error, (InstrumentError, LimitError)):
            return error
        if isinstance(error, TimeoutError) or "timeout" in type(error).__name__.lower() or "VI_ERROR_TMO" in str(error):
            what = (
                f"no reply within {self.link_timeout_s:g} s while {doing}: is it on, and at this address? "
                "(raise timeout_s in its [instruments] table if it is slow)"
            )
        elif isinstance(error, (ConnectionError, OSError)):
            what = f"link lost while {doing}: {error}"
        else:  # anything else raised by the I/O itself (VISA, pyserial, a protocol or an unusable reply)
            what = f"I/O failed while {doing}: {type(error).__name__}: {error}"
        return LinkError(
            f"{self.link_where()}: {what}", instrument=self.name, address=self.link_address, field=self.link_field
        )

    def _raise(self, error: BaseException, doing: str) -> NoReturn:
        err = self.link_failed(error, doing)
        if err is error:
            raise error
        raise err from error

    # ------------------------------------------------------------------ I/O
    def write(self, command: str, **kwargs) -> None:
        """Guard, resynchronise if out of step, then send ``command``."""
        self.guard(command)
        if self._link_dirty and not self._link_syncing:
            self.resync()
        _io.debug("%s> %s", self.name, command)
        try:
            super().write(command, **kwargs)  # type: ignore[misc]
        except BaseException as e:
            self._raise(e, f"sending {command!r}")

    def write_bytes(self, content: bytes, **kwargs) -> None:
        """Raw bytes, through the same guard (decoded) and resynchronisation as ``write``."""
        self.guard(bytes(content).decode(errors="replace"))
        if self._link_dirty and not self._link_syncing:
            self.resync()
        try:
            super().write_bytes(content, **kwargs)  # type: ignore[misc]
        except BaseException as e:
            self._raise(e, "sending bytes")

    def write_binary_values(self, command: str, values, *args, **kwargs) -> None:
        """A command with a binary block: the command passes the guard first (a block is never a setpoint)."""
        self.guard(command)
        if self._link_dirty and not self._link_syncing:
            self.resync()
        try:
            super().write_binary_values(command, values, *args, **kwargs)  # type: ignore[misc]
        except BaseException as e:
            self._raise(e, f"sending {command!r}")

    def read(self, **kwargs) -> str:
        """One reply; a failure marks the link out of step."""
        try:
            reply = super().read(**kwargs)  # type: ignore[misc]
        except BaseException as e:
            self._raise(e, "reading a reply")
        _io.debug("%s< %s", self.name, reply)
        return reply

    def read_bytes(self, count: int, **kwargs) -> bytes:
        """``count`` bytes (-1: a whole reply); a failure marks the link out of step."""
        try:
            reply = super().read_bytes(count, **kwargs)  # type: ignore[misc]
        except BaseException as e:
            self._raise(e, "reading a reply")
        _io.debug("%s< %d bytes", self.name, len(reply))
        return reply

    def reset_link(self) -> None:
        """Forget that the link was unreachable (the next message resynchronises and tries again)."""
        self._link_dead = None
        self._link_dirty = True

    def mark_out_of_step(self) -> None:
        """A reply may be pending (an exchange was cut short): resynchronise before the next message."""
        self._link_dirty = True

    def _line(self, timeout_s: float) -> str | None:
        reader = getattr(self.adapter, "read_line_bytes", None)
        if reader is not None:
            raw = reader(timeout_s)
            return None if raw is None else raw.decode(errors="replace").strip()
        try:  # an adapter chil did not open: its own read, with its own timeout
            return str(super().read()).strip()  # type: ignore[misc]
        except Exception:
            return None

    def resync(self) -> None:
        """Send the sync query and drop every reply line before its answer (bounded in time)."""
        if self._link_dead is not None:
            raise self._link_dead
        message, matches = self.sync_message()
        self._link_syncing = True
        try:
            deadline = time.monotonic() + min(self.link_timeout_s, SYNC_TIMEOUT_S)
            super().write(message)  # type: ignore[misc]
            dropped = 0
            while True:
                left = deadline - time.monotonic()
                line = self._line(max(left, 0.001)) if left > 0 else None
                if line is None:
                    raise LinkError(
                        f"{self.link_where()}: no answer to the resynchronisation query {message!r} within "
                        f"{min(self.link_timeout_s, SYNC_TIMEOUT_S):g} s after an interrupted exchange",
                        instrument=self.name,
                        address=self.link_address,
                        field=self.link_field,
                    )
                if matches(line):  # type: ignore[operator]
                    break
                dropped += 1
        except BaseException as e:
            self._link_syncing = False
            err = self.link_failed(e, "resynchronising")
            if isinstance(err, LinkError):
                self._link_dead = err
            if err is e:
                raise
            raise err from e
        self._link_syncing = False
        self._link_dirty = False
        self._sync_count += 1
        stats = getattr(self.adapter, "stats", None)
        if stats is not None and getattr(self.adapter, "_awaiting", False):
            stats.replies += 1
            self.adapter._awaiting = False  # type: ignore[attr-defined]
        self.last_sync_dropped = dropped
