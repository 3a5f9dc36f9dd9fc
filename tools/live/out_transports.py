"""Where a live session's solution lines go: a file, stdout, a TCP server (every client), a
TCP client, UDP datagrams, a serial port (:data:`TRANSPORTS`, by SPEC kind). Each takes
``open(header)``, ``send(text)`` (whole lines) and ``close()``; none may make the session wait
for a peer (see :class:`_LineSender`)."""

from __future__ import annotations

import errno
import logging
import os
import select
import socket
import sys
import time

from tools.live.spec import StreamSpec

log = logging.getLogger("coopland.live")


class FileTransport:
    def __init__(self, spec: StreamSpec) -> None:
        self.path = spec.path
        self.f = None

    def open(self, header: str) -> None:
        from pathlib import Path

        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self.f = open(self.path, "w", encoding="ascii", newline="")
        self.send(header)

    def send(self, text: str) -> None:
        if text:
            self.f.write(text)
            self.f.flush()

    def close(self) -> None:
        if self.f is not None:
            self.f.close()
            self.f = None


class StdoutTransport(FileTransport):
    def __init__(self, spec: StreamSpec) -> None:
        self.f = None

    def open(self, header: str) -> None:
        self.f = sys.stdout
        self.send(header)

    def close(self) -> None:
        if self.f is not None:
            self.f.flush()
            self.f = None


class TcpServerTransport:
    """Listens; every client gets the header on connecting, then every line. A client that
    cannot take a line within SEND_TIMEOUT_S is dropped (a stalled reader never blocks the
    session)."""

    SEND_TIMEOUT_S = 0.05

    def __init__(self, spec: StreamSpec) -> None:
        self.addr = (spec.host or "127.0.0.1", spec.port)
        self.name = f"tcpsrv://{spec.host}:{spec.port}"
        self.srv = None
        self.clients: list[socket.socket] = []
        self.peers: dict[socket.socket, str] = {}
        self.header = b""

    def open(self, header: str) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(self.addr)
        except OSError as e:
            s.close()
            raise OSError(f"output tcpsrv://{self.addr[0]}:{self.addr[1]}: {e}") from None
        s.listen(8)
        s.setblocking(False)
        self.srv, self.header = s, header.encode()

    def _accept(self) -> None:
        while select.select([self.srv], [], [], 0)[0]:
            try:
                c, _ = self.srv.accept()
            except BlockingIOError:
                return
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            c.settimeout(self.SEND_TIMEOUT_S)
            self.clients.append(c)
            self.peers[c] = "%s:%d" % c.getpeername()[:2]   # kept: a reset peer has no name left
            log.info("output %s: client %s connected", self.name, self.peers[c])
            self._send_one(c, self.header)

    def _send_one(self, c: socket.socket, data: bytes) -> None:
        if not data:
            return
        try:
            c.sendall(data)
        except OSError as e:
            if c in self.clients:
                self.clients.remove(c)
            why = (f"did not take a line within {self.SEND_TIMEOUT_S * 1000:g} ms"
                   if isinstance(e, TimeoutError) else "gone")
            log.warning("output %s: client %s dropped (%s)", self.name, self.peers.pop(c, "?"), why)
            c.close()

    def send(self, text: str) -> None:
        self._accept()
        data = text.encode()
        for c in list(self.clients):
            self._send_one(c, data)

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.clients = []
        self.peers.clear()
        if self.srv is not None:
            self.srv.close()
            self.srv = None


class _Backlog:
    """Bytes a non-blocking peer has not taken yet, so that the session never waits for it.
    Over CAP the oldest whole lines not yet begun are dropped (counted): a peer that stalls
    and resumes gets the newest solutions, and never a part of a line followed by another."""

    CAP = 16 * 1024   # ~10 s of 10 Hz .pos lines: older ones are no use to a real-time reader

    def __init__(self) -> None:
        self.buf = bytearray()
        self.partial = False   # the first line in buf is partly written already
        self.dropped = 0       # lines

    def clear(self) -> None:
        self.buf.clear()
        self.partial = False

    def put(self, data: bytes) -> None:
        self.buf += data
        if len(self.buf) <= self.CAP:
            return
        lines = self.buf.splitlines(keepends=True)
        head = [lines.pop(0)] if self.partial else []
        while lines[1:] and sum(map(len, head + lines)) > self.CAP:
            lines.pop(0)
            self.dropped += 1
        self.buf = bytearray().join(head + lines)

    def drain(self, write) -> None:
        """``write(buf)`` -> bytes taken (0 when the peer is full), until all are taken."""
        while self.buf:
            n = write(self.buf)
            if not n:
                return
            self.partial = self.buf[n - 1] != 0x0A
            del self.buf[:n]
        self.partial = False

    def finish(self, write, waitable, timeout_s: float) -> None:
        """At the end: wait up to ``timeout_s`` for the peer to take the rest (``waitable``:
        what select() waits on to write); what it does not take is counted as dropped."""
        end = time.monotonic() + timeout_s
        try:
            while self.buf and (left := end - time.monotonic()) > 0:
                if select.select([], [waitable], [], left)[1]:
                    self.drain(write)
        except (OSError, ValueError):
            pass
        self.dropped += self.buf.count(b"\n") + (0 if self.buf.endswith(b"\n") or not self.buf else 1)
        self.clear()


