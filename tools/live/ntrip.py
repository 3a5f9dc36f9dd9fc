"""NTRIP client source (``ntrip://USER:PASS@HOST:PORT/MOUNT``): NTRIP 1.0 and 2.0.

NTRIP 1.0 (RTCM 10410.0): ``GET /MOUNT HTTP/1.0`` answered by ``ICY 200 OK`` and the raw
stream. NTRIP 2.0 (RTCM 10410.1): ``GET /MOUNT HTTP/1.1`` with ``Ntrip-Version: Ntrip/2.0``
answered by ``HTTP/1.1 200 OK`` and, as HTTP/1.1 requires for an open-ended body,
``Transfer-Encoding: chunked``. Version 0 (the default) asks in 2.0 and accepts a 1.0 answer
(RTKLIB's caster answers ``ICY 200 OK`` to both); a caster that rejects the 2.0 request is
asked again in 1.0. ``?gga=S`` sends the rover's latest GGA every S seconds (network/VRS
casters send nothing without it).

Written here rather than taken from pygnssutils' GNSSNTRIPClient because the session needs
the byte stream itself (raw logging, one decoder, reconnect policy) and precise errors: 401,
an unknown mount (listing the mounts of the caster's sourcetable), not a caster. The password
appears only in the Authorization header, never in a message.
"""

from __future__ import annotations

import base64
import time
from typing import Callable

from tools.live.spec import StreamSpec
from tools.live.transports import StreamFatal, TcpClientSource

USER_AGENT = "NTRIP coopland/0.1"
HEADER_MAX = 16384
ANSWER_TIMEOUT_S = 10.0


