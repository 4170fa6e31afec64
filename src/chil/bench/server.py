"""Serve a :class:`~chil.bench.virtual.VirtualBench` on loopback TCP: raw SCPI sockets and HiSLIP.

Every instrument gets two ports on 127.0.0.1 (nothing else is ever bound), from background threads:

* a raw socket, '\\n' terminated: ``TCPIP::127.0.0.1::PORT::SOCKET`` (``socket_addresses``);
* HiSLIP (:class:`~chil.bench.link.hislip.HislipServer`): ``TCPIP::127.0.0.1::hislip0,PORT::INSTR``
  (``instr_addresses``) - what PyVISA opens for an ``::INSTR`` address, with PyVISA's default
  terminations.

``addresses`` picks, per instrument, the kind its bench-file address names (``::SOCKET`` stays a
socket; ``::INSTR`` - TCPIP, USB, GPIB - becomes HiSLIP; a serial port becomes a socket, or with
``serial="pty"`` (POSIX) a pseudo-terminal, ``ASRL/dev/pts/N::INSTR``, that a serial client such as
Qontrol's own ``qontrol`` package opens as it would the backplane's USB port). A message
that makes an emulator fail is answered as the instrument would (an error in its queue, no reply)
and the connection stays up; the ``drop-connection`` fault closes it on purpose and the ``hang``
fault leaves it open and silent. Use it as a context manager so it always shuts down.
"""

from __future__ import annotations

import socket
import threading
import time

from chil.bench.link.hislip import HislipServer

__all__ = ["VirtualBenchServer", "PtyServer"]


