"""The server side of HiSLIP (IVI-6.1), enough for the virtual bench to serve ``TCPIP::host::hislip0,PORT::INSTR``.

A HiSLIP client opens two TCP connections to one port: the *synchronous* channel (``Initialize`` ->
``InitializeResponse`` with a session id; then ``Data``/``DataEnd`` messages carrying program
messages and replies, ``DeviceClearComplete``, ``Trigger``) and the *asynchronous* one
(``AsyncInitialize`` with that session id -> ``AsyncInitializeResponse``; then ``AsyncMaxMsgSize``,
``AsyncLock``, ``AsyncLockInfo``, ``AsyncStatusQuery``, ``AsyncDeviceClear``,
``AsyncRemoteLocalControl``). Every message starts with the 16-byte header ``"HS"``, type, control
code, 32-bit message parameter and 64-bit payload length (big-endian). A reply goes back as one
``DataEnd`` whose message parameter is the id of the request's ``DataEnd``, payload terminated by
``\\n`` (the response message terminator). This is what PyVISA-py's HiSLIP client
(``pyvisa_py.protocols.hislip``) sends and expects; no overlapped mode, no locking beyond answering.
"""

from __future__ import annotations

import itertools
import socket
import struct
import threading

__all__ = ["HislipServer"]

HEADER = struct.Struct("!2sBBIQ")
(INITIALIZE, INITIALIZE_RESPONSE, FATAL_ERROR, ERROR, ASYNC_LOCK, ASYNC_LOCK_RESPONSE, DATA, DATA_END) = range(8)
DEVICE_CLEAR_COMPLETE, DEVICE_CLEAR_ACK, ASYNC_REMOTE_LOCAL, ASYNC_REMOTE_LOCAL_RESPONSE, TRIGGER = 8, 9, 10, 11, 12
ASYNC_MAX_MSG_SIZE, ASYNC_MAX_MSG_SIZE_RESPONSE, ASYNC_INITIALIZE, ASYNC_INITIALIZE_RESPONSE = 15, 16, 17, 18
ASYNC_DEVICE_CLEAR, ASYNC_STATUS_QUERY, ASYNC_STATUS_RESPONSE, ASYNC_DEVICE_CLEAR_ACK = 19, 21, 22, 23
ASYNC_LOCK_INFO, ASYNC_LOCK_INFO_RESPONSE = 24, 25
MAX_MSG_SIZE = 1 << 20


def _recv_exact(conn: socket.socket, n: int) -> bytes:
    out = bytearray()
    while len(out) < n:
        chunk = conn.recv(n - len(out))
        if not chunk:
            raise ConnectionError("the client closed the connection")
        out += chunk
    return bytes(out)


def _send(conn: socket.socket, kind: int, control: int = 0, parameter: int = 0, payload: bytes = b"") -> None:
    conn.sendall(HEADER.pack(b"HS", kind, control, parameter & 0xFFFF_FFFF, len(payload)) + payload)


def _receive(conn: socket.socket) -> tuple[int, int, int, bytes]:
    prologue, kind, control, parameter, length = HEADER.unpack(_recv_exact(conn, HEADER.size))
    if prologue != b"HS":
        raise ConnectionError("not a HiSLIP message")
    return kind, control, parameter, _recv_exact(conn, length) if length else b""


