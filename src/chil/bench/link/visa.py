"""A PyVISA link with every I/O bounded in time, and the checks of a bench file's addresses.

:func:`open_visa_adapter` opens a VISA resource ('@py' backend by default) with '\\n' terminations,
the driver's serial settings, ``open_timeout`` and I/O timeout ``timeout_s``, and on raw sockets
TCP_NODELAY (pyvisa-py 0.8 does not apply ``VI_ATTR_TCPIP_NODELAY``; without it every write
followed by a query waits for a delayed ACK, ~40 ms on Linux). :class:`LinkVISAAdapter` adds what
pyvisa-py leaves unbounded or silent:

* a write waits at most ``timeout_s`` for the socket to accept it (pyvisa-py's socket write waits
  in ``select`` without a timeout);
* a link the instrument closed is :class:`LinkClosed` at once (pyvisa-py reads an end of stream
  as "no data yet" until its timeout, and its ``clear()`` spins forever on it);
* ``flush_read_buffer`` drops what is buffered and never calls ``clear()``;
* ``read_line_bytes(timeout_s)`` reads one raw reply line or returns None after ``timeout_s``:
  what a driver's resynchronisation uses after an interrupted query.

:func:`check_address` refuses, when a bench file is loaded, a resource string that PyVISA cannot
parse or that names no message-based resource (``ValueError``: exit code 2).
"""

from __future__ import annotations

import errno
import select
import socket
import time

from pymeasure.adapters import VISAAdapter

from chil.bench.link.adapters import MessageStats

__all__ = [
    "LinkClosed",
    "LinkVISAAdapter",
    "open_visa_adapter",
    "check_address",
    "describe_open_failure",
    "MESSAGE_BASED",
]

#: (interface, resource class) pairs chil can talk to (PyVISA message-based resources).
MESSAGE_BASED = {("TCPIP", "INSTR"), ("TCPIP", "SOCKET"), ("USB", "INSTR"), ("GPIB", "INSTR"), ("ASRL", "INSTR")}


class LinkClosed(ConnectionError):
    """The instrument (or the network) closed the link."""


def check_address(address: str) -> str:
    """``address`` if PyVISA parses it as a message-based resource; ValueError saying what is allowed."""
    from pyvisa import rname

    try:
        parsed = rname.parse_resource_name(address)
    except rname.InvalidResourceName as e:
        raise ValueError(f"{address!r} is not a VISA resource string ({e})") from None
    kind = (parsed.interface_type, parsed.resource_class)
    if kind not in MESSAGE_BASED:
        raise ValueError(
            f"{address!r} is a {'::'.join(kind)} resource; chil talks to TCPIP::host::INSTR, "
            "TCPIP::host::hislip0[,port]::INSTR, TCPIP::host::port::SOCKET, USB…::INSTR, GPIB…::INSTR or ASRL…::INSTR"
        )
    return address


def _session(res):
    """pyvisa-py's session object behind a resource (None for another VISA library)."""
    return getattr(getattr(res, "visalib", None), "sessions", {}).get(getattr(res, "session", None))


def _socket_of(res) -> socket.socket | None:
    """The socket of a raw ``::SOCKET`` resource opened by pyvisa-py, else None."""
    sock = getattr(_session(res), "interface", None)
    return sock if isinstance(sock, socket.socket) else None


