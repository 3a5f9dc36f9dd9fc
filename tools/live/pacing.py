"""Pacing a recorded log by its own epoch times (``file:PATH?speed=S``).

A file replay hands out the log's bytes exactly as recorded (garbage included, so rejects
and raw logs behave as on a live port), cut into one burst per epoch: the frames of an epoch
and whatever follows them up to the first frame of the next epoch. Burst k is due at
``w0 + (t_k - t0) / speed`` on the monotonic clock; every file replayed by one session shares
``(w0, t0)`` (a :class:`ReplayClock`), so a base log that starts 9 s after the rover log
arrives 9 s / speed after it, as the two receivers' streams would.

Why a peek instead of the full decoder: pacing needs only each frame's time of day, and the
session decodes every byte once anyway (as it does for a serial port); a few header bits
(RTCM MSM/legacy epoch time, UBX RAWX/NAV-PVT time of week) are enough here.
"""

from __future__ import annotations

import math
import struct
import threading
import time

from gnss.io.framing import RTCM3, UBX, Frame

DAY = 86400.0
_GLO_UTC_OFFSET = -10800.0 + 18.0  # Moscow time -> GPST (leap seconds since 2017) [s]


def _bits(buf: bytes, pos: int, width: int) -> int:
    start, end = pos // 8, (pos + width + 7) // 8
    return (int.from_bytes(buf[start:end], "big") >> (end * 8 - pos - width)) & ((1 << width) - 1)


def frame_time_of_day(fr: Frame) -> float | None:
    """GPST seconds of day (approximate for GLONASS, exact enough to pace) of an observation
    frame: RTCM MSM 1071-1137, legacy 1001-1004 / 1009-1012, UBX RXM-RAWX / NAV-PVT. None
    for every other frame and for out-of-range time fields."""
    if fr.kind == RTCM3:
        p = fr.data[3:-3]
        if len(p) < 8:
            return None
        msg = _bits(p, 0, 12)
        if 1071 <= msg <= 1137 or 1001 <= msg <= 1004 or 1009 <= msg <= 1012:
            glo = 1081 <= msg <= 1087 or 1009 <= msg <= 1012
            if glo:
                start = 24 + (3 if msg >= 1081 else 0)
                tod = _bits(p, start, 27)
                if tod >= 86400000:
                    return None
                return (tod / 1000.0 + _GLO_UTC_OFFSET) % DAY
            tow = _bits(p, 24, 30)
            if tow >= 604800000:
                return None
            s = tow / 1000.0 + (14.0 if 1121 <= msg <= 1127 else 0.0)  # BDT -> GPST
            return s % DAY
        return None
    if fr.kind == UBX and len(fr.data) >= 14:
        cls, mid = fr.data[2], fr.data[3]
        if (cls, mid) == (0x02, 0x15):
            tow = struct.unpack_from("<d", fr.data, 6)[0]
            return tow % DAY if 0.0 <= tow < 604800.0 else None
        if (cls, mid) == (0x01, 0x07):
            return (struct.unpack_from("<I", fr.data, 6)[0] / 1000.0) % DAY
    return None


class ReplayClock:
    """The shared clock of a session's file replays: data time ``t`` [s of day, unwrapped] is
    due at ``w0 + (t - t0) / speed`` [monotonic s]. ``t0`` is the earliest first epoch of the
    ``n_sources`` files (each calls :meth:`propose` once it has peeked it), ``w0`` the moment
    the last of them did (or ``start_timeout_s`` after the first, if one never does)."""

    def __init__(self, speed: float, n_sources: int = 1, start_timeout_s: float = 5.0) -> None:
        self.speed = speed
        self._n = n_sources
        self._firsts: list[float] = []
        self._t0: float | None = None
        self._w0: float | None = None
        self._cv = threading.Condition()
        self._deadline = None
        self._timeout = start_timeout_s

    def propose(self, t_first: float | None) -> None:
        with self._cv:
            if t_first is not None:
                self._firsts.append(t_first)
            self._n -= 1
            if self._deadline is None:
                self._deadline = time.monotonic() + self._timeout
            if self._n <= 0:
                self._start()
            self._cv.notify_all()

    def _start(self) -> None:
        if self._t0 is not None:
            return
        f = self._firsts or [0.0]
        if max(f) - min(f) > DAY / 2:  # the files straddle midnight
            f = [x + DAY if x < DAY / 2 else x for x in f]
        self._t0 = min(f)
        self._w0 = time.monotonic()

    def unwrap(self, t: float) -> float:
        """A seconds-of-day value on the clock's scale (midnight-crossing replays)."""
        t0 = self._t0 if self._t0 is not None else t
        while t < t0 - DAY / 2:
            t += DAY
        return t

    def due(self, t: float, timeout: float) -> bool:
        """Wait until data time ``t`` is due, at most ``timeout`` s; whether it is."""
        if math.isinf(self.speed):
            return True
        end = time.monotonic() + timeout
        with self._cv:
            while self._t0 is None:
                left = min(end, self._deadline or end) - time.monotonic()
                if self._deadline is not None and time.monotonic() >= self._deadline:
                    self._start()
                    break
                if left <= 0:
                    return False
                self._cv.wait(left)
        wake = self._w0 + (self.unwrap(t) - self._t0) / self.speed
        left = wake - time.monotonic()
        if left > end - time.monotonic():
            time.sleep(max(0.0, end - time.monotonic()))
            return False
        if left > 0:
            time.sleep(left)
        return True
