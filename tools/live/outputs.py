"""Solution outputs of a live session: a format (pos, nmea, json) over a transport (file,
stdout, TCP server/client, UDP, serial). Whole lines are written and flushed per epoch.

``pos``: the RTKLIB .pos of ``coopland post`` (same header lines, same columns, epochs
without a solution as ``%`` comments); a TCP client gets the header when it connects.
``nmea``: GGA and RMC (:mod:`gnss.solution.output`), plus HDT (base -> rover heading) in
moving-base mode. ``json``: one object per line — time, status, position, ENU baseline,
sigmas, satellites, ratio, age of differential, latency.
"""

from __future__ import annotations

import errno
import io
import json
import logging
import math
import os
import select
import socket
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from tools.live.spec import StreamSpec, parse_output
from tools.live.status import LiveSolution

log = logging.getLogger("coopland.live")


@dataclass(frozen=True)
class OutputContext:
    """What the formats need to know of the session."""

    mode: str = "single"
    options: object = None          # RtkOptions (RTK modes) or None
    enu: bool = False               # pos: ENU baseline columns instead of llh
    time_format: str = "tow"
    inputs: list = field(default_factory=list)
    spp_options: object = None      # SppOptions of single mode (None: the defaults)


# --- formats ---------------------------------------------------------------------------
class PosFormat:
    def __init__(self, ctx: OutputContext) -> None:
        from gnss.solution.output import PosWriter

        if ctx.mode == "single":
            from gnss.spp.solver import SppOptions

            from tools.cli.post import spp_header_lines

            extra = spp_header_lines(ctx.spp_options or SppOptions())
        else:
            from tools.cli.post_rtk import rtk_header_lines

            extra = rtk_header_lines(ctx.options)
        self.enu = ctx.enu and ctx.mode != "single"
        self._buf = io.StringIO()
        self.writer = PosWriter(self._buf, "enu" if self.enu else "llh", ctx.time_format,
                                comment_failures=True, program=f"coopland live --mode {ctx.mode}",
                                inputs=ctx.inputs, extra=extra)
        self.writer.write_header()
        self.header = self._take()

    def _take(self) -> str:
        text = self._buf.getvalue()
        self._buf.seek(0)
        self._buf.truncate()
        return text

    def format(self, ls: LiveSolution) -> str:
        s = ls.solution
        if self.enu:
            from tools.cli.post_rtk import relative_or_none

            s = relative_or_none(s)
        self.writer.write(s)
        return self._take()


class NmeaFormat:
    header = ""

    def __init__(self, ctx: OutputContext) -> None:
        self.heading = ctx.mode == "moving-base"

    def format(self, ls: LiveSolution) -> str:
        from gnss.solution.output import nmea_gga, nmea_hdt, nmea_rmc

        s = ls.solution
        out = nmea_gga(s) + "\r\n" + nmea_rmc(s) + "\r\n"
        if self.heading:
            out += nmea_hdt(ls.heading_deg) + "\r\n"
        return out


def _num(v: float, nd: int = 4):
    return round(float(v), nd) if math.isfinite(v) else None


class JsonFormat:
    header = ""

    def __init__(self, ctx: OutputContext) -> None:
        pass

    def format(self, ls: LiveSolution) -> str:
        return json.dumps(solution_record(ls), separators=(",", ":")) + "\n"


def solution_record(ls: LiveSolution) -> dict:
    """The JSON object of one solution (positions ECEF and geodetic WGS84, baseline ENU at
    the base [m], sigmas ENU [m], times GPST)."""
    s = ls.solution
    week, tow = s.time.week_tow(3)
    rec = {"time": s.time.iso(), "week": week, "tow": tow,
           "status": ls.status_name, "q": s.status, "ns": s.ns, "sats": list(s.sats),
           "ratio": _num(s.ratio, 2), "age_s": _num(s.age_s, 3),
           "latency_ms": _num(1e3 * ls.latency_s, 2), "wait_ms": _num(1e3 * ls.wait_s, 2),
           "solve_ms": _num(1e3 * ls.solve_s, 2), "base_late": ls.base_late,
           "ecef": None, "llh": None, "enu": None, "sd_enu": None, "heading_deg": None}
    if s.ok and np.all(np.isfinite(s.pos)):
        lat, lon, h = s.llh
        rec["ecef"] = [float(v) for v in s.pos]  # full precision: comparable with post
        rec["llh"] = [_num(math.degrees(lat), 9), _num(math.degrees(lon), 9), _num(h)]
        rec["sd_enu"] = [_num(v) for v in s.sd_enu]
        enu = ls.baseline_enu
        if enu is not None:
            rec["enu"] = [_num(v) for v in enu]
            hd = ls.heading_deg
            rec["heading_deg"] = None if hd is None else _num(hd, 3)
    if s.reason:
        rec["reason"] = s.reason
    return rec


FORMATS = {"pos": PosFormat, "nmea": NmeaFormat, "json": JsonFormat}


# --- transports ------------------------------------------------------------------------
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