class PtyServer:
    """Serve ``handle(message) -> bytes | None`` on a pseudo-terminal (POSIX): ``port_name`` is its device.

    The device side is put in raw mode (no echo, no line editing), as a USB serial port is; lines end
    with ``\n`` (a trailing ``\r`` is dropped).
    """

    def __init__(self, handle, *, name: str = "instrument"):
        import os
        import tty

        self.handle, self.name = handle, name
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port_name = os.ttyname(self.slave)
        self._stop = threading.Event()
        self.errors: list[str] = []
        self.thread = threading.Thread(target=self._serve, daemon=True, name=f"pty-{name}")

    @property
    def address(self) -> str:
        """The VISA resource string of the device."""
        return f"ASRL{self.port_name}::INSTR"

    def start(self) -> PtyServer:
        self.thread.start()
        return self

    def _serve(self) -> None:
        import os
        import select

        buf = b""
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.1)
            if not r:
                continue
            try:
                buf += os.read(self.master, 4096)
            except OSError:
                return
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                try:
                    reply = self.handle(line.decode(errors="replace").strip())
                except Exception as e:  # an emulator must never take the link down
                    self.errors.append(f"{self.name}: {type(e).__name__}: {e}")
                    reply = None
                if reply is not None:
                    os.write(self.master, reply + b"\n")

    def stop(self) -> None:
        import os

        self._stop.set()
        self.thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class VirtualBenchServer:
    """``ports`` maps instrument name -> raw-socket port (0 or missing: an ephemeral port); ``addresses`` the
    VISA resource strings once started."""

    def __init__(self, bench, *, ports: dict | None = None, serial: str = "socket"):
        if serial not in ("socket", "pty"):
            raise ValueError(f"serial must be 'socket' or 'pty', got {serial!r}")
        self.bench = bench
        self.ports = dict(ports or {})
        self.serial = serial
        self._ptys: dict[str, PtyServer] = {}
        self._listeners: dict[str, socket.socket] = {}
        self._threads: list[threading.Thread] = []
        self._conns: list[socket.socket] = []
        self._hislip: dict[str, HislipServer] = {}
        self._stop = threading.Event()
        self.socket_addresses: dict[str, str] = {}
        self.instr_addresses: dict[str, str] = {}
        self.addresses: dict[str, str] = {}
        self._errors: list[str] = []
        self._silent: set[str] = set()

    @property
    def hung(self) -> set[str]:
        """Instruments whose ``hang`` fault has started (they read on and answer nothing)."""
        return self._silent | {n for n, h in self._hislip.items() if h.hung}

    @property
    def errors(self) -> list[str]:
        """What went wrong inside an emulator (the links stayed up)."""
        servers: list = [*self._hislip.values(), *self._ptys.values()]
        return self._errors + [e for h in servers for e in h.errors]

    def _limit(self, name: str) -> tuple | None:
        if name in self.bench.drops:
            return self.bench.drops[name], "drop"
        if name in getattr(self.bench, "hangs", {}):
            return self.bench.hangs[name], "hang"
        return None

    def start(self) -> VirtualBenchServer:
        try:
            for name in self.bench.instruments:
                s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("127.0.0.1", int(self.ports.get(name, 0))))
                s.listen(4)
                s.settimeout(0.2)
                self._listeners[name] = s
                self.socket_addresses[name] = f"TCPIP::127.0.0.1::{s.getsockname()[1]}::SOCKET"
                t = threading.Thread(target=self._accept, args=(name, s), daemon=True, name=f"vbench-{name}")
                t.start()
                self._threads.append(t)
                hs = HislipServer(lambda m, n=name: self._handle(n, m), limit=self._limit(name), name=name).start()
                self._hislip[name] = hs
                self.instr_addresses[name] = hs.address
                address = self.bench.config.instruments[name].address.upper()
                if address.startswith("ASRL") and self.serial == "pty":
                    pty = self._ptys[name] = PtyServer(lambda m, n=name: self._handle(n, m), name=name).start()
                    self.addresses[name] = pty.address
                    continue
                kind = "socket" if address.endswith("::SOCKET") or address.startswith("ASRL") else "instr"
                self.addresses[name] = (self.socket_addresses if kind == "socket" else self.instr_addresses)[name]
        except BaseException:
            self.stop()
            raise
        return self

    def _accept(self, name, listener):
        while not self._stop.is_set():
            try:
                conn, _ = listener.accept()
            except (TimeoutError, OSError):
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.settimeout(0.2)
            self._conns.append(conn)
            t = threading.Thread(target=self._serve, args=(name, conn), daemon=True, name=f"vbench-{name}-conn")
            t.start()
            self._threads.append(t)

    def _handle(self, name: str, message: str):
        return self.bench.handle(name, message)

    def _reply(self, name: str, line: bytes):
        try:
            return self._handle(name, line.decode(errors="replace").strip())
        except Exception as e:  # an emulator must never take the link down
            self._errors.append(f"{name}: {type(e).__name__}: {e}")
            return None

    def _serve(self, name, conn):
        buf, served = b"", 0
        limit = self._limit(name)
        with conn:
            while not self._stop.is_set():
                try:
                    chunk = conn.recv(65536)
                except TimeoutError:
                    continue
                except OSError:
                    return
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    served += 1
                    if limit is not None and served > limit[0]:
                        if limit[1] == "drop":
                            return  # the drop-connection fault: the link goes away mid-run
                        self._silent.add(name)
                        continue  # the hang fault: the instrument reads on and never answers
                    reply = self._reply(name, line)
                    if reply is not None:
                        try:
                            conn.sendall(reply + b"\n")
                        except OSError:
                            return

    @property
    def ptys(self) -> dict:
        """Instrument name -> :class:`PtyServer` (``serial="pty"``)."""
        return dict(self._ptys)

    def stop(self) -> None:
        self._stop.set()
        for p in self._ptys.values():
            p.stop()
        for h in self._hislip.values():
            h.stop()
        for s in list(self._listeners.values()) + list(self._conns):
            try:
                s.close()
            except OSError:
                pass
        deadline = time.monotonic() + 3.0  # one shared deadline: connection threads notice the stop together
        for t in self._threads + [t for h in self._hislip.values() for t in h.threads]:
            t.join(timeout=max(0.0, deadline - time.monotonic()))
        self._listeners.clear()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False