class Dechunker:
    """Incremental decoder of an HTTP/1.1 chunked body (chunk extensions ignored)."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._left = 0          # bytes of chunk data still to come
        self._crlf = False      # expecting the CRLF after a chunk's data
        self.ended = False

    def feed(self, data: bytes) -> bytes:
        self._buf += data
        out = bytearray()
        while self._buf and not self.ended:
            if self._left:
                n = min(self._left, len(self._buf))
                out += self._buf[:n]
                del self._buf[:n]
                self._left -= n
                if not self._left:
                    self._crlf = True
                continue
            if self._crlf:
                if len(self._buf) < 2:
                    break
                if self._buf[:2] != b"\r\n":
                    raise ConnectionError("malformed chunked stream (no CRLF after a chunk)")
                del self._buf[:2]
                self._crlf = False
                continue
            end = self._buf.find(b"\r\n")
            if end < 0:
                if len(self._buf) > 1024:
                    raise ConnectionError("malformed chunked stream (no chunk size line)")
                break
            line = bytes(self._buf[:end]).split(b";")[0].strip()
            del self._buf[:end + 2]
            try:
                size = int(line, 16)
            except ValueError:
                raise ConnectionError(f"malformed chunk size {line[:20]!r}") from None
            if size == 0:
                self.ended = True
                break
            self._left = size
        return bytes(out)


def sourcetable_mounts(text: str) -> list[str]:
    """Mount points of the STR records of an NTRIP sourcetable."""
    out = []
    for line in text.splitlines():
        parts = line.split(";")
        if len(parts) > 1 and parts[0].strip() == "STR" and parts[1].strip():
            out.append(parts[1].strip())
    return out


def request(spec: StreamSpec, version: int, mount: str | None = None) -> bytes:
    """The GET request of NTRIP ``version`` 1 or 2 for ``mount`` ("" = the sourcetable)."""
    m = spec.mount if mount is None else mount
    lines = [f"GET /{m} HTTP/1.{1 if version == 2 else 0}"]
    if version == 2:
        lines += [f"Host: {spec.host}:{spec.port}", "Ntrip-Version: Ntrip/2.0"]
    lines.append(f"User-Agent: {USER_AGENT}")
    if spec.user or spec.password:
        tok = base64.b64encode(f"{spec.user}:{spec.password}".encode()).decode()
        lines.append(f"Authorization: Basic {tok}")
    if version == 2:
        lines.append("Connection: close")
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


class NtripSource(TcpClientSource):
    """An NTRIP caster's mount point as a byte source. ``gga()`` (set by the session)
    returns the latest GGA sentence of the rover or None."""

    def __init__(self, spec: StreamSpec, gga: Callable[[], str | None] | None = None) -> None:
        super().__init__(spec)
        self.gga = gga
        self.version_used = 0
        self._dechunk: Dechunker | None = None
        self._early = b""
        self._last_gga = -1e18
        self.gga_sent = 0

    # ------------------------------------------------------------------------------------
    def open(self) -> None:
        want = self.spec.ntrip_version or 2
        try:
            self._connect(want)
        except _Retry1:
            self._connect(1)

    def _connect(self, version: int) -> None:
        super().open()
        try:
            self.sock.sendall(request(self.spec, version))
            status, headers, rest = self._answer()
            self._accept(version, status, headers, rest)
        except BaseException:
            self.close()
            raise
        self._send_gga(force=True)

    def _answer(self) -> tuple[str, dict[str, str], bytes]:
        """Status line, headers (lower-case names) and the bytes after them. ICY answers
        have no headers: the stream may follow the status line at once."""
        buf = b""
        end = time.monotonic() + ANSWER_TIMEOUT_S
        while True:
            if buf.startswith(b"ICY 200 OK\r\n"):
                rest = buf[len(b"ICY 200 OK\r\n"):]
                if rest.startswith(b"\r\n"):
                    rest = rest[2:]
                elif len(rest) < 2 and rest in (b"", b"\r"):
                    pass
                return "ICY 200 OK", {}, rest
            if b"\r\n\r\n" in buf:
                head, rest = buf.split(b"\r\n\r\n", 1)
                lines = head.decode("latin-1").split("\r\n")
                hdr = {}
                for ln in lines[1:]:
                    k, _, v = ln.partition(":")
                    hdr[k.strip().lower()] = v.strip()
                return lines[0].strip(), hdr, rest
            if len(buf) > HEADER_MAX or (buf and not _looks_textual(buf)):
                raise StreamFatal(f"{self.spec.redacted()}: not an NTRIP caster (it answered "
                                  f"{_show(buf)})")
            left = end - time.monotonic()
            if left <= 0:
                if buf:
                    raise StreamFatal(f"{self.spec.redacted()}: not an NTRIP caster (it "
                                      f"answered {_show(buf)} and then nothing)")
                raise ConnectionError("no answer from the caster within "
                                      f"{ANSWER_TIMEOUT_S:g} s")
            try:
                data = self.recv(left)
            except ConnectionError:
                if b"\r\n" in buf and _looks_textual(buf):  # a status line, then closed
                    return buf.split(b"\r\n", 1)[0].decode("latin-1").strip(), {}, b""
                if buf:
                    raise StreamFatal(f"{self.spec.redacted()}: not an NTRIP caster (it "
                                      f"answered {_show(buf)} and closed)") from None
                raise _Retry1() if self.spec.ntrip_version == 0 else ConnectionError(
                    "the caster closed the connection without an answer") from None
            if data:
                buf += data

    def _accept(self, version: int, status: str, hdr: dict[str, str], rest: bytes) -> None:
        name = self.spec.redacted()
        code = _status_code(status)
        if status.startswith("SOURCETABLE") or (
                code == 200 and hdr.get("content-type", "").startswith("gnss/sourcetable")):
            table = rest + self._drain_body()
            raise StreamFatal(self._unknown_mount(table.decode("latin-1", "replace")))
        if code == 401 or "unauthorized" in status.lower() or "bad pas" in status.lower():
            if self.spec.user:
                raise StreamFatal(f"{name}: the caster refused the credentials (401 "
                                  f"Unauthorized, user {self.spec.user!r}; the password is not shown)")
            raise StreamFatal(f"{name}: the caster wants credentials (401 Unauthorized; none "
                              "given: ntrip://USER:PASS@HOST:PORT/MOUNT)")
        if code == 404 or "bad mountpoint" in status.lower():
            table = self._fetch_sourcetable()
            if table is None:
                raise StreamFatal(f"{name}: not an NTRIP caster (it answered {_show(status)} "
                                  "and has no sourcetable)")
            raise StreamFatal(self._unknown_mount(table))
        if code in (400, 405, 505) and version == 2 and self.spec.ntrip_version == 0:
            raise _Retry1()
        if status == "ICY 200 OK":
            self.version_used = 1
            self._dechunk = None
        elif code == 200 and status.upper().startswith("HTTP/") and \
                not hdr.get("content-type", "").lower().startswith("text/"):
            self.version_used = 2 if "ntrip-version" in hdr else 1
            chunked = "chunked" in hdr.get("transfer-encoding", "").lower()
            self._dechunk = Dechunker() if chunked else None
        else:
            raise StreamFatal(f"{name}: not an NTRIP caster (it answered {_show(status)})")
        self._early = self._dechunk.feed(rest) if self._dechunk else rest

    def _drain_body(self) -> bytes:
        body = b""
        end = time.monotonic() + ANSWER_TIMEOUT_S
        while b"ENDSOURCETABLE" not in body and time.monotonic() < end:
            try:
                data = self.recv(end - time.monotonic())
            except OSError:
                break
            if data:
                body += data
        return body

    def _fetch_sourcetable(self) -> str | None:
        """The caster's sourcetable text, or None when the server has none (not a caster)."""
        try:
            self.close()
            TcpClientSource.open(self)
            self.sock.sendall(request(self.spec, self.spec.ntrip_version or 2, mount=""))
            status, hdr, rest = self._answer()
            body = (rest + self._drain_body()).decode("latin-1", "replace")
        except (OSError, StreamFatal):
            return None
        if status.startswith("SOURCETABLE") or "ENDSOURCETABLE" in body or \
                hdr.get("content-type", "").startswith("gnss/sourcetable"):
            return body
        return None

    def _unknown_mount(self, table: str) -> str:
        mounts = sourcetable_mounts(table)
        listed = ", ".join(mounts) if mounts else "none (empty or no sourcetable)"
        return (f"{self.spec.redacted()}: mount point {self.spec.mount!r} is not on this "
                f"caster; its sourcetable lists: {listed}")

    # ------------------------------------------------------------------------------------
    def read(self, timeout: float) -> bytes | None:
        self._send_gga()
        if self._early:
            data, self._early = self._early, b""
            return data
        data = self.recv(min(timeout, self.spec.gga_s or timeout))
        if data is None or self._dechunk is None:
            return data
        out = self._dechunk.feed(data)
        if self._dechunk.ended:
            raise ConnectionError("the caster ended the stream (last chunk)")
        return out or None

    def _send_gga(self, force: bool = False) -> None:
        if not self.spec.gga_s or self.gga is None or self.sock is None:
            return
        now = time.monotonic()
        if not force and now - self._last_gga < self.spec.gga_s:
            return
        sentence = self.gga()
        if sentence:
            self.sock.sendall(sentence.encode("ascii") + b"\r\n")
            self._last_gga = now
            self.gga_sent += 1


