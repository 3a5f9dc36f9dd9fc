"""Byte transports of live inputs: serial (pyserial), TCP client/server, UDP, paced file.

Every source has ``open()``, ``read(timeout) -> bytes | None`` (None: nothing within
``timeout`` s), ``write(data)`` (upstream, e.g. GGA to a caster; ignored where there is no
way back), ``close()``. ``read`` raises :class:`ConnectionError` (or OSError) when the peer
or device went away — the reader reconnects with backoff — :class:`StreamEnded` at the end
of a file, :class:`StreamFatal` for what retrying cannot fix (a missing file, NTRIP 401).
"""

from __future__ import annotations

import errno

import math
import select
import socket
from pathlib import Path

from gnss.io.framing import Framer

from tools.live.pacing import DAY, ReplayClock, frame_time_of_day
from tools.live.spec import StreamSpec

BLOCK = 1 << 16
EPOCH_TOL_S = 5e-4  # frames whose times differ by less belong to one epoch


class StreamEnded(Exception):
    """A finite stream (a file) has delivered everything."""


class StreamFatal(Exception):
    """A stream failure that reconnecting cannot fix; the message is for the user."""


class Source:
    """Base of the byte sources (see the module docstring)."""

    realtime = True

    def __init__(self, spec: StreamSpec) -> None:
        self.spec = spec

    def open(self) -> None:
        raise NotImplementedError

    def read(self, timeout: float) -> bytes | None:
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        pass

    def close(self) -> None:
        pass

    def __str__(self) -> str:
        return self.spec.redacted()


