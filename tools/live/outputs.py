"""Solution outputs of a live session: a format (pos, nmea, json) over a transport (file,
stdout, TCP server/client, UDP, serial). Whole lines are written and flushed per epoch.

``pos``: the RTKLIB .pos of ``coopland post`` (same header lines, same columns, epochs
without a solution as ``%`` comments); a TCP client gets the header when it connects.
``nmea``: GGA and RMC (:mod:`gnss.solution.output`), plus HDT (base -> rover heading) in
moving-base mode. ``json``: one object per line — time, status, position, ENU baseline,
sigmas, satellites, ratio, age of differential, latency.
"""

from __future__ import annotations

import io
import json
import math
import select
import socket
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from tools.live.spec import StreamSpec, parse_output
from tools.live.status import LiveSolution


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
        self.srv = None
        self.clients: list[socket.socket] = []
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
            self._send_one(c, self.header)

    def _send_one(self, c: socket.socket, data: bytes) -> None:
        if not data:
            return
        try:
            c.sendall(data)
        except OSError:
            if c in self.clients:
                self.clients.remove(c)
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
        if self.srv is not None:
            self.srv.close()
            self.srv = None


class TcpClientTransport:
    """Connects to HOST:PORT; when the peer is away, lines are dropped (counted) and the
    connection retried at most once a second."""

    def __init__(self, spec: StreamSpec) -> None:
        self.addr = (spec.host, spec.port)
        self.sock = None
        self.header = ""
        self.dropped = 0
        self._next_try = 0.0

    def open(self, header: str) -> None:
        self.header = header
        self._connect()

    def _connect(self) -> None:
        self._next_try = time.monotonic() + 1.0
        try:
            self.sock = socket.create_connection(self.addr, timeout=1.0)
            self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if self.header:
                self.sock.sendall(self.header.encode())
        except OSError:
            self.sock = None

    def send(self, text: str) -> None:
        if self.sock is None and time.monotonic() >= self._next_try:
            self._connect()
        if self.sock is None:
            self.dropped += 1
            return
        try:
            self.sock.sendall(text.encode())
        except OSError:
            self.sock.close()
            self.sock = None
            self.dropped += 1

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class UdpTransport:
    def __init__(self, spec: StreamSpec) -> None:
        self.addr = (spec.host, spec.port)
        self.sock = None

    def open(self, header: str) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, text: str) -> None:
        if text:
            self.sock.sendto(text.encode(), self.addr)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class SerialTransport:
    def __init__(self, spec: StreamSpec) -> None:
        self.spec = spec
        self.port = None

    def open(self, header: str) -> None:
        import serial

        try:
            self.port = serial.Serial(self.spec.path, self.spec.baud, write_timeout=0.5)
        except serial.SerialException as e:
            raise OSError(f"output serial:{self.spec.path}: {e}") from None
        self.send(header)

    def send(self, text: str) -> None:
        import serial

        if text:
            try:
                self.port.write(text.encode())
            except serial.SerialException as e:
                raise OSError(str(e)) from None

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
            self.port = None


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
