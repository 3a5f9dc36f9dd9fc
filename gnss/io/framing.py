"""Framing of mixed byte streams: UBX, RTCM3 and NMEA interleaved, as real receiver logs are.

Why our own framer: pyubx2/pyrtcm trust a frame's length field and consume a corrupted frame
whole, losing the messages that follow, and pyubx2 1.4.0 raises UnicodeDecodeError on ``$``
followed by binary. Here every candidate frame is checked (sync, sane length, UBX Fletcher
checksum, RTCM3 CRC-24Q, NMEA checksum); on failure we advance one byte and resync, so every
valid frame around damage is recovered. Every byte that is not part of a verified frame is
accounted for in a :class:`Reject` range with a reason.

The framer is incremental: ``feed(bytes)`` returns the frames completed so far and keeps a
partial frame for the next call; ``finish()`` reports what is left at the end of the stream.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field

from gnss.io.crc import crc24q, ubx_checksum

UBX, RTCM3, NMEA = "UBX", "RTCM3", "NMEA"

# Largest UBX payload we accept: RXM-RAWX with 255 measurements is 8176 bytes; anything much
# larger is almost certainly a false sync in binary data and would stall a live stream.
UBX_MAX_PAYLOAD = 16384
NMEA_MAX_LEN = 120  # 82 by the standard; proprietary sentences run longer
_UBX_CLASSES = frozenset({0x01, 0x02, 0x04, 0x05, 0x06, 0x09, 0x0A, 0x0B, 0x0D, 0x10, 0x13,
                          0x21, 0x27, 0x28, 0x29, 0xF0, 0xF1})
_SYNC = re.compile(rb"\xb5(?:\x62|\Z)|\xd3|\$")  # a lone 0xB5 at the end may be a UBX start
_NMEA_BODY = re.compile(rb"\$[\x20-\x7e]{3,%d}?\*([0-9A-Fa-f]{2})\r?\n" % NMEA_MAX_LEN)

R_GARBAGE = "bytes outside any frame"
R_UBX_CK = "UBX checksum mismatch"
R_UBX_HDR = "UBX header not plausible (class or length)"
R_RTCM_CRC = "RTCM3 CRC-24Q mismatch"
R_RTCM_HDR = "RTCM3 header not plausible (reserved bits or length)"
R_NMEA_CK = "NMEA checksum mismatch"
R_NMEA_BAD = "NMEA sentence malformed"
R_TRUNC = "truncated frame at end of data"


@dataclass(frozen=True, slots=True)
class Frame:
    """A verified frame: protocol, absolute byte offset in the stream, and its bytes."""

    kind: str
    offset: int
    data: bytes


@dataclass(frozen=True, slots=True)
class Reject:
    """A byte range that is not part of any verified frame."""

    offset: int
    length: int
    reason: str


@dataclass
class Framer:
    """Incremental frame scanner. ``rejects`` lists every rejected byte range in order."""

    rejects: list[Reject] = field(default_factory=list)
    frame_counts: Counter = field(default_factory=Counter)
    _buf: bytearray = field(default_factory=bytearray)
    _base: int = 0               # absolute offset of _buf[0]
    _junk_start: int = -1        # absolute start of the current run of rejected bytes
    _junk_reason: str = ""

    @property
    def rejected_bytes(self) -> int:
        return sum(r.length for r in self.rejects)

    @property
    def bytes_seen(self) -> int:
        return self._base + len(self._buf)

    def reject_counts(self) -> Counter:
        c: Counter = Counter()
        for r in self.rejects:
            c[r.reason] += r.length
        return c

    # ------------------------------------------------------------------------------------
    def _junk(self, pos: int, reason: str) -> None:
        if self._junk_start < 0:
            self._junk_start, self._junk_reason = self._base + pos, reason

    def _close_junk(self, end_abs: int) -> None:
        if self._junk_start >= 0:
            self.rejects.append(Reject(self._junk_start, end_abs - self._junk_start,
                                       self._junk_reason))
            self._junk_start = -1

    def feed(self, data: bytes) -> list[Frame]:
        """Add bytes; return the frames verified so far (in stream order)."""
        # a new buffer, never the old one resized: a view of it may still be alive (the CRC's
        # numpy view, kept by a frame that a sampling profiler - a Dask worker's - or a traceback
        # holds), and resizing a bytearray with a live view raises BufferError. Same copying cost
        self._buf = self._buf + data
        return self._scan(final=False)

    def finish(self) -> list[Frame]:
        """End of stream. A candidate that was waiting for more bytes is now known to be
        truncated (or a false sync): skip it byte by byte so frames behind it are recovered.
        Returns those frames."""
        out = self._scan(final=True)
        self._close_junk(self._base)
        return out

    def _scan(self, final: bool) -> list[Frame]:
        buf, out = self._buf, []
        n = len(buf)
        pos = 0
        while pos < n:
            m = _SYNC.search(buf, pos)
            if m is None:
                self._junk(pos, R_GARBAGE)
                pos = n
                break
            if m.start() > pos:
                self._junk(pos, R_GARBAGE)
                pos = m.start()
            res = self._try_frame(buf, pos, n)
            if res is None:          # need more bytes to decide
                if not final:
                    break
                res = R_TRUNC
            if isinstance(res, str):  # not a valid frame here: skip one byte and resync
                self._junk(pos, res)
                pos += 1
                continue
            kind, end = res
            self._close_junk(self._base + pos)
            out.append(Frame(kind, self._base + pos, bytes(buf[pos:end])))
            self.frame_counts[kind] += 1
            pos = end
        # Keep the undecided tail (a copy: see feed); junk before it stays open so a run is
        # reported once.
        self._buf = buf[pos:]
        self._base += pos
        return out

    # ------------------------------------------------------------------------------------
    @staticmethod
    def _try_frame(buf: bytearray, pos: int, n: int):
        """(kind, end) for a verified frame at ``pos``; a reject reason; or None if more bytes
        are needed to decide."""
        b0 = buf[pos]
        if b0 == 0xD3:
            if n - pos < 3:
                return None
            if buf[pos + 1] & 0xFC:
                return R_RTCM_HDR
            length = ((buf[pos + 1] & 0x03) << 8) | buf[pos + 2]
            if length < 2:
                return R_RTCM_HDR
            end = pos + 3 + length + 3
            if end > n:
                return None
            if crc24q(buf, pos, pos + 3 + length) != int.from_bytes(buf[end - 3:end], "big"):
                return R_RTCM_CRC
            return RTCM3, end
        if b0 == 0xB5:
            if n - pos < 6:
                return None
            length = buf[pos + 4] | (buf[pos + 5] << 8)
            if buf[pos + 2] not in _UBX_CLASSES or length > UBX_MAX_PAYLOAD:
                return R_UBX_HDR
            end = pos + 6 + length + 2
            if end > n:
                return None
            if ubx_checksum(buf, pos + 2, end - 2) != (buf[end - 2], buf[end - 1]):
                return R_UBX_CK
            return UBX, end
        # NMEA '$'
        m = _NMEA_BODY.match(buf, pos)
        if m is None:
            window = buf[pos:pos + NMEA_MAX_LEN + 6]
            if len(window) < NMEA_MAX_LEN + 6 and b"\n" not in window:
                # Could still complete, unless a byte already seen rules it out.
                if all(0x20 <= c <= 0x7E or c in (0x0D,) for c in window[1:]):
                    return None
            return R_NMEA_BAD
        body = buf[pos + 1:m.start(1) - 1]
        ck = 0
        for c in body:
            ck ^= c
        if ck != int(m.group(1), 16):
            return R_NMEA_CK
        return NMEA, m.end()