class TcpClientSource(Source):
    """``tcp://HOST:PORT``: connects; a closed connection is a ConnectionError."""

    def __init__(self, spec: StreamSpec, connect_timeout: float = 5.0) -> None:
        super().__init__(spec)
        self.sock: socket.socket | None = None
        self.connect_timeout = connect_timeout

    def open(self) -> None:
        self.sock = socket.create_connection((self.spec.host, self.spec.port),
                                             timeout=self.connect_timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def recv(self, timeout: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not r:
            return None
        data = self.sock.recv(BLOCK)
        if not data:
            raise ConnectionError("connection closed by the peer")
        return data

    def read(self, timeout: float) -> bytes | None:
        return self.recv(timeout)

    def write(self, data: bytes) -> None:
        if self.sock is not None:
            self.sock.sendall(data)

    def close(self) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            finally:
                self.sock = None


class TcpServerSource(Source):
    """``tcpsrv://[HOST]:PORT``: listens and reads every connected client (a receiver or a
    str2str pushing to us); clients come and go without a reconnect of the source."""

    def __init__(self, spec: StreamSpec) -> None:
        super().__init__(spec)
        self.srv: socket.socket | None = None
        self.clients: list[socket.socket] = []

    def open(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((self.spec.host or "127.0.0.1", self.spec.port))
        except OSError:
            s.close()
            raise
        s.listen(4)
        self.srv = s

    def read(self, timeout: float) -> bytes | None:
        r, _, _ = select.select([self.srv, *self.clients], [], [], max(0.0, timeout))
        out = b""
        for s in r:
            if s is self.srv:
                c, _ = s.accept()
                c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self.clients.append(c)
                continue
            try:
                data = s.recv(BLOCK)
            except OSError:
                data = b""
            if not data:
                self.clients.remove(s)
                s.close()
            out += data
        return out or None

    def write(self, data: bytes) -> None:
        for c in list(self.clients):
            try:
                c.sendall(data)
            except OSError:
                self.clients.remove(c)
                c.close()

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.clients = []
        if self.srv is not None:
            self.srv.close()
            self.srv = None


class UdpSource(Source):
    """``udp://[HOST]:PORT``: every datagram received on the port."""

    def __init__(self, spec: StreamSpec) -> None:
        super().__init__(spec)
        self.sock: socket.socket | None = None

    def open(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind((self.spec.host or "127.0.0.1", self.spec.port))
        self.sock = s

    def read(self, timeout: float) -> bytes | None:
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        return self.sock.recv(65535) if r else None

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def serial_hint(e: Exception) -> str:
    """What to do about a serial device that cannot be opened for want of permission: the
    commonest first-day failure on Linux, and retrying does not cure it."""
    if getattr(e, "errno", None) == errno.EACCES:
        return (" (the user may not open it: on Linux add it to the device's group, usually "
                "'dialout' -- sudo usermod -aG dialout $USER -- and log in again)")
    return ""


class SerialSource(Source):
    """``serial:DEVICE[:BAUD]`` through pyserial; a vanished device is a ConnectionError."""

    def __init__(self, spec: StreamSpec) -> None:
        super().__init__(spec)
        self.port = None

    def open(self) -> None:
        import serial

        try:
            self.port = serial.Serial(self.spec.path, self.spec.baud, timeout=0)
        except serial.SerialException as e:
            raise ConnectionError(str(e) + serial_hint(e)) from None

    def read(self, timeout: float) -> bytes | None:
        import serial

        try:
            fd = self.port.fileno()
            r, _, _ = select.select([fd], [], [], max(0.0, timeout))
            if not r:
                return None
            data = self.port.read(self.port.in_waiting or 1)
        except (serial.SerialException, OSError, TypeError) as e:
            raise ConnectionError(f"serial device {self.spec.path}: {e}") from None
        if not data:  # readable but empty: the other end of a pty, or the USB device, left
            raise ConnectionError(f"serial device {self.spec.path} disconnected")
        return data

    def write(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data)

    def close(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            finally:
                self.port = None


def _check_replayable(p: Path, name: str) -> None:
    """StreamFatal for a file the byte-stream decoder would reject whole (every byte
    "outside any frame", 0 epochs and no word why): RINEX text and compressed files."""
    from gnss.io.compressed import compression
    from gnss.io.rinex import sniff

    kind = sniff(p)
    if kind is not None:
        raise StreamFatal(f"{name}: a RINEX {kind.version:.2f} file: live replays UBX/RTCM3/NMEA "
                          "byte streams; process RINEX with `coopland post`")
    packed = compression(p)
    if packed is not None:
        raise StreamFatal(f"{name}: a {packed}-compressed file: unpack it first (live replays "
                          "the bytes as recorded)")


class FileSource(Source):
    """``file:PATH?speed=S``: the log's bytes, one burst per epoch, paced by ``clock``
    (:mod:`tools.live.pacing`); ``speed=max`` reads as fast as the session consumes."""

    def __init__(self, spec: StreamSpec, clock: ReplayClock | None = None) -> None:
        super().__init__(spec)
        self.clock = clock or ReplayClock(spec.speed)
        self.realtime = spec.realtime
        self.f = None
        self._segments = None
        self._pending: tuple[float | None, bytes] | None = None
        self.last_time: float | None = None

    def open(self) -> None:
        p = Path(self.spec.path)
        if not p.is_file():
            raise StreamFatal(f"{self.spec.redacted()}: no such file")
        _check_replayable(p, self.spec.redacted())
        self.f = open(p, "rb")
        self._segments = epoch_bursts(self.f) if not math.isinf(self.spec.speed) else self._blocks()
        first = None
        if not math.isinf(self.spec.speed):
            self._pending = next(self._segments, None)
            if self._pending is not None:
                first = self._pending[0]
                if first is None:  # leading bytes without a time: due with the first epoch
                    nxt = next(self._segments, None)
                    if nxt is not None:
                        self._pending = (nxt[0], self._pending[1] + nxt[1])
                        first = nxt[0]
        self.clock.propose(first)

    def _blocks(self):
        while block := self.f.read(BLOCK):
            yield None, block

    def read(self, timeout: float) -> bytes | None:
        if self._pending is None:
            self._pending = next(self._segments, None)
            if self._pending is None:
                raise StreamEnded(f"{self.spec.redacted()}: end of file")
        t, data = self._pending
        if t is not None and not self.clock.due(t, timeout):
            return None
        self._pending = None
        self.last_time = t  # data time [s of day] of the burst returned (None: undated)
        return data

    def close(self) -> None:
        if self.f is not None:
            self.f.close()
            self.f = None


def epoch_bursts(f):
    """(data time [s of day, unwrapped] or None, bytes) of a binary file object, cut where a
    frame of a later epoch begins: every byte once, in order (garbage included)."""
    framer = Framer()
    buf, buf_start = bytearray(), 0
    cur, last, days = None, None, 0.0
    while block := f.read(BLOCK):
        buf += block
        for fr in framer.feed(block):
            t = frame_time_of_day(fr)
            if t is None:
                continue
            if last is not None and t + days < last - DAY / 2:
                days += DAY
            t += days
            last = t
            if cur is not None and t <= cur + EPOCH_TOL_S:
                continue
            cut = fr.offset - buf_start
            if cut > 0:
                yield cur, bytes(buf[:cut])
                del buf[:cut]
                buf_start = fr.offset
            cur = t
    if buf:
        yield cur, bytes(buf)


def make_source(spec: StreamSpec, clock: ReplayClock | None = None, **kw) -> Source:
    """The source for an input SPEC (``kw``: NTRIP options, see :class:`NtripSource`)."""
    if spec.kind == "tcp":
        return TcpClientSource(spec)
    if spec.kind == "tcpsrv":
        return TcpServerSource(spec)
    if spec.kind == "udp":
        return UdpSource(spec)
    if spec.kind == "serial":
        return SerialSource(spec)
    if spec.kind == "file":
        return FileSource(spec, clock)
    if spec.kind == "ntrip":
        from tools.live.ntrip import NtripSource

        return NtripSource(spec, **kw)
    raise ValueError(f"{spec.redacted()}: not an input")


def backoff_delays(cap: float = 30.0):
    """1, 2, 4, 8, 16, 30, 30, ... seconds."""
    d = 1.0
    while True:
        yield min(d, cap)
        d = min(d * 2, cap)