class _Link:
    """What a user is told of an output whose peer comes and goes: once when it is lost (and
    that lines are dropped meanwhile), once when it is back, and at the end how many lines
    were dropped -- not a warning per epoch."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.down = False
        self.was_up = False
        self.dropped = 0   # lines dropped while the peer was away

    def up(self) -> None:
        if self.down or not self.was_up:
            log.info("output %s: connected%s", self.name, " again" if self.was_up else "")
        self.down, self.was_up = False, True

    def lost(self, why: str) -> None:
        if not self.down:
            log.warning("output %s: %s; its lines are dropped until it is back (retried each second)",
                        self.name, why)
        self.down = True

    def drop(self, data: bytes) -> None:
        self.dropped += max(1, data.count(b"\n"))

    def report(self, backlog: _Backlog, written: int) -> None:
        n = self.dropped + backlog.dropped
        if n:
            log.warning("output %s: %d of %d lines dropped (peer away or not reading)",
                        self.name, n, written)


class _LineSender:
    """The part of the TCP client and serial transports that keeps the session from waiting:
    lines go through a :class:`_Backlog` to a non-blocking ``_write`` while the peer is up
    (``_up()``), are dropped and counted while it is not, and a write error is the peer lost
    (``_lost(why)``: the subclass closes its end and retries later)."""

    CLOSE_FLUSH_S = 1.0   # at the end, how long the backlog may take to go out

    def __init__(self, name: str) -> None:
        self.link = _Link(name)
        self.backlog = _Backlog()
        self.header = b""
        self.sent = 0

    @property
    def dropped(self) -> int:
        return self.link.dropped + self.backlog.dropped

    def _deliver(self, data: bytes) -> None:
        if not self._up():
            if data:
                self.link.drop(data)
            return
        if data:
            self.backlog.put(data)
            self.sent += 1
        try:
            self.backlog.drain(self._write)
        except OSError as e:
            self._lost(e.strerror or str(e))

    def _finish(self, waitable) -> None:
        """At the end: give the backlog CLOSE_FLUSH_S to go out, then say what was lost."""
        if waitable is not None:
            self.backlog.finish(self._write, waitable, self.CLOSE_FLUSH_S)
        self.link.report(self.backlog, self.sent + self.link.dropped)


class TcpClientTransport(_LineSender):
    """Connects to HOST:PORT and sends every line, without ever making the session wait:
    the connection is made non-blocking and retried at most once a second while the peer is
    away (a peer behind a firewall that drops packets made each attempt block the engine for
    its whole timeout), lines go out non-blocking through a bounded :class:`_Backlog`, and
    every connection starts with the header. Lines while no connection is up are dropped,
    counted, and said once per outage."""

    RETRY_S = 1.0
    CONNECT_TIMEOUT_S = 5.0

    def __init__(self, spec: StreamSpec) -> None:
        super().__init__(f"tcp://{spec.host}:{spec.port}")
        self.addr = (spec.host, spec.port)
        self.sock = None
        self.connected = False
        self._next_try = 0.0
        self._deadline = 0.0

    def open(self, header: str) -> None:
        self.header = header.encode()
        try:  # the one blocking step, at start: a host name that does not resolve is an error
            info = socket.getaddrinfo(self.addr[0], self.addr[1], socket.AF_INET, socket.SOCK_STREAM)
        except OSError as e:
            raise OSError(f"output {self.link.name}: {e}") from None
        self.addr = info[0][4]
        self._connect()

    def _connect(self) -> None:
        now = time.monotonic()
        self._next_try = now + self.RETRY_S
        self._deadline = now + self.CONNECT_TIMEOUT_S
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setblocking(False)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        err = s.connect_ex(self.addr)
        if err not in (0, errno.EINPROGRESS, errno.EALREADY, errno.EWOULDBLOCK):
            s.close()
            self.link.lost(os.strerror(err))
            return
        self.sock, self.connected = s, False
        self._poll_connect()

    def _poll_connect(self) -> None:
        if not select.select([], [self.sock], [], 0)[1]:
            if time.monotonic() > self._deadline:
                self._drop_connection(f"no answer within {self.CONNECT_TIMEOUT_S:g} s")
            return
        err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        if err:
            self._drop_connection(os.strerror(err))
            return
        self.connected = True
        self.backlog.clear()
        self.backlog.put(self.header)
        self.link.up()

    def _drop_connection(self, why: str) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock, self.connected = None, False
        self.backlog.clear()   # a part of a line may have gone: the next connection starts afresh
        self.link.lost(why)

    def _write(self, buf) -> int:
        try:
            return self.sock.send(buf)
        except (BlockingIOError, InterruptedError):
            return 0

    def _up(self) -> bool:
        if self.sock is None and time.monotonic() >= self._next_try:
            self._connect()
        elif self.sock is not None and not self.connected:
            self._poll_connect()
        return self.connected

    _lost = _drop_connection

    def send(self, text: str) -> None:
        self._deliver(text.encode())

    def close(self) -> None:
        self._finish(self.sock if self.connected else None)
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.connected = False


class UdpTransport:
    def __init__(self, spec: StreamSpec) -> None:
        self.addr = (spec.host, spec.port)
        self.sock = None

    def open(self, header: str) -> None:
        # resolved once: sendto() with a host name asks the resolver at every datagram, and
        # a slow DNS then holds the engine at every epoch
        try:
            info = socket.getaddrinfo(self.addr[0], self.addr[1], socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as e:
            raise OSError(f"output udp://{self.addr[0]}:{self.addr[1]}: {e}") from None
        self.addr = info[0][4]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, text: str) -> None:
        if text:
            self.sock.sendto(text.encode(), self.addr)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class SerialTransport(_LineSender):
    """Writes every line to a serial device without making the session wait: a port whose
    reader stopped (or hardware flow control holding it) fills the tty's buffer, and each
    blocking write then held the engine for its timeout; a device that vanishes is reopened
    at most once a second, as the serial input is. Whole lines only (:class:`_Backlog`)."""

    RETRY_S = 1.0

    def __init__(self, spec: StreamSpec) -> None:
        super().__init__(f"serial:{spec.path}")
        self.spec = spec
        self.port = None
        self._next_try = 0.0

    def _open_port(self):
        import serial

        return serial.Serial(self.spec.path, self.spec.baud, write_timeout=0)

    def open(self, header: str) -> None:
        import serial

        try:
            self.port = self._open_port()
        except serial.SerialException as e:
            from tools.live.transports import serial_hint

            raise OSError(f"output serial:{self.spec.path}: {e}{serial_hint(e)}") from None
        self.link.up()
        self.header = header.encode()
        self.backlog.put(self.header)
        self._deliver(b"")

    def _write(self, buf) -> int:
        # os.write on pyserial's non-blocking descriptor: pyserial's own write() with a zero
        # write_timeout retries a full buffer (EAGAIN) in a busy loop instead of returning
        try:
            return os.write(self.port.fd, buf)
        except (BlockingIOError, InterruptedError):
            return 0

    def _up(self) -> bool:
        import serial

        if self.port is None and time.monotonic() >= self._next_try:
            try:
                self.port = self._open_port()
                self.link.up()
                self.backlog.put(self.header)
            except serial.SerialException:
                self._next_try = time.monotonic() + self.RETRY_S
        return self.port is not None

    def _lost(self, why: str) -> None:
        self._close_port()
        self.backlog.clear()
        self._next_try = time.monotonic() + self.RETRY_S
        self.link.lost(why)

    def _close_port(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except Exception:  # noqa: BLE001 - a vanished device may fail to close: it is gone either way
                pass
            self.port = None

    def send(self, text: str) -> None:
        self._deliver(text.encode())

    def close(self) -> None:
        self._finish(self.port.fd if self.port is not None else None)
        self._close_port()


TRANSPORTS = {"file": FileTransport, "stdout": StdoutTransport, "tcpsrv": TcpServerTransport,
              "tcp": TcpClientTransport, "udp": UdpTransport, "serial": SerialTransport}