class LinkVISAAdapter(VISAAdapter):
    """pymeasure's VISA adapter with message counts, bounded writes, closed-link detection and raw line reads."""

    def __init__(self, address: str, *, timeout_s: float, **kwargs):
        super().__init__(address, **kwargs)
        self.stats = MessageStats()
        self._awaiting = False  # a message was sent and its reply not yet counted (one round trip per reply)
        self.timeout_s = float(timeout_s)
        self.closed_reason: str | None = None
        self._sock = _socket_of(self.connection)
        if self._sock is not None:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            error = self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if error:  # pyvisa-py's non-blocking connect reports a refused connection only here
                self.close()
                raise ConnectionRefusedError(error, f"connection refused ({errno.errorcode.get(error, error)})")

    # ------------------------------------------------------------------ closed links
    def _closed(self, why: str) -> LinkClosed:
        self.closed_reason = self.closed_reason or why
        return LinkClosed(self.closed_reason)

    def _peer_closed(self) -> bool:
        """True if a raw socket has reached the end of its stream with nothing left to read."""
        if self._sock is None or len(getattr(_session(self.connection), "_pending_buffer", b"")) > 0:
            return False
        try:
            r, _, _ = select.select([self._sock], [], [], 0)
            return bool(r) and self._sock.recv(1, socket.MSG_PEEK) == b""
        except OSError:
            return True

    def _check_open(self) -> None:
        if self.closed_reason is not None:
            raise LinkClosed(self.closed_reason)
        if self._peer_closed():
            raise self._closed("the instrument closed the connection")

    # ------------------------------------------------------------------ I/O
    def _write(self, command: str, **kwargs) -> None:
        self._check_open()
        if self._sock is not None:
            _, w, _ = select.select([], [self._sock], [], self.timeout_s)
            if not w:
                raise TimeoutError(f"the link did not accept a message within {self.timeout_s:g} s")
        self.stats.sent += 1
        self._awaiting = True
        try:
            super()._write(command, **kwargs)
        except Exception as e:
            raise self._failed(e, "sending") from e

    def _failed(self, error: Exception, doing: str) -> Exception:
        """A VISA timeout stays what it is; any other failure of the connection (a closed socket, a HiSLIP
        channel dropped) is LinkClosed."""
        import pyvisa

        if isinstance(error, pyvisa.errors.VisaIOError) and not self._peer_closed():
            return error
        return self._closed(f"the connection failed while {doing} ({type(error).__name__}: {error})")

    def _read(self, **kwargs) -> str:
        self._check_open()
        try:
            out = super()._read(**kwargs)
        except Exception as e:
            raise self._failed(e, "reading") from e
        if self._awaiting:
            self.stats.replies += 1
            self._awaiting = False
        return out

    def _read_bytes(self, count: int, break_on_termchar: bool = False, **kwargs) -> bytes:
        self._check_open()
        if count < 0 and self._awaiting:
            self.stats.replies += 1
            self._awaiting = False
        try:
            return super()._read_bytes(count, break_on_termchar, **kwargs)
        except Exception as e:
            raise self._failed(e, "reading") from e

    def read_line_bytes(self, timeout_s: float) -> bytes | None:
        """One raw reply line (up to its '\\n'), or None if none arrives within ``timeout_s``."""
        import pyvisa

        self._check_open()
        res, old = self.connection, self.connection.timeout
        res.timeout = max(1, int(timeout_s * 1000))
        try:
            return bytes(res.read_raw())
        except pyvisa.errors.VisaIOError as e:
            if e.error_code != pyvisa.constants.StatusCode.error_timeout or self._peer_closed():
                raise self._failed(e, "reading") from e
            return None
        except Exception as e:
            raise self._failed(e, "reading") from e
        finally:
            res.timeout = old

    def flush_read_buffer(self) -> None:
        """Drop buffered reply bytes (at most one read per 4 kB pending, never ``clear()``)."""
        session = _session(self.connection)
        if self._sock is None or session is None:
            deadline = time.monotonic() + self.timeout_s
            while time.monotonic() < deadline and self.read_line_bytes(0.02) is not None:
                pass
            return
        getattr(session, "_pending_buffer", bytearray()).clear()
        for _ in range(1024):
            r, _, _ = select.select([self._sock], [], [], 0)
            if not r or not self._sock.recv(4096):
                return

    def close(self) -> None:
        """Close the resource (a raw socket or HiSLIP link closes at once; nothing is waited for)."""
        try:
            super().close()
        finally:
            try:
                self.connection.close()
            except Exception:  # already closed, or the library refuses: nothing more to release
                pass


def open_visa_adapter(
    address: str, *, timeout_s: float = 5.0, visa_library: str = "@py", serial: dict | None = None
) -> LinkVISAAdapter:
    """Open ``address`` with PyVISA: '\\n' terminations, ``timeout_s`` for opening and every I/O, ``serial``
    settings for ASRL resources. Errors are those of PyVISA / the operating system (the caller names them)."""
    ms = max(1, int(timeout_s * 1000))
    return LinkVISAAdapter(
        address,
        timeout_s=timeout_s,
        visa_library=visa_library,
        read_termination="\n",
        write_termination="\n",
        timeout=ms,
        open_timeout=ms,
        asrl=dict(serial or {}),
    )


def describe_open_failure(error: BaseException, address: str, timeout_s: float) -> str:
    """Why opening ``address`` failed, in words (the VISA or OS error kept at the end)."""
    text = f"{type(error).__name__}: {error}"
    low = text.lower()
    if isinstance(error, ConnectionRefusedError) or "refused" in low:
        return f"connection refused: nothing listens there (is the instrument on, is the port right?) [{text}]"
    if isinstance(error, TimeoutError) or "timed out" in low or "tmo" in low or "-1073807339" in low:
        return f"no answer within timeout_s = {timeout_s:g} s (is it on, and on this network?) [{text}]"
    if "rsrc_nfound" in low or "-1073807343" in low:
        return f"nothing answered within timeout_s = {timeout_s:g} s (is it on, is the address right?) [{text}]"
    if address.upper().startswith("ASRL"):
        return f"the serial port cannot be opened (does it exist, is it in use?) [{text}]"
    if isinstance(error, socket.gaierror):
        return f"unknown host [{text}]"
    return text