def upstream_gga(sol, receiver_gga: str | None, pvt, geoid=None) -> str | None:
    """The GGA a network caster (``?gga=S``) gets: of our newest solution ``sol`` when it has a
    position, else the rover receiver's own -- its NMEA GGA sentence, else its UBX NAV-PVT
    (:class:`gnss.io.events.ReceiverPvt`). A VRS caster sends nothing before a GGA, and a rover
    stream without ephemerides has no solution of ours before the base stream brings them:
    without the receiver's own, neither would ever start (rtkrcv asks for a position typed in
    by hand there, nmeareq latlon). ``geoid``: the GeoidGrid of the altitude (None:
    ellipsoidal). None when nothing is known yet."""
    from gnss.solution.output import nmea_gga

    if sol is not None and sol.ok:
        return nmea_gga(sol, geoid=geoid)
    if receiver_gga:
        return receiver_gga
    if pvt is not None and pvt.time is not None:
        import math

        from gnss.geodesy import geodetic_to_ecef
        from gnss.solution.model import Q_SINGLE, Solution

        pos = geodetic_to_ecef([math.radians(pvt.lat_deg), math.radians(pvt.lon_deg), pvt.height_m])
        return nmea_gga(Solution(time=pvt.time, status=Q_SINGLE, pos=pos, ns=pvt.num_sv),
                        geoid=geoid)
    return None


class _Retry1(Exception):
    """The 2.0 request was not understood: ask again in NTRIP 1.0."""


def _status_code(status: str) -> int:
    parts = status.split()
    if len(parts) >= 2 and parts[0].upper().startswith("HTTP/"):
        digits = parts[1][:3]
        return int(digits) if digits.isdigit() else 0
    return 0


def _looks_textual(buf: bytes) -> bool:
    sample = buf[:64]
    return all(32 <= b < 127 or b in (9, 10, 13) for b in sample)


def _show(data) -> str:
    if isinstance(data, str):
        data = data.encode("latin-1", "replace")
    head = data[:40]
    if _looks_textual(head):
        return repr(head.decode("latin-1").split("\r\n")[0])
    return f"{len(data)} binary bytes starting {head[:8].hex(' ')}"