class TcpClientTransport:
    """Connects to HOST:PORT and sends every line, without ever making the session wait:
    the connection is made non-blocking and retried at most once a second while the peer is
    away (a peer behind a firewall that drops packets made each attempt block the engine for
    its whole timeout), lines go out non-blocking through a bounded :class:`_Backlog`, and
    every connection starts with the header. Lines while no connection is up are dropped,
    counted, and said once per outage."""

    RETRY_S = 1.0
    CONNECT_TIMEOUT_S = 5.0
    CLOSE_FLUSH_S = 1.0   # at the end, how long the backlog may take to go out

    def __init__(self, spec: StreamSpec) -> None:
        self.addr = (spec.host, spec.port)
        self.link = _Link(f"tcp://{spec.host}:{spec.port}")
        self.sock = None
        self.connected = False
        self.header = b""
        self.backlog = _Backlog()
        self.sent = 0
        self._next_try = 0.0
        self._deadline = 0.0

    @property
    def dropped(self) -> int:
        return self.link.dropped + self.backlog.dropped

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

    def send(self, text: str) -> None:
        data = text.encode()
        if self.sock is None and time.monotonic() >= self._next_try:
            self._connect()
        elif self.sock is not None and not self.connected:
            self._poll_connect()
        if not self.connected:
            if data:
                self.link.drop(data)
            return
        if data:
            self.backlog.put(data)
            self.sent += 1
        try:
            self.backlog.drain(self._write)
        except OSError as e:
            self._drop_connection(e.strerror or str(e))

    def close(self) -> None:
        if self.sock is not None and self.connected:
            self.backlog.finish(self._write, self.sock, self.CLOSE_FLUSH_S)
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        self.connected = False
        self.link.report(self.backlog, self.sent + self.link.dropped)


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


class SerialTransport:
    """Writes every line to a serial device without making the session wait: a port whose
    reader stopped (or hardware flow control holding it) fills the tty's buffer, and each
    blocking write then held the engine for its timeout; a device that vanishes is reopened
    at most once a second, as the serial input is. Whole lines only (:class:`_Backlog`)."""

    RETRY_S = 1.0

    def __init__(self, spec: StreamSpec) -> None:
        self.spec = spec
        self.port = None
        self.header = b""
        self.link = _Link(f"serial:{spec.path}")
        self.backlog = _Backlog()
        self.sent = 0
        self._next_try = 0.0

    @property
    def dropped(self) -> int:
        return self.link.dropped + self.backlog.dropped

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
        self._flush()

    def _write(self, buf) -> int:
        # os.write on pyserial's non-blocking descriptor: pyserial's own write() with a zero
        # write_timeout retries a full buffer (EAGAIN) in a busy loop instead of returning
        try:
            return os.write(self.port.fd, buf)
        except (BlockingIOError, InterruptedError):
            return 0

    def _flush(self) -> None:
        try:
            self.backlog.drain(self._write)
        except OSError as e:
            self._lost(e.strerror or str(e))

    def _lost(self, why: str) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - a vanished device may fail to close: it is gone either way
            pass
        self.port = None
        self.backlog.clear()
        self._next_try = time.monotonic() + self.RETRY_S
        self.link.lost(why)

    def send(self, text: str) -> None:
        import serial

        data = text.encode()
        if self.port is None and time.monotonic() >= self._next_try:
            try:
                self.port = self._open_port()
                self.link.up()
                self.backlog.put(self.header)
            except serial.SerialException:
                self._next_try = time.monotonic() + self.RETRY_S
        if self.port is None:
            if data:
                self.link.drop(data)
            return
        if data:
            self.backlog.put(data)
            self.sent += 1
        self._flush()

    CLOSE_FLUSH_S = 1.0   # at the end, how long the backlog may take to go out

    def close(self) -> None:
        if self.port is not None:
            self.backlog.finish(self._write, self.port.fd, self.CLOSE_FLUSH_S)
            try:
                self.port.close()
            except Exception:  # noqa: BLE001 - see _lost
                pass
            self.port = None
        self.link.report(self.backlog, self.sent + self.link.dropped)


TRANSPORTS = {"file": FileTransport, "stdout": StdoutTransport, "tcpsrv": TcpServerTransport,
              "tcp": TcpClientTransport, "udp": UdpTransport, "serial": SerialTransport}


class Output:
    """One output SPEC: ``open()``, ``write(LiveSolution)``, ``flush()``, ``close()``."""

    def __init__(self, spec: StreamSpec, ctx: OutputContext) -> None:
        if spec.kind not in TRANSPORTS:
            raise ValueError(f"{spec.redacted()}: not an output")
        self.spec = spec
        self.format = FORMATS[spec.fmt or "pos"](ctx)
        self.transport = TRANSPORTS[spec.kind](spec)
        self.written = 0

    def open(self) -> None:
        self.transport.open(self.format.header)

    def write(self, ls: LiveSolution) -> None:
        self.transport.send(self.format.format(ls))
        self.written += 1

    def flush(self) -> None:
        f = getattr(self.transport, "f", None)
        if f is not None:
            f.flush()

    def close(self) -> None:
        self.transport.close()

    def __str__(self) -> str:
        return self.spec.redacted()


def make_output(o, ctx: OutputContext) -> Output:
    """An :class:`Output` from a SPEC string, a parsed spec, or an Output (returned as is)."""
    if isinstance(o, Output) or hasattr(o, "write") and hasattr(o, "open"):
        return o
    spec = o if isinstance(o, StreamSpec) else parse_output(str(o))
    return Output(spec, ctx)
