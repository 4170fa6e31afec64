"""Serve a :class:`~chil.bench.virtual.VirtualBench` on loopback TCP: raw SCPI sockets and HiSLIP.

Every instrument gets two ports on 127.0.0.1 (nothing else is ever bound), from background threads:

* a raw socket, '\\n' terminated: ``TCPIP::127.0.0.1::PORT::SOCKET`` (``socket_addresses``);
* HiSLIP (:class:`~chil.bench.link.hislip.HislipServer`): ``TCPIP::127.0.0.1::hislip0,PORT::INSTR``
  (``instr_addresses``) - what PyVISA opens for an ``::INSTR`` address, with PyVISA's default
  terminations.

``addresses`` picks, per instrument, the kind its bench-file address names (``::SOCKET`` stays a
socket; ``::INSTR`` - TCPIP, USB, GPIB - becomes HiSLIP; a serial port becomes a socket). A message
that makes an emulator fail is answered as the instrument would (an error in its queue, no reply)
and the connection stays up; the ``drop-connection`` fault closes it on purpose and the ``hang``
fault leaves it open and silent. Use it as a context manager so it always shuts down.
"""

from __future__ import annotations

import socket
import threading
import time

from chil.bench.link.hislip import HislipServer

__all__ = ["VirtualBenchServer"]


class VirtualBenchServer:
    """``ports`` maps instrument name -> raw-socket port (0 or missing: an ephemeral port); ``addresses`` the
    VISA resource strings once started."""

    def __init__(self, bench, *, ports: dict | None = None):
        self.bench = bench
        self.ports = dict(ports or {})
        self._listeners: dict[str, socket.socket] = {}
        self._threads: list[threading.Thread] = []
        self._conns: list[socket.socket] = []
        self._hislip: dict[str, HislipServer] = {}
        self._stop = threading.Event()
        self.socket_addresses: dict[str, str] = {}
        self.instr_addresses: dict[str, str] = {}
        self.addresses: dict[str, str] = {}
        self._errors: list[str] = []

    @property
    def errors(self) -> list[str]:
        """What went wrong inside an emulator (the links stayed up)."""
        return self._errors + [e for h in self._hislip.values() for e in h.errors]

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
                        continue  # the hang fault: the instrument reads on and never answers
                    reply = self._reply(name, line)
                    if reply is not None:
                        try:
                            conn.sendall(reply + b"\n")
                        except OSError:
                            return

    def stop(self) -> None:
        self._stop.set()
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