class HislipServer:
    """Serve ``handle(message) -> bytes | None`` over HiSLIP on 127.0.0.1:``port`` (0: a free port).

    ``limit``: (n, action) - after n messages the link is closed ("drop") or left silent ("hang").
    ``errors``: what went wrong inside ``handle`` (the link stays up).
    """

    def __init__(self, handle, *, port: int = 0, limit: tuple | None = None, name: str = "instrument"):
        self.handle, self.limit, self.name = handle, limit, name
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", int(port)))
        self._listener.listen(8)
        self._listener.settimeout(0.2)
        self.port = self._listener.getsockname()[1]
        self._stop = threading.Event()
        self._sessions = itertools.count(1)
        self._conns: list[socket.socket] = []
        self.threads: list[threading.Thread] = []
        self.errors: list[str] = []
        self.served = 0
        self.hung = False

    @property
    def address(self) -> str:
        """The VISA resource string of this server."""
        return f"TCPIP::127.0.0.1::hislip0,{self.port}::INSTR"

    def start(self) -> HislipServer:
        """Accept connections in a background thread."""
        self._spawn(self._accept)
        return self

    def _spawn(self, target, *args) -> None:
        t = threading.Thread(target=target, args=args, daemon=True, name=f"hislip-{self.name}")
        t.start()
        self.threads.append(t)

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except (TimeoutError, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._conns.append(conn)
            self._spawn(self._serve, conn)

    def _serve(self, conn: socket.socket) -> None:
        with conn:
            try:
                kind, control, parameter, payload = _receive(conn)
                if kind == INITIALIZE:
                    session = next(self._sessions)
                    _send(conn, INITIALIZE_RESPONSE, 0, (0x0100 << 16) | session)
                    self._sync(conn)
                elif kind == ASYNC_INITIALIZE:
                    _send(conn, ASYNC_INITIALIZE_RESPONSE, 0, int.from_bytes(b"CH\x00\x00", "big"))
                    self._async(conn)
                else:
                    _send(conn, FATAL_ERROR, 3, 0, b"Invalid Initialization sequence")
            except (ConnectionError, OSError):
                return

    def _sync(self, conn: socket.socket) -> None:
        message = bytearray()
        while not self._stop.is_set():
            kind, control, parameter, payload = _receive(conn)
            if kind == DEVICE_CLEAR_COMPLETE:
                message.clear()
                _send(conn, DEVICE_CLEAR_ACK, control)
            elif kind in (DATA, DATA_END):
                message += payload
                if kind == DATA_END:
                    text, message = bytes(message), bytearray()
                    if not self._program_message(conn, text, parameter):
                        return
            elif kind != TRIGGER:
                _send(conn, ERROR, 1, 0, b"Unrecognized Message Type")

    def _program_message(self, conn: socket.socket, text: bytes, message_id: int) -> bool:
        """Answer every line of one program message; False once the link must close (drop fault)."""
        for line in text.decode(errors="replace").splitlines():
            if not line.strip():
                continue
            self.served += 1
            if self.limit is not None and self.served > self.limit[0]:
                self.hung = self.limit[1] == "hang"
                return self.limit[1] != "drop"  # hang: read on, never answer
            try:
                reply = self.handle(line.strip())
            except Exception as e:  # an emulator must never take the link down
                self.errors.append(f"{self.name}: {type(e).__name__}: {e}")
                reply = None
            if reply is not None:
                _send(conn, DATA_END, 0, message_id, reply + b"\n")
        return True

    def _async(self, conn: socket.socket) -> None:
        while not self._stop.is_set():
            kind, control, parameter, payload = _receive(conn)
            if kind == ASYNC_MAX_MSG_SIZE:
                _send(conn, ASYNC_MAX_MSG_SIZE_RESPONSE, 0, 0, struct.pack("!Q", MAX_MSG_SIZE))
            elif kind == ASYNC_LOCK:
                _send(conn, ASYNC_LOCK_RESPONSE, 1)
            elif kind == ASYNC_LOCK_INFO:
                _send(conn, ASYNC_LOCK_INFO_RESPONSE, 0, 0)
            elif kind == ASYNC_STATUS_QUERY:
                _send(conn, ASYNC_STATUS_RESPONSE, 0)
            elif kind == ASYNC_DEVICE_CLEAR:
                _send(conn, ASYNC_DEVICE_CLEAR_ACK, 0)
            elif kind == ASYNC_REMOTE_LOCAL:
                _send(conn, ASYNC_REMOTE_LOCAL_RESPONSE, 0)
            else:
                _send(conn, ERROR, 1, 0, b"Unrecognized Message Type")

    def stop(self) -> None:
        """Close the listener and every connection."""
        self._stop.set()
        for s in [self._listener, *self._conns]:
            try:
                if s is not self._listener:
                    s.shutdown(socket.SHUT_RDWR)  # wakes the thread blocked in recv
            except OSError:
                pass
            try:
                s.close()
            except OSError:
                pass
