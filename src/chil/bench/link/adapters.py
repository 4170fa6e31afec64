"""How drivers reach an instrument: pymeasure adapters, message counts and block replies.

Drivers are pymeasure instruments and talk through a :class:`pymeasure.adapters.Adapter`:

* :class:`chil.bench.link.visa.LinkVISAAdapter` - a PyVISA resource with every I/O bounded in
  time (:func:`chil.bench.link.visa.open_visa_adapter`);
* :class:`EmulatorAdapter` - an in-process emulator (the virtual bench) with an optional
  print of every message (``name> message``): the dry run;
* :func:`query_block` - an IEEE 488.2 definite-length block reply, parsed by PyVISA
  (``read_binary_values`` on a VISA resource, ``pyvisa.util.from_ieee_block`` otherwise, e.g.
  under :func:`pymeasure.test.expected_protocol`).

Both adapters count messages (``stats``: sent and replies read) so that a run can report its
SCPI round-trips; an adapter supplied by the user (bring your own instrument) is not counted.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from pymeasure.adapters import Adapter
from pyvisa.util import from_ieee_block

__all__ = [
    "MessageStats",
    "EmulatorAdapter",
    "query_block",
    "ensure_timeout",
    "root_instrument",
    "message_stats",
    "visa_resource",
]


@dataclass
class MessageStats:
    """Messages sent and replies read (a reply is one round-trip, the cost that dominates on a network)."""

    sent: int = 0
    replies: int = 0

    @property
    def writes(self) -> int:
        """Messages that expected no reply."""
        return self.sent - self.replies

    @property
    def queries(self) -> int:
        """Replies read (round trips)."""
        return self.replies


class EmulatorAdapter(Adapter):
    """Adapter to an in-process responder with ``handle(message) -> bytes | None`` (no sockets).

    ``echo``: print every sent message as ``name> message`` to ``stream`` (default stdout): the dry run.
    A read with no pending reply raises :class:`TimeoutError`, as a VISA read would time out.
    """

    def __init__(self, responder, *, name: str = "instrument", echo: bool = False, stream=None, **kwargs):
        super().__init__(**kwargs)
        self.responder, self.name, self.echo, self.stream = responder, name, echo, stream
        self.connection = None
        self.stats = MessageStats()
        self.timeout_s = 5.0
        self._pending = bytearray()
        self._awaiting = False  # one round trip per reply, however many lines it has

    def _write(self, command: str, **kwargs) -> None:
        self.stats.sent += 1
        self._awaiting = True
        if self.echo:
            print(f"{self.name}> {command}", file=self.stream if self.stream is not None else sys.stdout)
        reply = self.responder.handle(command)
        if reply is not None:
            self._pending += reply + b"\n"

    def _write_bytes(self, content: bytes, **kwargs) -> None:
        self._write(content.decode(errors="replace").rstrip("\n"))

    def _take(self, count: int) -> bytes:
        if not self._pending:
            raise TimeoutError(
                f"{self.name}: no reply (the instrument treated the last message as a command, "
                "or refused it: read its error queue)"
            )
        count = len(self._pending) if count < 0 else count
        out = bytes(self._pending[:count])
        del self._pending[:count]
        return out

    def _read(self, **kwargs) -> str:
        end = self._pending.find(b"\n")
        line = self._take(end + 1 if end >= 0 else -1)
        self._count_reply()
        return line.decode(errors="replace").rstrip("\r\n")

    def _count_reply(self) -> None:
        if self._awaiting:
            self.stats.replies += 1
            self._awaiting = False

    def _read_bytes(self, count: int, break_on_termchar: bool = False, **kwargs) -> bytes:
        if count < 0:
            self._count_reply()
        return self._take(count)

    def read_line_bytes(self, timeout_s: float) -> bytes | None:
        """One raw reply line (with its terminator), or None when nothing is pending (never blocks)."""
        if not self._pending:
            return None
        end = self._pending.find(b"\n")
        return self._take(end + 1 if end >= 0 else -1)

    def flush_read_buffer(self) -> None:
        """Drop every pending reply."""
        self._pending.clear()

    def close(self) -> None:
        """Drop pending replies (there is no connection to close)."""
        self._pending.clear()

    def __repr__(self) -> str:
        return f"<EmulatorAdapter({self.name})>"


def root_instrument(obj):
    """The instrument that owns ``obj`` (an instrument or a pymeasure channel of one)."""
    while hasattr(obj, "parent"):
        obj = obj.parent
    return obj


def visa_resource(adapter):
    """The PyVISA message-based resource behind ``adapter``, or None (emulator, replay)."""
    import pyvisa

    conn = getattr(adapter, "connection", None)
    return conn if isinstance(conn, pyvisa.resources.MessageBasedResource) else None


def query_block(obj, command: str, datatype: str = "f") -> np.ndarray:
    """Send ``command`` through ``obj`` (instrument or channel) and parse its IEEE 488.2 block reply.

    datatype : 'f' little-endian float32, 'd' float64, 'H' uint16 (``struct`` codes, as PyVISA). A failure
    while the reply is read marks the instrument's link out of step (its next message resynchronises).
    """
    inst = root_instrument(obj)
    adapter = inst.adapter
    obj.write(command)
    try:
        res = visa_resource(adapter)
        if res is not None:
            values = res.read_binary_values(datatype=datatype, is_big_endian=False, container=np.array)
            if getattr(adapter, "_awaiting", False):
                adapter.stats.replies += 1
                adapter._awaiting = False
            return np.asarray(values, dtype=float)
        return np.asarray(from_ieee_block(adapter.read_bytes(-1), datatype, False), dtype=float)  # type: ignore[arg-type]
    except BaseException as e:
        failed = getattr(inst, "link_failed", None)
        err = e if failed is None else failed(e, f"reading the reply to {command!r}")
        if err is e:
            raise
        raise err from e


def ensure_timeout(obj, seconds: float) -> None:
    """Raise the I/O timeout of ``obj``'s connection to at least ``seconds`` (long averaging, sweeps)."""
    adapter = root_instrument(obj).adapter
    res = visa_resource(adapter)
    if res is not None:
        res.timeout = max(float(res.timeout or 0), seconds * 1000.0)
    elif hasattr(adapter, "timeout_s"):
        adapter.timeout_s = max(adapter.timeout_s, seconds)


def message_stats(obj) -> MessageStats | None:
    """Message counts of ``obj``'s adapter, or None for an adapter chil did not open."""
    return getattr(root_instrument(obj).adapter, "stats", None)
